"""`pid`: discrete cascaded PID — the thesis's third experiment, the one that hovers.

Attitude (roll, pitch): PID on the angle error with the derivative on the measured body rate
(no derivative kick on setpoint steps). Yaw: PD, derivative on the measured rate. Altitude: PID
on the altitude error, derivative on the estimated vertical speed, plus gravity feed-forward
(weight x 1/(cos roll cos pitch), as a bounded series), so the integrator only trims.
Anti-windup: integrators run only when armed (the altitude one only when airborne: estimated
altitude above `integrate_above_m`; the attitude ones above `integrate_att_above_m`, by default
from arming, so a motor mismatch is trimmed from lift-off), only while the error is within `i_band` of the setpoint (integral
separation: no integral build-up during large steps), not while the output is saturated in the
error's direction (conditional integration), and are clamped to their limits. Outputs are
clamped too. Integration is forward Euler: i += ki * e * dt.

Gains (SI) come from `PidConfig.design`: each loop is the plant J s^2 (J = inertia, or mass for
altitude) under PD, placed at natural frequency w and damping zeta (kp = J w^2,
kd = 2 zeta w J), with the integral zero at a fraction of w (ki = kp w r). Roll and pitch add
the motor lag tau (`Vehicle.motor_tau_s`, the model's `motor_tau_s`, so a drone of other
motors gets its own gains) to the D term: kd += lag_margin x tau x kp. Under PD,
J s^2 (tau s + 1) is stable only while kd/kp > tau (Routh), so kd/kp = 2 zeta / w + 2 tau keeps
it stable to twice the lag it was designed for (the stability envelope's motor_tau x2), with
2 zeta / w left for the 5 ms sample + 5 ms delay; without that term twice the real flights'
lag turns the drone over (tests/test_stability.py's motor_tau x2 corner).
w = 15 rad/s, zeta 0.8, r = 1/8 for roll/pitch (default `Vehicle`, tau 0.0475 s:
kp_roll = 0.0132 N m/rad, kd_roll = 0.00141 + 0.00126 = 0.0027 N m s/rad; RSE's published
roll gains, which flew the real drone, are 0.02 and 0.003: kd/kp = 0.15 s); yaw w = 6 rad/s,
zeta 0.9, PD (its drag-torque authority is small); altitude w = 4 rad/s, zeta 0.9, r = 1/4
(kp = 1.09 N/m, ki = 1.09 N/(m s), kd = 0.49 N s/m), with the integrator frozen while the
vertical speed exceeds 0.15 m/s so that steps and the takeoff ramp do not wind it up. On the
MuJoCo plant the 1.1 -> 1.6 m step then rises (10-90 %) in 0.64 s with 3.1 % overshoot and
settles (2 %) in 2.5 s (`drone fly --mission step --json`: `step_rise_time_s`,
`step_overshoot_pct`, `step_settling_time_s`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from drone.fieldspec import spec
from drone.frames import GRAVITY_M_S2

from drone.fsw import ops
from drone.fsw.approx import cos_sin_angle
from drone.fsw.controllers.base import Controller, Vehicle, tilt_compensation
from drone.signals import ControlOutput, Estimate, Setpoint

PI = math.pi


@dataclass(frozen=True)
class PidConfig:
    """The gains and limits, each declared with its physical range (`drone.fieldspec`):
    `drone fly --gain` and `fly(gains=...)` are checked against it before a flight, and the
    firmware's fixed-point formats fit every configuration within those ranges."""

    kp_roll_nm_rad: float = spec(lo=0.0, hi=1.0, unit="N m/rad")
    ki_roll_nm_rad_s: float = spec(lo=0.0, hi=10.0, unit="N m/(rad s)")
    kd_roll_nm_s_rad: float = spec(lo=0.0, hi=0.1, unit="N m s/rad")  # on the measured rate
    kp_pitch_nm_rad: float = spec(lo=0.0, hi=1.0, unit="N m/rad")
    ki_pitch_nm_rad_s: float = spec(lo=0.0, hi=10.0, unit="N m/(rad s)")
    kd_pitch_nm_s_rad: float = spec(lo=0.0, hi=0.1, unit="N m s/rad")
    kp_yaw_nm_rad: float = spec(lo=0.0, hi=1.0, unit="N m/rad")
    kd_yaw_nm_s_rad: float = spec(lo=0.0, hi=0.1, unit="N m s/rad")
    kp_alt_n_m: float = spec(lo=0.0, hi=20.0, unit="N/m")
    ki_alt_n_m_s: float = spec(lo=0.0, hi=20.0, unit="N/(m s)")
    kd_alt_n_s_m: float = spec(lo=0.0, hi=10.0, unit="N s/m")  # on the estimated vertical speed
    i_limit_att_nm: float = spec(0.002, lo=0.0, hi=0.05, unit="N m")  # |roll/pitch integral| limit
    # |altitude integral| limit, N: 45 % of the weight, enough for the sweep's worst thrust deficit
    # (thrust x0.85, mass x1.1, a sagging battery: ~0.22 N)
    i_limit_alt_n: float = spec(0.3, lo=0.0, hi=2.0, unit="N")
    # integrate attitude only within this error
    i_band_att_rad: float = spec(0.2, lo=0.0, hi=PI, unit="rad")
    # integrate altitude only within this error, m: wider than the P-only error of that deficit
    # (0.22 N / kp_alt ~ 0.2 m), or the integrator would never engage; the |vz| band below keeps
    # it off during climbs and steps
    i_band_alt_m: float = spec(0.5, lo=0.0, hi=10.0, unit="m")
    # ... and while the estimated |vertical speed| is below this
    i_band_vz_m_s: float = spec(0.15, lo=0.0, hi=10.0, unit="m/s")
    torque_limit_nm: float = spec(0.012, lo=0.0, hi=0.05, unit="N m")  # |tau_x|, |tau_y| limit
    yaw_torque_limit_nm: float = spec(0.001, lo=0.0, hi=0.01, unit="N m")  # |tau_z| limit
    # thrust clamp; the two ranges meet at 0.5 N, so min <= max whatever is chosen
    thrust_min_n: float = spec(0.05, lo=0.0, hi=0.5, unit="N")
    thrust_max_n: float = spec(1.2, lo=0.5, hi=2.5, unit="N")
    # altitude integrator frozen below this estimated altitude
    integrate_above_m: float = spec(0.1, lo=-1.0, hi=10.0, unit="m")
    # attitude integrators: the same (-1: whenever armed, so a motor mismatch is trimmed from
    # lift-off; the clamp bounds what the ground adds)
    integrate_att_above_m: float = spec(-1.0, lo=-1.0, hi=10.0, unit="m")
    weight_n: float = spec(0.068 * GRAVITY_M_S2, lo=0.0, hi=2.5, unit="N")  # gravity feed-forward
    # Velocity hold (outer loop on the optical-flow velocity estimate): tilt against horizontal
    # velocity, added to the mission's roll/pitch setpoints (which act as feed-forward). The
    # loop v' = g * angle under angle = -kv * v has its pole at g * kv = 1.5 rad/s, a decade
    # below the attitude loop; off (0) when the estimate is not anchored by recent flow.
    kv_rad_s_m: float = spec(0.15, lo=0.0, hi=2.0, unit="rad s/m")  # rad of tilt per m/s
    vel_tilt_limit_rad: float = spec(0.15, lo=0.0, hi=1.0, unit="rad")  # |tilt| it may add
    # Setpoint modes (drone.signals): in velocity mode the hold's reference is the setpoint's
    # velocity; in position mode it is kp_pos x the position error (turned into the heading
    # frame), limited to vel_ref_limit, plus the setpoint's velocity as feed-forward (in position
    # mode vx_m_s, vy_m_s are the path's velocity in the takeoff frame, as x_m, y_m; 0 holds a
    # point); pole at kp_pos = 0.5 rad/s, a third of the velocity loop's
    kp_pos_1_s: float = spec(0.5, lo=0.0, hi=5.0, unit="1/s")  # m/s of velocity ref per m of error
    vel_ref_limit_m_s: float = spec(0.5, lo=0.0, hi=3.0, unit="m/s")  # |velocity ref| (position)

    @classmethod
    def design(cls, v: Vehicle = Vehicle(), w_att: float = 15.0, zeta_att: float = 0.8,
               w_yaw: float = 6.0, zeta_yaw: float = 0.9, w_alt: float = 4.0,
               zeta_alt: float = 0.9, ki_ratio_att: float = 1 / 8, ki_ratio_alt: float = 1 / 4,
               lag_margin: float = 2.0, **kw) -> "PidConfig":
        """Gains by pole placement (see the module docstring); w in rad/s, the integral zero at
        `ki_ratio` x w, the attitude D zero kp/kd below 1 / (`lag_margin` x the motor lag);
        `kw` overrides fields."""
        def pid(j, w, z, ratio=0.0):
            kp = j * w * w
            return kp, kp * w * ratio, 2.0 * z * w * j

        def pid_att(j):  # plus the motor lag's D: the zero kp/kd below 1 / (lag_margin tau)
            kp, ki, kd = pid(j, w_att, zeta_att, ki_ratio_att)
            return kp, ki, kd + lag_margin * v.motor_tau_s * kp

        r = pid_att(v.ixx_kgm2)
        p = pid_att(v.iyy_kgm2)
        a = pid(v.mass_kg, w_alt, zeta_alt, ki_ratio_alt)
        y = pid(v.izz_kgm2, w_yaw, zeta_yaw)
        base = cls(r[0], r[1], r[2], p[0], p[1], p[2], y[0], y[2], a[0], a[1], a[2],
                   weight_n=v.weight_n)
        return replace(base, **kw)


def _integrate(i, ki_e_dt, limit, active, e, band, u_unsat, u_lo, u_hi):
    """One anti-windup integrator step (conditional integration + clamping)."""
    pushing_out = ops.logical_or(ops.logical_and(u_unsat >= u_hi, e > 0.0),
                                 ops.logical_and(u_unsat <= u_lo, e < 0.0))
    ok = ops.logical_and(ops.logical_and(active, ops.absolute(e) < band),
                         ops.logical_not(pushing_out))
    return ops.clamp(ops.select(ok, i + ki_e_dt, i), -limit, limit)


class PidController(Controller):
    NAME = "pid"
    CONFIG = PidConfig
    STATE_FIELDS = ("i_roll", "i_pitch", "i_alt")
    INTERNAL_FIELDS = ("p_roll", "i_roll", "d_roll", "p_pitch", "i_pitch", "d_pitch",
                       "p_yaw", "d_yaw", "p_alt", "i_alt", "d_alt", "ff_alt", "v_roll", "v_pitch")

    def __init__(self, config: PidConfig | None = None, vehicle: Vehicle = Vehicle()) -> None:
        self.cfg = config if config is not None else PidConfig.design(vehicle)
        self.dt = vehicle.dt_s
        self.reset()

    def step(self, est: Estimate, sp: Setpoint) -> ControlOutput:
        c, dt = self.cfg, self.dt
        active = ops.logical_and(sp.armed, est.alt_m > c.integrate_above_m)
        active_att = ops.logical_and(sp.armed, est.alt_m > c.integrate_att_above_m)
        lim = c.torque_limit_nm
        # velocity hold: moving right (vy > 0) -> roll left; moving forward -> pitch up; the
        # reference velocity is 0 in attitude mode, the setpoint's in velocity mode, and from
        # the position error (turned from the takeoff frame into the heading frame) in position
        hold = ops.logical_and(active, est.vel_valid)
        vlim = c.vel_tilt_limit_rad
        cy, sy = cos_sin_angle(est.yaw_rad)
        ex, ey = sp.x_m - est.x_m, sp.y_m - est.y_m
        rl = c.vel_ref_limit_m_s
        fvx, fvy = sp.vx_m_s, sp.vy_m_s  # position mode: the path's velocity, feed-forward
        v_fwd = ops.clamp(c.kp_pos_1_s * (cy * ex + sy * ey), -rl, rl) + (cy * fvx + sy * fvy)
        v_right = ops.clamp(c.kp_pos_1_s * (cy * ey - sy * ex), -rl, rl) + (cy * fvy - sy * fvx)
        ref_x = ops.select(sp.mode_x < 0.5, v_fwd, ops.select(sp.mode_x < 1.5, sp.vx_m_s, 0.0))
        ref_y = ops.select(sp.mode_y < 0.5, v_right, ops.select(sp.mode_y < 1.5, sp.vy_m_s, 0.0))
        att_x, att_y = sp.mode_x > 1.5, sp.mode_y > 1.5
        self.v_roll = ops.select(hold, ops.clamp(-c.kv_rad_s_m * ops.select(
            att_y, est.vy_m_s, est.vy_m_s - ref_y), -vlim, vlim), 0.0)
        self.v_pitch = ops.select(hold, ops.clamp(c.kv_rad_s_m * ops.select(
            att_x, est.vx_m_s, est.vx_m_s - ref_x), -vlim, vlim), 0.0)
        # roll
        e = ops.wrap_pi(sp.roll_rad + self.v_roll - est.roll_rad)
        self.p_roll = c.kp_roll_nm_rad * e
        self.d_roll = -c.kd_roll_nm_s_rad * est.p_rad_s
        u = self.p_roll + self.i_roll + self.d_roll
        self.i_roll = ops.select(sp.armed, _integrate(
            self.i_roll, c.ki_roll_nm_rad_s * dt * e, c.i_limit_att_nm, active_att, e,
            c.i_band_att_rad, u, -lim, lim), 0.0)
        tau_x = ops.clamp(self.p_roll + self.i_roll + self.d_roll, -lim, lim)
        # pitch
        e = sp.pitch_rad + self.v_pitch - est.pitch_rad
        self.p_pitch = c.kp_pitch_nm_rad * e
        self.d_pitch = -c.kd_pitch_nm_s_rad * est.q_rad_s
        u = self.p_pitch + self.i_pitch + self.d_pitch
        self.i_pitch = ops.select(sp.armed, _integrate(
            self.i_pitch, c.ki_pitch_nm_rad_s * dt * e, c.i_limit_att_nm, active_att, e,
            c.i_band_att_rad, u, -lim, lim), 0.0)
        tau_y = ops.clamp(self.p_pitch + self.i_pitch + self.d_pitch, -lim, lim)
        # yaw (PD; in rate mode D on the rate error alone)
        rate = sp.mode_yaw > 0.5
        self.p_yaw = ops.select(rate, 0.0, c.kp_yaw_nm_rad * ops.wrap_pi(sp.yaw_rad - est.yaw_rad))
        self.d_yaw = ops.select(rate, c.kd_yaw_nm_s_rad * (sp.yaw_rate_rad_s - est.r_rad_s),
                                -c.kd_yaw_nm_s_rad * est.r_rad_s)
        ylim = c.yaw_torque_limit_nm
        tau_z = ops.clamp(self.p_yaw + self.d_yaw, -ylim, ylim)
        # altitude (in velocity mode: D on the climb-rate error, no P, the integrator frozen)
        climb = sp.mode_z > 0.5
        e = sp.alt_m - est.alt_m
        comp = tilt_compensation(est.roll_rad, est.pitch_rad)
        self.ff_alt = c.weight_n * comp
        self.p_alt = ops.select(climb, 0.0, c.kp_alt_n_m * e * comp)
        self.d_alt = ops.select(climb, c.kd_alt_n_s_m * (sp.vz_up_m_s - est.vz_up_m_s) * comp,
                                -c.kd_alt_n_s_m * est.vz_up_m_s * comp)
        u = self.ff_alt + self.p_alt + self.i_alt + self.d_alt
        steady = ops.logical_and(ops.logical_and(active, ops.logical_not(climb)),
                                 ops.absolute(est.vz_up_m_s) < c.i_band_vz_m_s)
        self.i_alt = ops.select(sp.armed, _integrate(
            self.i_alt, c.ki_alt_n_m_s * dt * e, c.i_limit_alt_n, steady, e, c.i_band_alt_m,
            u, c.thrust_min_n, c.thrust_max_n), 0.0)
        thrust = ops.clamp(self.ff_alt + self.p_alt + self.i_alt + self.d_alt,
                           c.thrust_min_n, c.thrust_max_n)
        return ControlOutput(thrust, tau_x, tau_y, tau_z)
