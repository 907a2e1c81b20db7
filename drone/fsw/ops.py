"""Arithmetic primitives of the flight software, the contract between it and `firmware_gen`.

The estimator, controllers, mixer and supervisor are written once, in ordinary Python arithmetic
on floats (+, -, *, unary -, comparisons, `/` by a Python constant only) plus the functions
below. Nothing in a step function branches in Python on a signal's value (`if x > 0:`): a choice
between values is `select(x > 0, a, b)`. Written that way, the same code

  * runs on floats in the simulator (these definitions), and
  * is traced by `firmware_gen` with symbolic signals (whose operators and these functions build
    an IR), which is then executed in fixed point and emitted as C.

Python-level branching on *configuration* (gains, which controller) is fine: it is fixed when
the code is traced. Keep every primitive here total (defined for every input, no exceptions).
"""

from __future__ import annotations

import math

from drone.model.cycle import table_interp as _table_interp


def select(cond, if_true, if_false):
    """`if_true` where `cond` holds, else `if_false` (both are evaluated)."""
    return if_true if cond else if_false


def clamp(x, lo, hi):
    """x limited to [lo, hi] (lo <= hi)."""
    return lo if x < lo else hi if x > hi else x


def minimum(a, b):
    return a if a < b else b


def maximum(a, b):
    return a if a > b else b


def absolute(x):
    return -x if x < 0 else x


def logical_and(a, b):
    return bool(a) and bool(b)


def logical_or(a, b):
    return bool(a) or bool(b)


def logical_not(a):
    return not a


def interp(xs: tuple[float, ...], ys: tuple[float, ...], x):
    """Piecewise-linear y(x) through constant, strictly increasing `xs`; the end segments extend
    linearly. `xs`, `ys` are configuration (Python tuples), not signals."""
    return _table_interp(xs, ys, len(xs), x)  # the plant's own interpolation, written once


def atan2(y, x):
    """Angle of (x, y) in rad, in [-pi, pi]; 0 for (0, 0)."""
    return math.atan2(y, x)


def sqrt(x):
    """Square root of max(x, 0)."""
    return math.sqrt(x) if x > 0 else 0.0


def wrap_pi(a):
    """Angle a (rad) wrapped into [-pi, pi) — for |a| < 3 pi, as angle errors are."""
    a = a + 2 * math.pi if a < -math.pi else a
    a = a - 2 * math.pi if a >= math.pi else a
    a = a + 2 * math.pi if a < -math.pi else a
    return a - 2 * math.pi if a >= math.pi else a
