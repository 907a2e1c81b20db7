"""The mixer ("power distribution"), one for all controllers (traceable style, see ops.py).

    (thrust N, tau_x, tau_y, tau_z N m, FRD)  -> four per-motor thrusts (N)
                                             -> four motor commands (firmware units, float)

Geometry: motor i at (x_i, y_i) in FRD body axes pushes with thrust T_i along -z, so
tau_x = -sum y_i T_i, tau_y = sum x_i T_i, and its drag reaction gives
tau_z = -sum s_i (k/b) T_i about FRD z. Spin convention (the model's, `drone.model.builder`):
s_i = +1 is a propeller turning clockwise seen from above (angular velocity along FRD +z);
the body feels the opposite reaction, -s_i (k/b) T_i about FRD z (the plant's actuator gear
is +s_i k/b about MuJoCo's z-up). The 4x4 allocation matrix is inverted once at construction;
the step multiplies by constants.

Capping (Crazyflie style): if a motor asks for more than the maximum thrust, the excess is taken
from all four alike, so their differences (the torques) survive; then each is limited to
[t_min, t_max]. Thrust -> command inverts the measured thrust-stand table (`ops.interp` over its
(thrust_n, command) columns), then the power gain (the thesis's Flight Control Interface) scales
all commands, and armed commands are clamped to [command_min, command_max] (the model parameters', default
[10, 500]); disarmed ones are 0.

Integer conversion is left to the caller: `step` returns float commands already in [0, command_max];
`FlightSoftware` rounds them half up to the firmware's int16 (the fixed-point build gives its
output an integer format instead).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drone.fsw import ops
from drone.model.cycle import table_interp
from drone.model.parameters import MODEL_PARAMS
from drone.model.thrust_table import ThrustTable

# The motor command limits are the model's parameters (drone.model.parameters, declared once);
# FswConfig.from_model hands the configured ones to the mixer.
COMMAND_RANGE = (MODEL_PARAMS.defaults().command_min, MODEL_PARAMS.defaults().command_max)

# Published geometry (data README): hubs at +-0.04412 m in x and y; motor 1 front left, then
# clockwise seen from above: 2 front right, 3 rear right, 4 rear left. FRD: y right.
H = 0.04412  # m
DEFAULT_ROTOR_XY = ((H, -H), (H, H), (-H, H), (-H, -H))  # (x, y) per motor, FRD, m
DEFAULT_SPIN = (1, -1, 1, -1)
K_OVER_B = 0.0024137  # yaw drag torque per thrust, m (N m per N)


@dataclass(frozen=True)
class MixerConfig:
    thrust_table_n: tuple[float, ...]  # per-motor thrust column of the stand table, N
    command_table: tuple[float, ...]  # matching command column, firmware units
    rotor_xy_m: tuple[tuple[float, float], ...] = DEFAULT_ROTOR_XY  # FRD rotor positions, m
    spin: tuple[int, ...] = DEFAULT_SPIN  # spin directions
    k_over_b_m: float = K_OVER_B  # yaw torque per thrust, m
    power_gain: float = 1.0  # scales all motor commands, (0, 1]
    command_min: float = COMMAND_RANGE[0]  # armed command floor, units
    command_max: float = COMMAND_RANGE[1]  # command ceiling, units

    @classmethod
    def from_table(cls, table: ThrustTable, **kw) -> "MixerConfig":
        return cls(thrust_table_n=table.thrust_n, command_table=table.command, **kw)


class Mixer:
    STATE_FIELDS: tuple[str, ...] = ()  # the mixer is memoryless

    def __init__(self, config: MixerConfig) -> None:
        c = config
        if not (0.0 < c.power_gain <= 1.0):
            raise ValueError(f"power_gain {c.power_gain} is outside (0, 1]")
        self.cfg = c
        a = np.array([[1.0] * 4,
                      [-y for _, y in c.rotor_xy_m],
                      [x for x, _ in c.rotor_xy_m],
                      [-s * c.k_over_b_m for s in c.spin]])
        self.inverse = tuple(tuple(float(v) for v in row) for row in np.linalg.inv(a))  # 4x4
        self.xs, self.ys = tuple(c.thrust_table_n), tuple(c.command_table)
        # thrust limits: what the table gives at the command limits (commands are the truth);
        # plain floats at construction: ops.interp's own function, never a traced op
        self.t_max = table_interp(self.ys, self.xs, len(self.ys), c.command_max)
        self.t_min = max(0.0, table_interp(self.ys, self.xs, len(self.ys), c.command_min))
        self.thrusts = (0.0, 0.0, 0.0, 0.0)  # last per-motor thrusts, N (for logging)

    def reset(self) -> None:
        self.thrusts = (0.0, 0.0, 0.0, 0.0)

    def allocate(self, thrust_n, tau_x, tau_y, tau_z):
        """Per-motor thrusts (N) for a collective thrust and FRD body torques, capped."""
        t = [m[0] * thrust_n + m[1] * tau_x + m[2] * tau_y + m[3] * tau_z for m in self.inverse]
        top = ops.maximum(ops.maximum(t[0], t[1]), ops.maximum(t[2], t[3]))
        excess = ops.maximum(top - self.t_max, 0.0)
        return tuple(ops.clamp(ti - excess, self.t_min, self.t_max) for ti in t)

    def step(self, thrust_n, tau_x, tau_y, tau_z, armed):
        """Four motor commands (float, firmware units): [command_min, command_max] when armed,
        else 0."""
        c = self.cfg
        self.thrusts = self.allocate(thrust_n, tau_x, tau_y, tau_z)
        out = []
        for ti in self.thrusts:
            cmd = ops.interp(self.xs, self.ys, ti) * c.power_gain
            out.append(ops.select(armed, ops.clamp(cmd, c.command_min, c.command_max), 0.0))
        return tuple(out)
