"""Controllers: the built-in three, registered ones, and anyone's, chosen by one `spec`.

A controller is a class following the protocol of `docs/controllers.md` (subclass
`drone.fsw.controllers.Controller`): a config dataclass in SI units (held as `self.cfg`),
`__init__(config=None, vehicle=Vehicle())`, `reset()`, `step(est, sp) -> ControlOutput`, its
state named in `STATE_FIELDS` (ranges in `STATE_RANGES`, for the firmware only), its logged
per-step terms in `INTERNAL_FIELDS`. `spec` (what `--controller` and `drone.fly(controller=)`
take) is one of:

  * a name: a built-in (`open_loop`, `p`, `pid`, `rse`), one added with `register_controller` (or
    `CONTROLLERS[name] = cls`), or an installed package's entry point in the group
    `drone.controllers`;
  * `path/to/file.py:Class` or `package.module:Class`;
  * a controller class, or an instance (`drone.fly(controller=MyLqr(...))`; each flight
    flies a copy of it).

Nothing falls back silently: anything else is a `ConfigError` that lists the names available.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import importlib
import importlib.util
import inspect
import math
import sys
from pathlib import Path

from drone.errors import ConfigError
from drone.fieldspec import PYTHON, Naming, Spec, check_value, specs
from drone.fsw.controllers.base import Controller, Vehicle
from drone.fsw.controllers.open_loop import OpenLoop, OpenLoopConfig
from drone.fsw.controllers.p import PConfig, PController
from drone.fsw.controllers.pid import PidConfig, PidController
from drone.fsw.controllers.rse import RseConfig, RseController
from drone.model.thrust_table import ThrustTable

CONTROLLERS: dict[str, type] = {"open_loop": OpenLoop, "p": PController, "pid": PidController,
                                "rse": RseController}
ENTRY_POINT_GROUP = "drone.controllers"
USER_MODULE_PREFIX = "drone_user_controllers"  # sys.modules name space of controllers from files

__all__ = ["CONTROLLERS", "ENTRY_POINT_GROUP", "Controller", "OpenLoop", "OpenLoopConfig",
           "PConfig", "PController", "PidConfig", "PidController", "RseConfig", "RseController",
           "Vehicle",
           "available_controllers", "check_gains", "controller_label", "make_controller",
           "register_controller", "resolve_controller"]

WHERE = "--controller"
DOC = "see docs/controllers.md"


def register_controller(name: str, cls: type) -> None:
    """Make `cls` available as `--controller name` / `drone.fly(controller=name)`."""
    _check_class(cls, name)
    CONTROLLERS[name] = cls


def _entry_points() -> dict:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available_controllers() -> list[str]:
    """Every name `resolve_controller` accepts: built-in and registered, then installed."""
    names = list(CONTROLLERS)
    names += [n for n in sorted(_entry_points()) if n not in CONTROLLERS]
    return names


def _unknown(spec) -> ConfigError:
    return ConfigError(WHERE, f"unknown controller {spec!r}",
                       f"choose one of {', '.join(available_controllers())}, or give "
                       "path/file.py:Class or package.module:Class")


def _check_class(obj, where: str) -> type:
    if not isinstance(obj, type) or not callable(getattr(obj, "step", None)) \
            or not callable(getattr(obj, "reset", None)):
        raise ConfigError(WHERE, f"{where} is not a controller class (it needs reset() and "
                          "step(estimate, setpoint) -> ControlOutput)",
                          f"subclass drone.fsw.controllers.Controller; {DOC}")
    return obj


def _load_file(path_s: str) -> object:
    """The module of a controller file, imported once per path under a stable name (so the
    tracer can patch it and its classes pickle within this process)."""
    path = Path(path_s).expanduser().resolve()
    if not path.is_file():
        raise ConfigError(WHERE, f"controller file {path_s} does not exist",
                          "give path/to/file.py:ClassName")
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:10]
    name = f"{USER_MODULE_PREFIX}.{path.stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    if USER_MODULE_PREFIX not in sys.modules:
        import types

        pkg = types.ModuleType(USER_MODULE_PREFIX)
        pkg.__path__ = []
        sys.modules[USER_MODULE_PREFIX] = pkg
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise ConfigError(WHERE, f"{path_s} does not import: {type(exc).__name__}: {exc}",
                          "fix the file (run it with python to see the traceback)") from exc
    return module


def _load_module(modname: str) -> object:
    try:
        return importlib.import_module(modname)
    except ImportError as exc:
        raise ConfigError(WHERE, f"cannot import module {modname!r}: {exc}",
                          "check the name, or give a file as path/file.py:Class") from exc


def _class_from(spec: str) -> type:
    where, _, clsname = spec.rpartition(":")
    is_file = where.endswith(".py") or "/" in where or "\\" in where
    module = _load_file(where) if is_file else _load_module(where)
    obj = getattr(module, clsname, None)
    if obj is None:
        found = [n for n, v in vars(module).items() if isinstance(v, type)
                 and callable(getattr(v, "step", None)) and v.__module__ == module.__name__]
        raise ConfigError(WHERE, f"{where} has no class {clsname!r}",
                          f"controllers there: {', '.join(found) or 'none'}")
    return _check_class(obj, spec)


def resolve_controller(spec) -> type | Controller:
    """The controller class (or instance) that `spec` names; see the module docstring."""
    if isinstance(spec, str):
        if spec in CONTROLLERS:
            return CONTROLLERS[spec]
        if ":" in spec:
            return _class_from(spec)
        eps = _entry_points()
        if spec in eps:
            try:
                obj = eps[spec].load()
            except Exception as exc:
                raise ConfigError(WHERE, f"the installed controller {spec!r} "
                                  f"({eps[spec].value}) does not load: {exc}",
                                  "reinstall its package") from exc
            return _check_class(obj, f"entry point {spec!r} ({eps[spec].value})")
        raise _unknown(spec)
    if isinstance(spec, type):
        return _check_class(spec, spec.__qualname__)
    if callable(getattr(spec, "step", None)) and callable(getattr(spec, "reset", None)):
        return spec
    raise ConfigError(WHERE, f"{spec!r} is not a controller",
                      f"give a name, path/file.py:Class, package.module:Class, a class or an "
                      f"instance with reset() and step(); {DOC}")


def controller_label(spec) -> str:
    """A short name of the controller `spec` (for logs, file names, metadata)."""
    if isinstance(spec, str):
        return spec.rpartition(":")[2] if ":" in spec else spec
    cls = spec if isinstance(spec, type) else type(spec)
    return cls.__dict__.get("NAME") or cls.__name__  # (not a base class's NAME)


def controller_config(controller) -> object:
    """The config dataclass a controller holds (`cfg`, or `config`), or None."""
    for attr in ("cfg", "config"):
        c = getattr(controller, attr, None)
        if dataclasses.is_dataclass(c) and not isinstance(c, type):
            return c
    return None


def _construct(cls: type, config, vehicle: Vehicle):
    try:
        params = inspect.signature(cls).parameters
    except (TypeError, ValueError):
        params = {}
    kw = {"vehicle": vehicle} if "vehicle" in params else {}
    return cls(config, **kw) if config is not None else cls(**kw)


def make_controller(spec="pid", vehicle: Vehicle = Vehicle(), config=None,
                    table: ThrustTable | None = None, hover_command: float | None = None
                    ) -> Controller:
    """The controller `spec` names, built for `vehicle`. `config` is that controller's config
    dataclass (None: its defaults; for `open_loop` the default needs `table`: hover command
    x 1.1). An instance is copied (with `config`, rebuilt from its class)."""
    obj = resolve_controller(spec)
    if not isinstance(obj, type):
        return copy.deepcopy(obj) if config is None else _construct(type(obj), config, vehicle)
    if obj is OpenLoop and config is None:
        if table is None:
            raise ValueError("open_loop needs a config or the thrust table")
        config = OpenLoopConfig.hover_margin(table, vehicle.weight_n, hover_command=hover_command)
    return _construct(obj, config, vehicle)


def config_class(controller) -> type | None:
    """The config dataclass of the controller `controller` names (a spec as for
    `resolve_controller`): its class attribute `CONFIG`, or the dataclass an instance holds;
    None when neither says."""
    obj = resolve_controller(controller)
    declared = getattr(obj, "CONFIG", None)
    if dataclasses.is_dataclass(declared):
        return declared
    held = None if isinstance(obj, type) else controller_config(obj)
    return type(held) if held is not None else None


def check_gains(controller, gains, naming: Naming = PYTHON, gains_spec: Spec | None = None,
                config: type | None = None) -> dict[str, float]:
    """`gains` (config field name -> value) as floats, each checked against the range declared
    next to the field in the controller's config dataclass (`config`, else `config_class`);
    a field without a declared range must be a finite number. A ConfigError names the gain as
    the user wrote it (`gains['kp_alt_n_m']`, or `--gain kp_alt_n_m` with the CLI naming) and
    lists the controller's gains for an unknown name; the same check for every implementation
    and engine, before any flight software is built."""
    if not gains:
        return {}
    label = controller_label(controller)
    config = config or config_class(controller)
    if config is None:
        raise ConfigError(naming.where("gains", gains_spec), f"controller {label} declares no "
                          "config dataclass", f"give its class CONFIG = its config; {DOC}")
    names = [f.name for f in dataclasses.fields(config)]
    declared = specs(config)
    out = {}
    for name, value in gains.items():
        where = naming.item("gains", str(name), gains_spec)
        if name not in names:
            raise ConfigError(where, f"{label} has no such gain", f"choose from {', '.join(names)}")
        value = float(check_value(value, declared.get(name) or Spec(), where, naming))
        if not math.isfinite(value):  # a field without a declared range: any finite number
            raise ConfigError(where, f"{value} is not finite", f"give a finite number ({label} "
                              "declares no range for it)")
        out[name] = value
    return out
