"""An LQR designed from the MuJoCo model's own linearization, flown from outside the package.

    drone fly --controller examples/lqr.py:Lqr                      # in the C kernel
    drone fly --controller examples/lqr.py:Lqr --controller-impl sil  # as fixed-point C
    drone fly --controller examples/lqr.py:Lqr --gain alt_max_m=0.1  # a softer altitude loop

Design (`design_gains`): `mujoco.mjd_transitionFD` linearizes one 1 kHz physics step of the
drone's MJCF (no floor) about hover (all four rotors at weight / 4); the free body's ten
states the flight software estimates (altitude, roll, pitch, yaw, the three velocities, the
three body rates) are taken in the firmware's FRD axes, the rotor thrusts are mapped to
(collective thrust, three body torques) through the mixer's allocation, five steps make one
200 Hz step, three integrators are appended (altitude error, and the horizontal velocities,
whose integrals hold position), and `scipy.linalg.solve_discrete_are` gives K for Bryson
weights: each state and input divided by the largest deviation the config allows.

`step` is in the traceable style (docs/controllers.md): u = u_hover - K [x - x_ref; z], the
gains are Python constants, the integrators are declared state with ranges, so the same code
runs in Python, in the kernel as C double and in the firmware as fixed point.
"""

from __future__ import annotations

import functools
from dataclasses import astuple, dataclass
from pathlib import Path

import numpy as np

from drone.fsw import ops
from drone.fsw.controllers import Controller, Vehicle
from drone.fsw.controllers.base import tilt_compensation
from drone.signals import ControlOutput, Estimate, Setpoint

MODEL_XML = Path(__file__).resolve().parents[1] / "models" / "rolling_spider" / "rolling_spider.xml"
STATES = ("alt", "roll", "pitch", "yaw", "vx", "vy", "vz", "p", "q", "r", "z_alt", "z_vx", "z_vy")


@dataclass(frozen=True)
class LqrConfig:
    # Bryson weights: the largest deviation of each state / input the design accepts (SI)
    alt_max_m: float = 0.05  # m
    tilt_max_rad: float = 0.1  # roll, pitch, rad
    yaw_max_rad: float = 0.3  # rad
    vel_xy_max_m_s: float = 0.5  # m/s
    vz_max_m_s: float = 0.3  # m/s
    # p, q, rad/s: small, so the rates are damped hard; the linearization has no motor lag
    # (MuJoCo's actuators are instant), which the motors' lag needs (at a 0.07 s lag 2 rad/s
    # turned it over; at the fitted 0.0475 s it still flies)
    rate_xy_max_rad_s: float = 0.5
    rate_z_max_rad_s: float = 2.0  # r, rad/s
    i_alt_max_m_s: float = 0.05  # altitude-error integral, m s
    i_xy_max_m: float = 0.5  # velocity integrals (position), m
    thrust_max_dev_n: float = 0.2  # N
    torque_max_nm: float = 0.002  # roll/pitch torque, N m
    yaw_torque_max_nm: float = 0.0005  # N m
    # limits (as the PID's)
    thrust_min_n: float = 0.05  # N
    thrust_max_n: float = 1.2  # N
    torque_limit_nm: float = 0.012  # |tau_x|, |tau_y|, N m
    yaw_torque_limit_nm: float = 0.001  # |tau_z|, N m
    i_limit_alt_m_s: float = 0.3  # |altitude integral|, m s
    i_limit_xy_m: float = 2.0  # |velocity integrals|, m
    integrate_above_m: float = 0.1  # integrators run above this estimated altitude, m
    i_band_vz_m_s: float = 0.15  # ... and the altitude one while |vz| is below this, m/s


def linearize(xml: Path = MODEL_XML, dt_s: float = 0.005):
    """(A, B, weight N) of one flight-software period about hover: x = the ten estimated
    states (FRD, alt up), u = (thrust N, tau_x, tau_y, tau_z N m, FRD)."""
    import mujoco

    from drone.fsw.mixer import DEFAULT_ROTOR_XY, DEFAULT_SPIN, K_OVER_B

    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "rolling_spider")
    weight = float(m.body_subtreemass[body]) * float(-m.opt.gravity[2])
    d.qpos[2] = 1.0
    d.ctrl[:4] = weight / 4.0
    mujoco.mj_forward(m, d)
    nx = 2 * m.nv + m.na
    a, b = np.zeros((nx, nx)), np.zeros((nx, m.nu))
    mujoco.mjd_transitionFD(m, d, 1e-6, True, a, b, None, None)
    # MuJoCo (world z up, body x forward y left z up) -> estimate (alt up, FRD angles / rates)
    idx = [2, 3, 4, 5, m.nv + 0, m.nv + 1, m.nv + 2, m.nv + 3, m.nv + 4, m.nv + 5]
    sign = np.diag([1, 1, -1, -1, 1, -1, 1, 1, -1, -1.0])
    a10 = sign @ a[np.ix_(idx, idx)] @ sign
    alloc = np.array([[1.0] * 4, [-y for _, y in DEFAULT_ROTOR_XY], [x for x, _ in DEFAULT_ROTOR_XY],
                      [-s * K_OVER_B for s in DEFAULT_SPIN]])
    b10 = sign @ b[idx, :4] @ np.linalg.inv(alloc)
    n = int(round(dt_s / m.opt.timestep))
    ad, bd = np.eye(10), np.zeros_like(b10)
    for _ in range(n):
        bd = bd + ad @ b10
        ad = a10 @ ad
    return ad, bd, weight


@functools.lru_cache(maxsize=16)
def design_gains(cfg: LqrConfig, dt_s: float = 0.005) -> tuple[tuple[float, ...], ...]:
    """K (4 x 13, rows thrust, tau_x, tau_y, tau_z; columns `STATES`)."""
    from scipy.linalg import solve_discrete_are

    ad, bd, _ = linearize(dt_s=dt_s)
    a = np.eye(13)
    a[:10, :10] = ad
    b = np.zeros((13, 4))
    b[:10] = bd
    # integrators: z_alt += dt alt, z_vx += dt vx, z_vy += dt vy (errors, the reference is 0)
    for row, col in ((10, 0), (11, 4), (12, 5)):
        a[row, :10] = dt_s * ad[col]
        b[row] = dt_s * bd[col]
    c = cfg
    x_max = [c.alt_max_m, c.tilt_max_rad, c.tilt_max_rad, c.yaw_max_rad, c.vel_xy_max_m_s,
             c.vel_xy_max_m_s, c.vz_max_m_s, c.rate_xy_max_rad_s, c.rate_xy_max_rad_s,
             c.rate_z_max_rad_s, c.i_alt_max_m_s, c.i_xy_max_m, c.i_xy_max_m]
    u_max = [c.thrust_max_dev_n, c.torque_max_nm, c.torque_max_nm, c.yaw_torque_max_nm]
    q = np.diag(1.0 / np.square(x_max))
    r = np.diag(1.0 / np.square(u_max))
    p = solve_discrete_are(a, b, q, r)
    k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    k[np.abs(k) < 1e-9 * np.abs(k).max(axis=1, keepdims=True)] = 0.0  # decoupled: exact zeros
    return tuple(tuple(float(v) for v in row) for row in k)


class Lqr(Controller):
    NAME = "lqr"
    CONFIG = LqrConfig
    STATE_FIELDS = ("i_alt", "i_vx", "i_vy")
    INTERNAL_FIELDS = ("i_alt", "i_vx", "i_vy")

    def __init__(self, config: LqrConfig | None = None, vehicle: Vehicle = Vehicle()) -> None:
        self.cfg = config if config is not None else LqrConfig()
        self.dt = vehicle.dt_s
        self.weight_n = vehicle.weight_n
        self.k = design_gains(self.cfg, vehicle.dt_s)
        self.reset()

    @property
    def STATE_RANGES(self) -> dict:  # noqa: N802 (the protocol's name); for the firmware
        c = self.cfg
        return {"i_alt": (-c.i_limit_alt_m_s, c.i_limit_alt_m_s),
                "i_vx": (-c.i_limit_xy_m, c.i_limit_xy_m),
                "i_vy": (-c.i_limit_xy_m, c.i_limit_xy_m)}

    def step(self, est: Estimate, sp: Setpoint) -> ControlOutput:
        c, dt = self.cfg, self.dt
        e_alt = est.alt_m - sp.alt_m
        x = (e_alt, est.roll_rad - sp.roll_rad, est.pitch_rad - sp.pitch_rad,
             ops.wrap_pi(est.yaw_rad - sp.yaw_rad), est.vx_m_s, est.vy_m_s, est.vz_up_m_s,
             est.p_rad_s, est.q_rad_s, est.r_rad_s, self.i_alt, self.i_vx, self.i_vy)
        u = []
        for row in self.k:  # u = -K x, the gains are constants
            acc = 0.0
            for kj, xj in zip(row, x):
                if kj != 0.0:
                    acc = acc - kj * xj
            u.append(acc)
        lim, ylim = c.torque_limit_nm, c.yaw_torque_limit_nm
        thrust = ops.clamp(self.weight_n * tilt_compensation(est.roll_rad, est.pitch_rad) + u[0],
                           c.thrust_min_n, c.thrust_max_n)
        # integrators (forward Euler), only when armed and airborne; cleared when disarmed
        air = ops.logical_and(sp.armed, est.alt_m > c.integrate_above_m)
        steady = ops.logical_and(air, ops.absolute(est.vz_up_m_s) < c.i_band_vz_m_s)
        flow = ops.logical_and(air, est.vel_valid)
        ia, ix = c.i_limit_alt_m_s, c.i_limit_xy_m
        self.i_alt = ops.select(sp.armed, ops.select(
            steady, ops.clamp(self.i_alt + dt * e_alt, -ia, ia), self.i_alt), 0.0)
        self.i_vx = ops.select(sp.armed, ops.select(
            flow, ops.clamp(self.i_vx + dt * est.vx_m_s, -ix, ix), self.i_vx), 0.0)
        self.i_vy = ops.select(sp.armed, ops.select(
            flow, ops.clamp(self.i_vy + dt * est.vy_m_s, -ix, ix), self.i_vy), 0.0)
        return ControlOutput(thrust, ops.clamp(u[1], -lim, lim), ops.clamp(u[2], -lim, lim),
                             ops.clamp(u[3], -ylim, ylim))


if __name__ == "__main__":  # print the design
    np.set_printoptions(precision=4, suppress=True, linewidth=140)
    ad, bd, w = linearize()
    print("weight", w, "N")
    print("K (rows thrust, tau_x, tau_y, tau_z; columns", ", ".join(STATES), ")")
    print(np.array(design_gains(LqrConfig())))
    print("closed-loop |eig| max", max(abs(np.linalg.eigvals(ad - bd @ np.array(design_gains(LqrConfig()))[:, :10]))))
