"""The three small matrix solutions the flight set-up needs, in numpy alone.

The estimator's steady-state Kalman gains need a discrete algebraic Riccati equation (2x2) and
the Dryden gust filters a continuous Lyapunov equation and a matrix exponential (up to 4x4).
SciPy has all three, but it is ~140 MB of the ~1 GB a plain install may take, for matrices this
small; these are the textbook algorithms, each checked against SciPy to ~1e-12 in
tests/test_linalg.py (SciPy is a test dependency only).
"""

from __future__ import annotations

import math

import numpy as np


def solve_discrete_are(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray,
                       *, tol: float = 1e-15, max_iter: int = 200) -> np.ndarray:
    """X with a' X a - X - a' X b (r + b' X b)^-1 b' X a + q = 0 (SciPy's convention), by the
    structured doubling algorithm (Chu, Fan, Lin 2005): quadratic convergence for a
    stabilizable, detectable pair; the iterate H_k is X after 2^k Riccati steps."""
    a, b, q, r = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (a, b, q, r))
    n = a.shape[0]
    eye = np.eye(n)
    ak, gk, hk = a.copy(), b @ np.linalg.solve(r, b.T), q.copy()
    for _ in range(max_iter):
        w = np.linalg.inv(eye + gk @ hk)
        a1 = ak @ w @ ak
        g1 = gk + ak @ w @ gk @ ak.T
        h1 = hk + ak.T @ hk @ w @ ak
        done = np.abs(h1 - hk).max() <= tol * max(1.0, np.abs(h1).max())
        ak, gk, hk = a1, g1, h1
        if done:
            return 0.5 * (hk + hk.T)
    raise ArithmeticError("solve_discrete_are: no convergence (is the pair detectable?)")


def solve_continuous_lyapunov(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """X with a X + X a' = q (SciPy's convention), by the Kronecker-product linear system
    (n^2 unknowns: fine for the n <= 4 used here)."""
    a, q = np.atleast_2d(np.asarray(a, dtype=float)), np.atleast_2d(np.asarray(q, dtype=float))
    n = a.shape[0]
    eye = np.eye(n)
    k = np.kron(eye, a) + np.kron(a, eye)  # vec(a X + X a') for row-major vec
    x = np.linalg.solve(k, q.reshape(-1)).reshape(n, n)
    return 0.5 * (x + x.T)


def expm(a: np.ndarray) -> np.ndarray:
    """e^a by scaling and squaring with a Taylor series summed to convergence: the scaled
    matrix has norm <= 1/2, so the terms fall below machine precision in <= 25 steps."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    norm = np.abs(a).sum(axis=0).max() if a.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0 else 0
    x = a / 2.0 ** s
    out = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for k in range(1, 40):
        term = term @ x / k
        out = out + term
        if np.abs(term).max() <= 1e-17 * np.abs(out).max():
            break
    for _ in range(s):
        out = out @ out
    return out
