"""`open_loop`: a constant collective thrust, no torques — the thesis's first experiment.

All four motors get the same constant command. By default it is the hover command times a small
margin (`margin`), so the drone leaves the platform; nothing then corrects its attitude.
"""

from __future__ import annotations

from dataclasses import dataclass

from drone.fieldspec import spec

from drone.fsw.controllers.base import Controller
from drone.model.thrust_table import ThrustTable
from drone.signals import ControlOutput, Estimate, Setpoint


@dataclass(frozen=True)
class OpenLoopConfig:
    # collective thrust, N (sum over the four motors; their most is about 1.3 N)
    thrust_n: float = spec(lo=0.0, hi=2.5, unit="N")

    @classmethod
    def hover_margin(cls, table: ThrustTable, weight_n: float, margin: float = 1.1,
                     hover_command: float | None = None) -> "OpenLoopConfig":
        """The thrust whose per-motor command is `margin` x the hover command (the command of
        weight/4 per motor from the stand table unless the model's `hover_command` is given)."""
        hover = hover_command if hover_command is not None else table.command_for_thrust(weight_n / 4)
        return cls(thrust_n=4.0 * table.thrust(margin * hover))


class OpenLoop(Controller):
    NAME = "open_loop"
    CONFIG = OpenLoopConfig
    STATE_FIELDS = ()
    INTERNAL_FIELDS = ("thrust_n",)

    def __init__(self, config: OpenLoopConfig) -> None:
        self.cfg = config
        self.reset()

    def step(self, est: Estimate, sp: Setpoint) -> ControlOutput:
        self.thrust_n = self.cfg.thrust_n
        return ControlOutput(self.cfg.thrust_n, 0.0, 0.0, 0.0)
