"""A controller in ordinary numpy, flown through the kernel's Python callback.

    drone fly --controller examples/numpy_pd.py:NumpyPD

Attitude PD on (roll, pitch, yaw) with the derivative on the measured body rates, a slow
integral that trims the motors' mismatch, a velocity hold that tilts against the optical-flow
velocity, and an altitude PID with gravity feed-forward; vectors and matrices in numpy, `if`
on measured values, `np.clip`, `%` and `np.cos` on signals. None of that is the traceable style (docs/controllers.md), so
`drone fly` runs it in Python, called back from the C loop, and says so in one line; the
firmware (`--controller-impl fixed | sil | pil`) refuses it, naming the line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drone.fsw.controllers import Controller, Vehicle
from drone.signals import ControlOutput, Estimate, Setpoint


@dataclass(frozen=True)
class NumpyPDConfig:
    w_att_rad_s: float = 15.0  # attitude natural frequency, rad/s (kp = J w^2)
    zeta_att: float = 0.8  # attitude damping ratio (kd = 2 zeta w J)
    w_yaw_rad_s: float = 6.0  # rad/s
    ki_att_1_s: float = 2.0  # attitude integral rate, 1/s (ki = kp x this)
    w_alt_rad_s: float = 4.0  # altitude natural frequency, rad/s
    zeta_alt: float = 0.9
    ki_alt_n_m_s: float = 1.0  # N per (m s)
    kv_rad_s_m: float = 0.15  # tilt per horizontal velocity, rad per m/s
    tilt_limit_rad: float = 0.15  # |tilt| the velocity hold may ask, rad
    torque_limit_nm: float = 0.012  # N m
    yaw_torque_limit_nm: float = 0.001  # N m
    thrust_min_n: float = 0.05  # N
    thrust_max_n: float = 1.2  # N
    i_limit_att_nm: float = 0.002  # N m
    i_limit_alt_n: float = 0.3  # N


class NumpyPD(Controller):
    NAME = "numpy_pd"
    CONFIG = NumpyPDConfig
    STATE_FIELDS = ()  # not traced: the state is the numpy arrays below, reset in reset()
    INTERNAL_FIELDS = ("i_roll", "i_pitch", "i_alt")

    def __init__(self, config: NumpyPDConfig | None = None, vehicle: Vehicle = Vehicle()) -> None:
        self.cfg = c = config if config is not None else NumpyPDConfig()
        self.dt, self.weight_n, self.mass = vehicle.dt_s, vehicle.weight_n, vehicle.mass_kg
        j = np.array([vehicle.ixx_kgm2, vehicle.iyy_kgm2, vehicle.izz_kgm2])
        w = np.array([c.w_att_rad_s, c.w_att_rad_s, c.w_yaw_rad_s])
        kp = j * w ** 2  # N m / rad
        kd = 2.0 * np.array([c.zeta_att, c.zeta_att, 0.9]) * w * j  # N m s / rad
        self.kp_alt = vehicle.mass_kg * c.w_alt_rad_s ** 2
        self.kd_alt = 2.0 * c.zeta_alt * c.w_alt_rad_s * vehicle.mass_kg
        self.gain = np.hstack([np.diag(kp), -np.diag(kd)])  # 3 x 6: PD, N m per (rad, rad/s)
        self.ki_dt = c.ki_att_1_s * kp[:2] * vehicle.dt_s  # attitude integral per step, N m/rad
        self.limit = np.array([c.torque_limit_nm, c.torque_limit_nm, c.yaw_torque_limit_nm])
        self.reset()

    def reset(self) -> None:
        self.i_att = np.zeros(2)  # roll, pitch integrals, N m
        self.i_alt = 0.0
        self.i_roll = self.i_pitch = 0.0

    def step(self, est: Estimate, sp: Setpoint) -> ControlOutput:
        c = self.cfg
        airborne = bool(sp.armed) and est.alt_m > 0.1
        roll_ref, pitch_ref = sp.roll_rad, sp.pitch_rad
        if airborne and est.vel_valid:  # velocity hold: lean against the drift
            lim = c.tilt_limit_rad
            roll_ref += min(max(-c.kv_rad_s_m * est.vy_m_s, -lim), lim)
            pitch_ref += min(max(c.kv_rad_s_m * est.vx_m_s, -lim), lim)
        yaw_err = (sp.yaw_rad - est.yaw_rad + np.pi) % (2.0 * np.pi) - np.pi
        # [attitude errors, body rates] -> torques: one matrix product
        x = np.array([roll_ref - est.roll_rad, pitch_ref - est.pitch_rad, yaw_err,
                      est.p_rad_s, est.q_rad_s, est.r_rad_s])
        tau = self.gain @ x
        if sp.armed:
            self.i_att = np.clip(self.i_att + self.ki_dt * x[:2], -c.i_limit_att_nm,
                                 c.i_limit_att_nm)
        else:
            self.i_att = np.zeros(2)
        tau[:2] += self.i_att
        tau = np.clip(tau, -self.limit, self.limit)
        e_alt = sp.alt_m - est.alt_m
        if airborne and abs(est.vz_up_m_s) < 0.15:
            self.i_alt = min(max(self.i_alt + c.ki_alt_n_m_s * e_alt * self.dt,
                                 -c.i_limit_alt_n), c.i_limit_alt_n)
        elif not sp.armed:
            self.i_alt = 0.0
        comp = 1.0 / (np.cos(est.roll_rad) * np.cos(est.pitch_rad))
        thrust = (self.weight_n + self.kp_alt * e_alt - self.kd_alt * est.vz_up_m_s) * comp \
            + self.i_alt
        self.i_roll, self.i_pitch = float(self.i_att[0]), float(self.i_att[1])
        return ControlOutput(min(max(float(thrust), c.thrust_min_n), c.thrust_max_n),
                             float(tau[0]), float(tau[1]), float(tau[2]))
