"""drone.linalg equals SciPy's solvers on the matrices the flight set-up builds and on random
ones (SciPy is a test dependency only)."""

from __future__ import annotations

import numpy as np
import pytest

from drone import linalg
from drone.fsw.estimator import EstimatorConfig, _solve_gains
from drone.wind import _filter

sl = pytest.importorskip("scipy.linalg")


def _close(x, y, rtol=1e-10):
    assert np.allclose(x, y, rtol=rtol, atol=rtol * np.abs(y).max()), (x, y)


@pytest.mark.parametrize("acc_sigma, sp, sonar", [(0.3, 0.8, 0.01), (0.05, 3.0, 0.002),
                                                  (2.0, 0.1, 0.05)])
def test_riccati_of_the_altitude_filter_equals_scipy(acc_sigma, sp, sonar):
    dt = EstimatorConfig().dt_s
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Bw = np.array([[0.5 * dt * dt], [dt]])
    Q = Bw @ Bw.T * acc_sigma ** 2 + 1e-15 * np.eye(2)
    for H, R in ((np.array([[1.0, 0.0], [1.0, 0.0]]), np.diag([sp ** 2, sonar ** 2])),
                 (np.array([[1.0, 0.0]]), np.array([[sp ** 2]]))):
        _close(linalg.solve_discrete_are(F.T, H.T, Q, R), sl.solve_discrete_are(F.T, H.T, Q, R))
    kb, kp = _solve_gains(dt, acc_sigma, sp, sonar)
    assert kb.shape == (2, 2) and kp.shape == (2, 1) and np.all(np.isfinite(kb))


def test_riccati_of_random_stabilizable_systems_equals_scipy():
    rng = np.random.default_rng(0)
    for n, m in ((2, 1), (3, 2), (4, 1)):
        a = rng.normal(size=(n, n))
        b = rng.normal(size=(n, m))
        q = np.eye(n)
        r = np.eye(m)
        _close(linalg.solve_discrete_are(a, b, q, r), sl.solve_discrete_are(a, b, q, r), 1e-8)


@pytest.mark.parametrize("order, t_s", [(1, 0.7), (2, 0.7), (2, 40.0), (1, 300.0)])
def test_lyapunov_and_expm_of_the_dryden_filters_equal_scipy(order, t_s):
    ad, lq, c, p0 = _filter(order, t_s, 0.5, 0.005)
    assert np.all(np.isfinite(ad)) and np.all(np.isfinite(lq))
    a = np.array([[0.0, 1.0], [-1.0 / t_s ** 2, -2.0 / t_s]])
    q = -np.array([[0.0, 0.0], [0.0, 1.0]])
    _close(linalg.solve_continuous_lyapunov(a, q), sl.solve_continuous_lyapunov(a, q))
    for scale in (0.005, 0.1, 1.0):
        m = np.zeros((4, 4))
        m[:2, :2], m[:2, 2:], m[2:, 2:] = -a, -q, a.T
        _close(linalg.expm(m * scale), sl.expm(m * scale), 1e-12)


def test_expm_of_random_matrices_equals_scipy():
    rng = np.random.default_rng(1)
    for n in (1, 2, 4):
        for s in (1e-3, 1.0, 8.0):
            x = rng.normal(size=(n, n)) * s
            _close(linalg.expm(x), sl.expm(x), 1e-11)
