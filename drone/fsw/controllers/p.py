"""`p`: proportional negative feedback on attitude and altitude — the thesis's second experiment.

    tau_x = kp_roll (roll_sp - roll)        tau_y = kp_pitch (pitch_sp - pitch)
    tau_z = kp_yaw wrap(yaw_sp - yaw)       thrust = weight + kp_alt (alt_sp - alt)

Gains are what a student would pick: attitude gains that give a ~12 rad/s natural frequency
(kp = I w^2) and an altitude gain of half the weight per metre. With no damping term, the motor
lag (0.0475 s) and one sample of delay add phase lag to an undamped double integrator, so the
oscillations grow: this controller does not hold a stable hover, as in the thesis.
"""

from __future__ import annotations

from dataclasses import dataclass

from drone.fieldspec import spec

from drone.fsw import ops
from drone.fsw.controllers.base import Controller, Vehicle
from drone.signals import ControlOutput, Estimate, Setpoint


@dataclass(frozen=True)
class PConfig:
    """Gains and limits, each with its physical range (`drone.fieldspec`), as PidConfig."""

    kp_roll_nm_rad: float = spec(0.01, lo=0.0, hi=1.0, unit="N m/rad")  # I_xx * (12 rad/s)^2
    kp_pitch_nm_rad: float = spec(0.013, lo=0.0, hi=1.0, unit="N m/rad")  # I_yy * (12 rad/s)^2
    kp_yaw_nm_rad: float = spec(0.003, lo=0.0, hi=1.0, unit="N m/rad")
    kp_alt_n_m: float = spec(0.33, lo=0.0, hi=20.0, unit="N/m")  # half the weight per metre
    torque_limit_nm: float = spec(0.012, lo=0.0, hi=0.05, unit="N m")  # |tau_x|, |tau_y| limit
    yaw_torque_limit_nm: float = spec(0.001, lo=0.0, hi=0.01, unit="N m")  # |tau_z| limit
    thrust_min_n: float = spec(0.0, lo=0.0, hi=0.5, unit="N")  # the ranges meet: min <= max
    thrust_max_n: float = spec(1.2, lo=0.5, hi=2.5, unit="N")


class PController(Controller):
    NAME = "p"
    CONFIG = PConfig
    STATE_FIELDS = ()
    INTERNAL_FIELDS = ("p_roll", "p_pitch", "p_yaw", "p_alt")

    def __init__(self, config: PConfig = PConfig(), vehicle: Vehicle = Vehicle()) -> None:
        self.cfg, self.vehicle = config, vehicle
        self.weight_n = vehicle.weight_n
        self.reset()

    def step(self, est: Estimate, sp: Setpoint) -> ControlOutput:
        c = self.cfg
        self.p_roll = c.kp_roll_nm_rad * (sp.roll_rad - est.roll_rad)
        self.p_pitch = c.kp_pitch_nm_rad * (sp.pitch_rad - est.pitch_rad)
        self.p_yaw = c.kp_yaw_nm_rad * ops.wrap_pi(sp.yaw_rad - est.yaw_rad)
        self.p_alt = c.kp_alt_n_m * (sp.alt_m - est.alt_m)
        lim, ylim = c.torque_limit_nm, c.yaw_torque_limit_nm
        return ControlOutput(
            thrust_n=ops.clamp(self.weight_n + self.p_alt, c.thrust_min_n, c.thrust_max_n),
            tau_x_nm=ops.clamp(self.p_roll, -lim, lim),
            tau_y_nm=ops.clamp(self.p_pitch, -lim, lim),
            tau_z_nm=ops.clamp(self.p_yaw, -ylim, ylim),
        )
