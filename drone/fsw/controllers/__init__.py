"""Controllers selectable by name: `make_controller("open_loop" | "p" | "pid", ...)`.

All share one interface (`drone.fsw.controllers.base.Controller`):
`step(est: Estimate, sp: Setpoint) -> ControlOutput`, `internals()` named by `INTERNAL_FIELDS`,
`STATE_FIELDS`, `reset()`.
"""

from __future__ import annotations

from drone.errors import ConfigError
from drone.fieldspec import PYTHON, Naming, Spec, check_value, specs
from drone.fsw.controllers.base import Controller, Vehicle
from drone.fsw.controllers.open_loop import OpenLoop, OpenLoopConfig
from drone.fsw.controllers.p import PConfig, PController
from drone.fsw.controllers.pid import PidConfig, PidController
from drone.model.thrust_table import ThrustTable

CONTROLLERS = {"open_loop": OpenLoop, "p": PController, "pid": PidController}

__all__ = ["CONTROLLERS", "Controller", "OpenLoop", "OpenLoopConfig", "PConfig", "PController",
           "PidConfig", "PidController", "Vehicle", "check_gains", "make_controller"]


def make_controller(name: str, vehicle: Vehicle = Vehicle(), config=None,
                    table: ThrustTable | None = None, hover_command: float | None = None
                    ) -> Controller:
    """A controller by name. `config` is that controller's config dataclass (None: defaults;
    for `open_loop` the default needs `table`: hover command x 1.1)."""
    if name not in CONTROLLERS:
        raise ConfigError("--controller", f"unknown controller {name!r}",
                          f"choose one of {', '.join(CONTROLLERS)}")
    if name == "open_loop":
        if config is None:
            if table is None:
                raise ValueError("open_loop needs a config or the thrust table")
            config = OpenLoopConfig.hover_margin(table, vehicle.weight_n,
                                                 hover_command=hover_command)
        return OpenLoop(config)
    if name == "p":
        return PController(config or PConfig(), vehicle)
    return PidController(config or PidConfig.design(vehicle), vehicle)


def check_gains(controller: str, gains, naming: Naming = PYTHON, gains_spec: Spec | None = None
                ) -> dict[str, float]:
    """`gains` (config field name -> value) as floats, each checked against the range declared
    next to the field in the controller's config dataclass. A ConfigError names the gain as
    the user wrote it (`gains['kp_alt_n_m']`, or `--gain kp_alt_n_m` with the CLI naming) and
    lists the controller's gains for an unknown name; the same check for every implementation
    and engine, before any flight software is built."""
    declared = specs(CONTROLLERS[controller].CONFIG)
    out = {}
    for name, value in gains.items():
        where = naming.item("gains", str(name), gains_spec)
        if name not in declared:
            raise ConfigError(where, f"{controller} has no such gain",
                              f"choose from {', '.join(declared)}")
        out[name] = float(check_value(value, declared[name], where, naming))
    return out
