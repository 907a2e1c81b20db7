"""Polynomial trigonometry for the flight software (traceable: + - * and `ops` only).

The flight software needs sin/cos of attitude angles (tilt compensation, vertical acceleration).
`drone.fsw.ops` has no sin/cos, and the ARM926 has no FPU, so these are Taylor polynomials on the
argument clamped to [-pi/2, pi/2]: |error| < 0.005 (cos) and < 0.005 (sin) at the clamp,
< 3e-4 below 1 rad. Flight attitudes stay far below that; tumble detection uses `cos_tilt`,
which only needs to be right around 60 degrees (error there < 1e-3).
"""

from __future__ import annotations

import math

from drone.fsw import ops

HALF_PI = math.pi / 2


def _cos_poly(x):
    """1 - x^2/2 + x^4/24 - x^6/720 (for |x| <= pi/2)."""
    x2 = x * x
    return 1.0 - x2 * (0.5 - x2 * (1.0 / 24.0 - x2 * (1.0 / 720.0)))


def _sin_poly(x):
    """x - x^3/6 + x^5/120 - x^7/5040 (for |x| <= pi/2)."""
    x2 = x * x
    return x * (1.0 - x2 * (1.0 / 6.0 - x2 * (1.0 / 120.0 - x2 * (1.0 / 5040.0))))


def cos_approx(x):
    """cos(x) for |x| <= pi/2 (x is clamped there)."""
    return _cos_poly(ops.clamp(x, -HALF_PI, HALF_PI))


def sin_approx(x):
    """sin(x) for |x| <= pi/2 (x is clamped there)."""
    return _sin_poly(ops.clamp(x, -HALF_PI, HALF_PI))


def cos_sin_angle(a):
    """(cos a, sin a) for any a in [-pi, pi] (a heading), from one reduced argument
    b = min(|a|, pi - |a|) in [0, pi/2]: cos a = +-cos b (- beyond pi/2), sin a = sign(a) sin b.
    (b needs no clamp: it is in [0, pi/2] by construction.)"""
    aa = ops.absolute(a)
    wide = aa > HALF_PI
    b = ops.select(wide, math.pi - aa, aa)
    c, s = _cos_poly(b), _sin_poly(b)
    return ops.select(wide, -c, c), ops.select(a < 0.0, -s, s)


def cos_tilt(roll, pitch):
    """cos of the tilt between body z and world z, cos(roll) * cos(pitch), valid for
    |pitch| <= pi/2 and any roll in [-pi, pi] (cos(roll) = -cos(pi - |roll|))."""
    ar = ops.absolute(roll)
    cr = ops.select(ar > HALF_PI, -cos_approx(math.pi - ar), cos_approx(ar))
    return cr * cos_approx(pitch)
