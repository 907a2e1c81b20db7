"""Controllers selectable by name: `make_controller("open_loop" | "p" | "pid", ...)`.

All share one interface (`drone.fsw.controllers.base.Controller`):
`step(est: Estimate, sp: Setpoint) -> ControlOutput`, `internals()` named by `INTERNAL_FIELDS`,
`STATE_FIELDS`, `reset()`.
"""

from __future__ import annotations

from drone.errors import ConfigError
from drone.fsw.controllers.base import Controller, Vehicle
from drone.fsw.controllers.open_loop import OpenLoop, OpenLoopConfig
from drone.fsw.controllers.p import PConfig, PController
from drone.fsw.controllers.pid import PidConfig, PidController
from drone.model.thrust_table import ThrustTable

CONTROLLERS = {"open_loop": OpenLoop, "p": PController, "pid": PidController}

__all__ = ["CONTROLLERS", "Controller", "OpenLoop", "OpenLoopConfig", "PConfig", "PController",
           "PidConfig", "PidController", "Vehicle", "make_controller"]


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
