"""Optional parts of the install, and the one error that names the extra to add.

`pip install drone` (and `make fly`) installs the simulator, logs and replays. The rest come as
extras, declared in pyproject.toml: `plot` (matplotlib), `firmware` (zig's ARM toolchain, the
unicorn emulator, pyelftools), `ray` (Ray campaigns), `cad` (manifold3d, to regenerate the STL
parts), `mat` (SciPy, to read real flights' .mat logs: `drone log import`), `test` (all of them
and the test tools; `make test` installs it).
"""

from __future__ import annotations

import importlib
from types import ModuleType

from drone.errors import ConfigError, DroneError

# import name -> the extra that installs it
EXTRA_OF = {"matplotlib": "plot", "ziglang": "firmware", "unicorn": "firmware",
            "elftools": "firmware", "ray": "ray", "manifold3d": "cad", "dm_control": "envs",
            "gymnasium": "envs", "scipy": "mat"}


def require(module: str, where: str, purpose: str,
            error: type[DroneError] = ConfigError) -> ModuleType:
    """Import `module` (e.g. "matplotlib"), or raise `error` naming `where` (the command or
    option that needs it), what for, and the extra that brings it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        extra = EXTRA_OF.get(top, "test")
        raise error(where, f"{purpose} needs {top}, which is not installed",
                    f"install the '{extra}' extra: pip install 'drone[{extra}]', in a checkout "
                    f".venv/bin/pip install -e '.[{extra}]'") from None
