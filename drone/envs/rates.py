"""The flight software's controller for the environments' `thrust_rates` action: the PID
(which flies the calibration and the takeoff, and keeps its integrators), and, once the agent
has taken over, a collective thrust and body-rate loop in its place:

    thrust = clamp(cmd_thrust_n, thrust_min_n, thrust_max_n)
    tau_x = clamp(kp_rate_roll * (cmd_p - est.p), +-torque_limit), tau_y likewise with q,
    tau_z = clamp(kp_rate_yaw * (cmd_r - est.r), +-yaw_torque_limit)

then the same mixer and supervisor as every controller. The commands are state of the
controller (declared, so the traced C holds them: `drone.envs.sim` writes them into the
generated step's state each cycle); the step itself never changes them.
"""

from __future__ import annotations

from dataclasses import dataclass

from drone.fieldspec import spec
from drone.fsw import ops
from drone.fsw.controllers.base import Vehicle
from drone.fsw.controllers.pid import PidConfig, PidController
from drone.signals import ControlOutput, Estimate, Setpoint

COMMANDS = ("cmd_thrust_n", "cmd_p_rad_s", "cmd_q_rad_s", "cmd_r_rad_s")  # the action's order


@dataclass(frozen=True)
class RatePidConfig(PidConfig):
    # body-rate loop, torque per rad/s of rate error (time constants J / k: 23, 23, 68 ms)
    kp_rate_roll_nm_s_rad: float = spec(0.003, lo=0.0, hi=0.1, unit="N m s/rad")
    kp_rate_pitch_nm_s_rad: float = spec(0.004, lo=0.0, hi=0.1, unit="N m s/rad")
    kp_rate_yaw_nm_s_rad: float = spec(0.002, lo=0.0, hi=0.1, unit="N m s/rad")


class RatePid(PidController):
    NAME = "rate_pid"
    CONFIG = RatePidConfig
    STATE_FIELDS = PidController.STATE_FIELDS + ("cmd_active",) + COMMANDS

    def __init__(self, config: RatePidConfig | None = None, vehicle: Vehicle = Vehicle()) -> None:
        super().__init__(config if config is not None else RatePidConfig.design(vehicle), vehicle)

    def step(self, est: Estimate, sp: Setpoint) -> ControlOutput:
        u = super().step(est, sp)
        c = self.cfg
        on = self.cmd_active > 0.5
        lim, ylim = c.torque_limit_nm, c.yaw_torque_limit_nm
        thrust = ops.clamp(self.cmd_thrust_n, c.thrust_min_n, c.thrust_max_n)
        tau_x = ops.clamp(c.kp_rate_roll_nm_s_rad * (self.cmd_p_rad_s - est.p_rad_s), -lim, lim)
        tau_y = ops.clamp(c.kp_rate_pitch_nm_s_rad * (self.cmd_q_rad_s - est.q_rad_s), -lim, lim)
        tau_z = ops.clamp(c.kp_rate_yaw_nm_s_rad * (self.cmd_r_rad_s - est.r_rad_s), -ylim, ylim)
        return ControlOutput(ops.select(on, thrust, u.thrust_n), ops.select(on, tau_x, u.tau_x_nm),
                             ops.select(on, tau_y, u.tau_y_nm), ops.select(on, tau_z, u.tau_z_nm))
