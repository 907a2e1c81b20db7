"""An optional package that is missing gives one error naming the command and the extra."""

from __future__ import annotations

import sys

import pytest

from drone.errors import ConfigError, FirmwareError
from drone.extras import EXTRA_OF, require


def _hide(monkeypatch, top: str) -> None:
    """Make `import top` fail as if it were not installed (a None entry in sys.modules)."""
    for mod in [m for m in sys.modules if m.startswith(top + ".")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, top, None)


@pytest.mark.parametrize("module", sorted(EXTRA_OF))
def test_a_missing_optional_package_names_its_extra(monkeypatch, module):
    _hide(monkeypatch, module)
    with pytest.raises(ConfigError) as e:
        require(module, "drone plot", "plotting")
    msg = str(e.value)
    assert msg.startswith("drone plot: plotting needs " + module)
    assert f"drone[{EXTRA_OF[module]}]" in msg and "\n" not in msg


def test_plot_without_matplotlib_is_one_clear_error(monkeypatch, tmp_path):
    from drone.flight import fly

    log = tmp_path / "a.mcap"
    fly(duration_s=0.0, log_path=str(log), sensor_noise=False)
    _hide(monkeypatch, "matplotlib")
    from drone.cli import main

    assert main(["plot", str(log), "-o", str(tmp_path / "a.png")]) == 2
    assert not (tmp_path / "a.png").exists()


def test_pil_without_unicorn_is_a_firmware_error(monkeypatch):
    _hide(monkeypatch, "unicorn")
    from firmware_gen.pil import PilTarget

    with pytest.raises(FirmwareError, match=r"drone\[firmware\]"):
        PilTarget(None, None)
