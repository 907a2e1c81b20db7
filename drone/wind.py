"""Dryden gusts: the MIL-F-8785C turbulence model as three filters stepped at the control rate.

Spectra (Omega in rad/s of time, V the speed at which the turbulence field passes the drone):
    longitudinal  H_u(s) = sigma_u * K_u / (1 + T_u s)                         T_u = L_u / V
    lateral       H_v(s) = sigma_v * K_v (1 + sqrt(3) T_v s) / (1 + T_v s)^2  T_v = L_v / V
    vertical      H_w(s) = sigma_w * K_w (1 + sqrt(3) T_w s) / (1 + T_w s)^2  T_w = L_w / V
with K chosen so each output's stationary standard deviation is exactly its sigma. Their
autocorrelations are the Dryden ones: R_u(tau) = sigma^2 exp(-tau/T), R_v(tau) = R_w(tau) =
sigma^2 (1 - tau / (2 T)) exp(-tau/T).

Each filter is discretized exactly for white-noise input (matrix exponential and the Van Loan
integral of the noise covariance, computed once at construction), so the samples have the
continuous process's statistics at any step; the state starts drawn from the stationary
distribution, so the gust is stationary from t = 0. `step()` uses plain floats and a block of
pre-drawn normals: cheap enough for the 200 Hz loop.

Axes: the turbulence axes are the world's, in firmware convention (x north/forward, y east/right,
z down): u along x, v along y, w along z. No mean wind (gusts only).

`DrydenConfig.low_altitude(sigma)`: MIL-F-8785C low-altitude scales (h in ft, valid 10-1000 ft;
a drone at 1.1 m flies below that range, so h is clamped to 10 ft, stated as assumed):
    L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_w = sigma_u (0.177 + 0.000823 h)^0.4
`sigma_m_s` is the horizontal intensity sigma_u = sigma_v.

The same object carries the rotors' inflow turbulence (`rotor_turbulence` > 0; the model's
parameters of that name): each rotor's thrust factor 1 + sigma x_i, x_i four independent unit
first-order Gauss-Markov processes of correlation time `rotor_turbulence_tau_s`
(drone.model.cycle.rotor_turbulence), stepped with the gusts on the same rows of normals
(NOISE_COLS: 5 for the gusts, then 4 for the rotors). Still air with turbulent inflow is a
gust intensity of 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from drone.linalg import expm, solve_continuous_lyapunov

from drone.errors import ConfigError
from drone.model import cycle
from drone.model.engine import INT, REAL

FT_M = 0.3048  # m per ft
MIN_ALT_FT = 10.0  # lower end of MIL-F-8785C's low-altitude model, ft
BLOCK = 1024  # steps of noise drawn at a time
NOISE_COLS = cycle.AIR_COLS  # normals per step: the gusts' u, lateral (2), vertical (2); rotors'


@dataclass(frozen=True)
class DrydenConfig:
    sigma_u_m_s: float  # longitudinal (world x) gust std, m/s
    sigma_v_m_s: float  # lateral (world y) gust std, m/s
    sigma_w_m_s: float  # vertical (world z, down) gust std, m/s
    length_u_m: float  # scale length L_u, m
    length_v_m: float  # scale length L_v, m
    length_w_m: float  # scale length L_w, m
    # Speed at which the frozen turbulence field is carried past the drone (mean wind plus flight
    # speed), m/s. A hovering drone in light air: 1 m/s, assumed.
    airspeed_m_s: float = 1.0
    dt_s: float = 0.005  # step period, s

    @classmethod
    def low_altitude(cls, sigma_m_s: float, altitude_m: float = 1.1, airspeed_m_s: float = 1.0,
                     dt_s: float = 0.005) -> "DrydenConfig":
        h = max(altitude_m / FT_M, MIN_ALT_FT)  # ft
        f = 0.177 + 0.000823 * h
        lu = h / f ** 1.2 * FT_M
        return cls(sigma_m_s, sigma_m_s, sigma_m_s * f ** 0.4, lu, lu, h * FT_M, airspeed_m_s, dt_s)

    def validate(self) -> None:
        for name in ("sigma_u_m_s", "sigma_v_m_s", "sigma_w_m_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ConfigError(f"wind.{name}", f"{v!r} m/s must be >= 0", "e.g. 0.3")
        for name in ("length_u_m", "length_v_m", "length_w_m", "airspeed_m_s", "dt_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"wind.{name}", f"{v!r} must be > 0", "give a positive value")


def _filter(order: int, t_s: float, sigma: float, dt_s: float):
    """(Ad, L, C, P0 chol): x+ = Ad x + L n, y = C x, n ~ N(0, I); stationary std of y = sigma."""
    if order == 1:
        a = np.array([[-1.0 / t_s]])
        b = np.array([[1.0]])
        c = np.array([[1.0]])
    else:  # (1 + sqrt(3) T s) / (1 + T s)^2, controllable canonical form
        a = np.array([[0.0, 1.0], [-1.0 / t_s ** 2, -2.0 / t_s]])
        b = np.array([[0.0], [1.0]])
        c = np.array([[1.0 / t_s ** 2, math.sqrt(3.0) / t_s]])
    n = a.shape[0]
    p = solve_continuous_lyapunov(a, -b @ b.T)  # stationary state covariance, unit input PSD
    c = c * (sigma / math.sqrt(float((c @ p @ c.T)[0, 0])) if sigma > 0 else 0.0)
    # Van Loan: exact discrete transition and noise covariance over one step
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n], m[:n, n:], m[n:, n:] = -a, b @ b.T, a.T
    e = expm(m * dt_s)
    ad = e[n:, n:].T
    qd = ad @ e[:n, n:]
    lq = np.linalg.cholesky(qd + 1e-300 * np.eye(n)) if n > 1 else np.sqrt(qd)
    return ad, lq, c[0], np.linalg.cholesky(p) if n > 1 else np.sqrt(p)


class DrydenWind:
    """`step() -> (wx, wy, wz)`: the gust velocity of the air in world axes (x forward/north,
    y right/east, z down), m/s, one call per period `dt_s`. Deterministic for a given generator."""

    # what the C kernel holds (drone.model.engine; values: engine_state): the filters'
    # coefficients (u: a, l, c; lat, ver: Ad 2x2, L 3, C 2), states and present output (FRD)
    # the rotors' inflow turbulence: c (sigma, a, sqrt(1 - a^2)), x (4 unit processes), the
    # present thrust factors go to the plant's "turb"
    ENGINE_FIELDS = (("dryden", INT, 1), ("dr_u", REAL, 3), ("dr_lat", REAL, 9),
                     ("dr_ver", REAL, 9), ("dr_x", REAL, 5), ("dr_out", REAL, 3),
                     ("turb_c", REAL, 3), ("turb_x", REAL, 4))

    def __init__(self, config: DrydenConfig, rng: np.random.Generator,
                 rotor_turbulence: float = 0.0, rotor_turbulence_tau_s: float = 0.05) -> None:
        config.validate()
        for name, v, lo in (("rotor_turbulence", rotor_turbulence, 0.0),
                            ("rotor_turbulence_tau_s", rotor_turbulence_tau_s, 1e-9)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= lo):
                raise ConfigError(f"model.{name}", f"{v!r} must be {'>' if lo else '>='} 0",
                                  "e.g. 0.01 (1 %) and 0.05 s")
        self.cfg = config
        self.rng = rng
        v = config.airspeed_m_s
        u = _filter(1, config.length_u_m / v, config.sigma_u_m_s, config.dt_s)
        lat = _filter(2, config.length_v_m / v, config.sigma_v_m_s, config.dt_s)
        ver = _filter(2, config.length_w_m / v, config.sigma_w_m_s, config.dt_s)
        # plain-float coefficients for the loop
        self._u = (float(u[0][0, 0]), float(u[1][0, 0]), float(u[2][0]))  # a, l, c
        self._lat = self._coeffs(lat)
        self._ver = self._coeffs(ver)
        n0 = rng.standard_normal(5)
        self._x = [float(u[3][0, 0] * n0[0]), *self._state0(lat[3], n0[1], n0[2]),
                   *self._state0(ver[3], n0[3], n0[4])]  # xu, xv (2), xw (2)
        self._out = [0.0, 0.0, 0.0]
        a = math.exp(-config.dt_s / rotor_turbulence_tau_s)
        self._tc = (float(rotor_turbulence), a, math.sqrt(1.0 - a * a))
        self._tx = [float(v) for v in rng.standard_normal(4)]  # stationary from t = 0
        self._turb = [1.0] * 4
        self.turbulence = (1.0,) * 4  # the rotors' thrust factors of this period
        self._block = np.zeros((0, NOISE_COLS))
        self._i = 0
        self._rows: list[list[float]] = []  # rows taken from noise_rows, not yet used by step
        self._j = 0
        cycle.dryden_output(self._u, self._lat, self._ver, self._x, self._out)
        self.wind = tuple(self._out)

    def engine_state(self) -> dict:
        """Filter coefficients, states and the present output by the names of
        `ENGINE_FIELDS`."""
        if self._j < len(self._rows):
            raise RuntimeError("DrydenWind.engine_state: rows drawn by step() are pending")
        return {"dryden": 1, "dr_u": self._u, "dr_lat": self._lat, "dr_ver": self._ver,
                "dr_x": tuple(self._x), "dr_out": tuple(self.wind),
                "turb_c": self._tc, "turb_x": tuple(self._tx)}

    @staticmethod
    def _coeffs(f) -> tuple[float, ...]:
        ad, lq, c, _ = f
        return (float(ad[0, 0]), float(ad[0, 1]), float(ad[1, 0]), float(ad[1, 1]),
                float(lq[0, 0]), float(lq[1, 0]), float(lq[1, 1]), float(c[0]), float(c[1]))

    @staticmethod
    def _state0(chol, n1: float, n2: float) -> list[float]:
        return [float(chol[0, 0] * n1), float(chol[1, 0] * n1 + chol[1, 1] * n2)]

    def noise_rows(self, n: int) -> np.ndarray:
        """The next n rows of normals, one (n, NOISE_COLS) array, drawn BLOCK rows at a time: the
        only source of the air's noise (the C kernel takes it in chunks, `step` row by row)."""
        parts = []
        while n > 0:
            if self._i >= len(self._block):
                self._block = self.rng.standard_normal((BLOCK, NOISE_COLS))
                self._i = 0
            take = min(n, len(self._block) - self._i)
            parts.append(self._block[self._i:self._i + take])
            self._i += take
            n -= take
        return np.concatenate(parts) if parts else np.zeros((0, NOISE_COLS))

    def step(self) -> tuple[float, float, float]:
        """The gust for this period (and in `turbulence` the rotors' thrust factors); advances
        the filters by one step."""
        if self._j >= len(self._rows):
            self._rows, self._j = self.noise_rows(BLOCK).tolist(), 0
        n = self._rows[self._j]
        self._j += 1
        out = self.wind
        cycle.dryden_step(self._u, self._lat, self._ver, self._x, n, self._out)
        self.wind = tuple(self._out)
        cycle.rotor_turbulence(self._tc, self._tx, n, self._turb)
        self.turbulence = tuple(self._turb)
        return out
