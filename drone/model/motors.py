"""Motor dynamics over one control period, in plain floats (the 200 Hz hot path).

Rotor speed w follows a first-order lag toward its steady speed w_ss with time constant tau:
    dw/dt = (w_ss - w) / tau   ->   w(t) = w_ss + (w0 - w_ss) exp(-t / tau)
Commands are held for the whole period, so this closed form is exact. The steady speed is the
table's rotor speed at the command, scaled by V / V_table (a DC motor's speed is proportional to
its voltage; thrust then follows the table's thrust-speed pairs, ~ (V / V_table)^2). The thrust
MuJoCo applies over the period is the *mean* thrust, the integral of thrust(w(t)) / h by
3-point Gauss-Legendre quadrature (exact for quadratics in t; error far below the table's own), so
the impulse is right. At steady state it reproduces the table exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from drone.model.thrust_table import ThrustTable

# Gauss-Legendre nodes and weights on [0, 1]
_GL_X = (0.5 - math.sqrt(15.0) / 10.0, 0.5, 0.5 + math.sqrt(15.0) / 10.0)
_GL_W = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)


@dataclass
class MotorBank:
    """Four motors; `omega` holds each rotor's unsigned speed (rad/s)."""

    table: ThrustTable
    tau_s: float  # first-order time constant of rotor speed
    table_voltage_v: float  # terminal voltage the table represents
    command_min: float = 10.0  # units, when armed
    command_max: float = 500.0  # units
    omega: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])  # rad/s, unsigned

    def clamp(self, command: float, armed: bool) -> float:
        """Firmware rule: [command_min, command_max] when armed, 0 when disarmed."""
        if not armed:
            return 0.0
        c = float(command)
        if c != c:  # NaN from a broken controller: treat as the lowest command
            return self.command_min
        return self.command_min if c < self.command_min else self.command_max if c > self.command_max else c

    def steady_speed(self, command: float, voltage_v: float) -> float:
        """w_ss (rad/s) of a clamped command at a terminal voltage."""
        if command <= 0.0 or voltage_v <= 0.0:
            return 0.0
        return self.table.rotor_speed(command) * voltage_v / self.table_voltage_v

    def advance(self, commands, armed: bool, voltage_v: float, h_s: float) -> list[float]:
        """Hold `commands` for h_s seconds: update `omega` to the end of the period and return
        the four mean thrusts (N) over it."""
        a = math.exp(-h_s / self.tau_s)
        thrust_of = self.table.thrust_for_rotor_speed
        ex = [math.exp(-h_s * x / self.tau_s) for x in _GL_X]
        means = []
        for i in range(4):
            w_ss = self.steady_speed(self.clamp(commands[i], armed), voltage_v)
            d = self.omega[i] - w_ss
            means.append(sum(wt * thrust_of(w_ss + d * e) for wt, e in zip(_GL_W, ex)))
            self.omega[i] = w_ss + d * a
        return means

    def settle(self, command: float, voltage_v: float) -> None:
        """Put every rotor at its steady speed for `command` (e.g. starting in the air)."""
        w = self.steady_speed(command, voltage_v)
        self.omega = [w, w, w, w]
