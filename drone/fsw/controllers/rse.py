"""`rse`: MIT's RollingSpiderEdu (RSE) PID controller, the one that flew most real logs.

Structure and gains are RSE's Simulink `ControllerPID` (RollingSpiderEdu,
MIT_MatlabToolbox/trunk/matlab/Simulation/controllers/controller_PID/controller_PID.mdl, the
block named in brackets; the same numbers are in the generated parameter struct,
MIT_MatlabToolbox/trunk/embcode/rsedu_control.c lines 497-569), rewritten in FRD/SI with
altitude up instead of RSE's NED z:

* XY (position mode): the position error from the takeoff point, turned into the heading frame
  ['inverse rotation Function'], saturated to +-3 m ['Saturation', .c lines 510-515], through
  P_xy = [-0.24, 0.24] ['P_xy', .c line 520] plus D_xy = [0.1, -0.1] x the velocity
  ['D_xy', .c line 509]: pitch_ref = -0.24 e_fwd + 0.1 v_fwd, roll_ref = 0.24 e_right -
  0.1 v_right. Beyond RSE: the D term acts on (velocity - the setpoint's velocity), so a path's
  velocity is a feed-forward (0 for a point: RSE's law); velocity mode keeps that D term alone
  (RSE has no velocity mode). Attitude mode flies roll_rad / pitch_rad as RSE's orient_ref
  ['Switch_refAtt'], without any drift damping (as RSE).
* Pitch / roll: PID on the angle error, P_pr = [0.013; 0.02] N m/rad (pitch; roll) ['P_pr',
  .c line 537], D_pr = [0.002; 0.003] N m s/rad on the measured rate q, p ['D_pr', .c line
  557], I_pr = 0.01 N m/(rad s) ['I_pr', .c line 550] on a forward-Euler integrator with
  T = 0.005 s, limited to +-2 rad s ['Discrete-Time Integrator', .c lines 538-547], whose
  anti-windup is a leak: the integrator's input is e - 0.001 x its output one step late
  ['antiWU_Gain', 'Delay', .c lines 521-526].
* Yaw: PD, P_yaw = 0.004 N m/rad ['P_yaw', .c line 527], D_yaw = 0.3 x 0.004 = 0.0012 N m s/rad
  on the measured rate r ['D_yaw', .c line 530]. Yaw-rate mode: D on the rate error alone.
* Altitude: PD, P_z = 0.8 N/m ['P_z', .c line 502], D_z = 0.3 N s/m on the vertical speed
  ['D_z', .c line 499], plus the weight as feed-forward ['w0' = -quad.g * quad.M; here the flown
  model's weight], no tilt compensation (as RSE); the total limited to 4 x 0.92 x the per-motor
  maximum thrust ['SaturationThrust'; 0.92 = totalThrust_maxRelative, 0.32664 N =
  motorsThrustperMotor_max, .c lines 166-167]. Climb-rate mode: D on the climb-rate error alone.
* Takeoff ['TakeoffOrControl_Switch', 'takeoff_gain']: for the first `takeoff_cycles` = 200
  armed cycles (rsedu_control.c line 32, takeoffCycles; they follow the 400 calibration cycles,
  line 31, which here are the mission's disarmed calibration) the thrust is the weight x
  (1 + 0.12) ['takeoff_gain', parameters_estimationcontrol.m line 96, .c line 165] with the
  altitude loop off; then the altitude PD takes over (rsedu_control.c lines 1254-1279).
"""

from __future__ import annotations

from dataclasses import dataclass

from drone.fieldspec import spec
from drone.fsw import ops
from drone.fsw.approx import cos_sin_angle
from drone.fsw.controllers.base import Controller, Vehicle
from drone.signals import ControlOutput, Estimate, Setpoint


@dataclass(frozen=True)
class RseConfig:
    """RSE's gains (module docstring: where each comes from), SI units, FRD."""

    p_xy_rad_m: float = spec(0.24, lo=0.0, hi=2.0, unit="rad/m")  # P_xy
    d_xy_rad_s_m: float = spec(0.1, lo=0.0, hi=2.0, unit="rad s/m")  # D_xy
    xy_error_limit_m: float = spec(3.0, lo=0.0, hi=20.0, unit="m")  # Saturation
    kp_pitch_nm_rad: float = spec(0.013, lo=0.0, hi=0.2, unit="N m/rad")  # P_pr(1)
    kp_roll_nm_rad: float = spec(0.02, lo=0.0, hi=0.2, unit="N m/rad")  # P_pr(2)
    ki_att_nm_rad_s: float = spec(0.01, lo=0.0, hi=0.2, unit="N m/(rad s)")  # I_pr
    kd_pitch_nm_s_rad: float = spec(0.002, lo=0.0, hi=0.05, unit="N m s/rad")  # D_pr(1)
    kd_roll_nm_s_rad: float = spec(0.003, lo=0.0, hi=0.05, unit="N m s/rad")  # D_pr(2)
    i_limit_rad_s: float = spec(2.0, lo=0.0, hi=10.0, unit="rad s")  # integrator limits
    anti_windup_1_s: float = spec(0.001, lo=0.0, hi=1.0, unit="1/s")  # antiWU_Gain
    kp_yaw_nm_rad: float = spec(0.004, lo=0.0, hi=0.1, unit="N m/rad")  # P_yaw
    kd_yaw_nm_s_rad: float = spec(0.0012, lo=0.0, hi=0.05, unit="N m s/rad")  # D_yaw
    kp_alt_n_m: float = spec(0.8, lo=0.0, hi=10.0, unit="N/m")  # P_z
    kd_alt_n_s_m: float = spec(0.3, lo=0.0, hi=10.0, unit="N s/m")  # D_z
    thrust_max_n: float = spec(4 * 0.92 * 0.32664221335170257, lo=0.1, hi=2.5, unit="N")
    takeoff_gain: float = spec(0.12, lo=0.0, hi=1.0)  # thrust above the weight in takeoff
    takeoff_cycles: int = spec(200, lo=0, hi=2000, unit="cycles")  # takeoffCycles


class RseController(Controller):
    NAME = "rse"
    CONFIG = RseConfig
    STATE_FIELDS = ("i_pitch", "i_roll", "i_pitch_late", "i_roll_late", "n_armed")
    INTERNAL_FIELDS = ("ref_pitch", "ref_roll", "p_pitch", "i_pitch_out", "d_pitch", "p_roll",
                       "i_roll_out", "d_roll", "p_yaw", "d_yaw", "p_alt", "d_alt", "takeoff")

    def __init__(self, config: RseConfig | None = None, vehicle: Vehicle = Vehicle()) -> None:
        self.cfg = config if config is not None else RseConfig()
        self.dt, self.weight_n = vehicle.dt_s, vehicle.weight_n
        lim = self.cfg.i_limit_rad_s
        self.STATE_RANGES = {"i_pitch": (-lim, lim), "i_roll": (-lim, lim),
                             "i_pitch_late": (-lim, lim), "i_roll_late": (-lim, lim),
                             "n_armed": (0.0, float(self.cfg.takeoff_cycles) + 1.0)}
        self.reset()

    def _integrate(self, i, late, e):
        """RSE's integrator: output i (inputs up to the last step), next state
        clamp(i + T (e - antiWU x the output one step late))."""
        c = self.cfg
        return ops.clamp(i + self.dt * (e - c.anti_windup_1_s * late), -c.i_limit_rad_s,
                         c.i_limit_rad_s)

    def step(self, est: Estimate, sp: Setpoint) -> ControlOutput:
        c = self.cfg
        armed = sp.armed
        # --- XY: PD on the position error in the heading frame (or attitude references) ------
        cy, sy = cos_sin_angle(est.yaw_rad)
        ex, ey = sp.x_m - est.x_m, sp.y_m - est.y_m
        lim = c.xy_error_limit_m
        e_fwd = ops.clamp(cy * ex + sy * ey, -lim, lim)
        e_right = ops.clamp(cy * ey - sy * ex, -lim, lim)
        pos_x, pos_y = sp.mode_x < 0.5, sp.mode_y < 0.5
        vel_x, vel_y = sp.mode_x < 1.5, sp.mode_y < 1.5  # position or velocity mode
        fvx, fvy = sp.vx_m_s, sp.vy_m_s
        # the reference velocity in the heading frame: the path's (position mode, takeoff
        # frame) or the setpoint's (velocity mode, heading frame)
        vr_fwd = ops.select(pos_x, cy * fvx + sy * fvy, fvx)
        vr_right = ops.select(pos_y, cy * fvy - sy * fvx, fvy)
        p_fwd = ops.select(pos_x, -c.p_xy_rad_m * e_fwd, 0.0)
        p_right = ops.select(pos_y, c.p_xy_rad_m * e_right, 0.0)
        self.ref_pitch = ops.select(vel_x, p_fwd + c.d_xy_rad_s_m * (est.vx_m_s - vr_fwd),
                                    sp.pitch_rad)
        self.ref_roll = ops.select(vel_y, p_right - c.d_xy_rad_s_m * (est.vy_m_s - vr_right),
                                   sp.roll_rad)
        # --- pitch and roll: PID (derivative on the measured rate), leaky integrator ---------
        e_pitch = self.ref_pitch - est.pitch_rad
        e_roll = ops.wrap_pi(self.ref_roll - est.roll_rad)
        self.i_pitch_out, self.i_roll_out = (c.ki_att_nm_rad_s * self.i_pitch,
                                             c.ki_att_nm_rad_s * self.i_roll)
        self.p_pitch, self.p_roll = c.kp_pitch_nm_rad * e_pitch, c.kp_roll_nm_rad * e_roll
        self.d_pitch = -c.kd_pitch_nm_s_rad * est.q_rad_s
        self.d_roll = -c.kd_roll_nm_s_rad * est.p_rad_s
        tau_y = self.p_pitch + self.i_pitch_out + self.d_pitch
        tau_x = self.p_roll + self.i_roll_out + self.d_roll
        i_pitch, i_roll = self.i_pitch, self.i_roll
        self.i_pitch = ops.select(armed, self._integrate(i_pitch, self.i_pitch_late, e_pitch), 0.0)
        self.i_roll = ops.select(armed, self._integrate(i_roll, self.i_roll_late, e_roll), 0.0)
        self.i_pitch_late = ops.select(armed, i_pitch, 0.0)
        self.i_roll_late = ops.select(armed, i_roll, 0.0)
        # --- yaw: PD (rate mode: D on the rate error) -----------------------------------------
        rate = sp.mode_yaw > 0.5
        self.p_yaw = ops.select(rate, 0.0, c.kp_yaw_nm_rad * ops.wrap_pi(sp.yaw_rad - est.yaw_rad))
        self.d_yaw = c.kd_yaw_nm_s_rad * (ops.select(rate, sp.yaw_rate_rad_s, 0.0) - est.r_rad_s)
        tau_z = self.p_yaw + self.d_yaw
        # --- altitude: PD + weight; RSE's takeoff stage first ---------------------------------
        climb = sp.mode_z > 0.5
        self.p_alt = ops.select(climb, 0.0, c.kp_alt_n_m * (sp.alt_m - est.alt_m))
        self.d_alt = c.kd_alt_n_s_m * (ops.select(climb, sp.vz_up_m_s, 0.0) - est.vz_up_m_s)
        n_to = float(c.takeoff_cycles)
        self.takeoff = ops.select(self.n_armed < n_to - 0.5, 1.0, 0.0)
        self.n_armed = ops.select(armed, ops.minimum(self.n_armed + 1.0, n_to + 1.0), 0.0)
        thrust = self.weight_n + ops.select(self.takeoff > 0.5, c.takeoff_gain * self.weight_n,
                                            self.p_alt + self.d_alt)
        return ControlOutput(ops.clamp(thrust, 0.0, c.thrust_max_n), tau_x, tau_y, tau_z)
