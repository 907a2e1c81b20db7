"""Integer semantics of every IR op (`node_fn`): Python ints that model the emitted C exactly.

C computes a node from `int32_t` arguments in `int32_t` where `align`/`fits32` show every
intermediate fits, else in `int64_t`, and narrows to `int32_t`; range analysis guarantees the
narrowing never truncates (`intinterp.IntInterpreter` checks every value against its range and
raises `FirmwareError` on a generator bug: nothing wraps). Rounding: `conv` to fewer fraction
bits adds half an LSB and shifts right arithmetically (round to nearest, ties toward +inf); to
more fraction bits it multiplies by 2**k. Saturation happens only in `clamp` nodes (explicit
clamps, state stores, outputs), and is left out where the argument's range is inside the limits.
"""

from __future__ import annotations

import math
import operator
from typing import Callable

from drone.errors import FirmwareError
from firmware_gen.ir import INT32_MAX, INT32_MIN, Node

CORDIC_ITERS = 20
CORDIC_FRAC = 29  # angle accumulator format: pi/2 + sum(atan 2^-i) < 4 fits s2.29
CORDIC_IN_BITS = 28  # x, y scaled to |v| < 2^28 so the CORDIC gain (1.65) and sqrt2 fit int32
ATAN_TABLE = tuple(round(math.atan(2.0**-i) * 2**CORDIC_FRAC) for i in range(CORDIC_ITERS))
HALF_PI_Q = round(math.pi / 2 * 2**CORDIC_FRAC)


def conv(x: int, f_from: int, f_to: int, rounding: str = "nearest") -> int:
    """x (fraction f_from) in fraction f_to: arithmetic shift, after adding half an LSB for
    "nearest" (ties up); "floor" rounds toward -inf."""
    k = f_from - f_to
    if k > 0:
        return (x + (1 << (k - 1))) >> k if rounding == "nearest" else x >> k
    return x * (1 << -k)


def quantize(v: float, frac: int) -> int:
    """Nearest integer to v * 2**frac (ties up), as the generator folds constants."""
    return math.floor(math.ldexp(v, frac) + 0.5)


def _mag(n: Node) -> float:
    return max(abs(n.lo), abs(n.hi))


def fits32(n: Node, f_to: int) -> bool:
    """Whether n converted to fraction f_to (rounding included) stays inside int32."""
    k = n.fmt.frac - f_to
    peak = _mag(n) * 2.0 ** max(n.fmt.frac, f_to) + (2 ** (k - 1) if k > 0 else 0)
    return k < 31 and peak + 2 < INT32_MAX


def _sum_fits32(a: Node, b: Node, g: int, fr: int) -> bool:
    k = g - fr
    return (_mag(a) + _mag(b)) * 2.0**g + (2 ** (k - 1) if k > 0 else 0) + 2 < INT32_MAX


def align(a: Node, b: Node, node: Node) -> tuple[int, bool]:
    """(fraction length the operands of add/sub/cmp `node` are aligned to, whether every
    intermediate fits int32). Preferred: the finer operand's fraction (exact alignment); if that
    overflows int32, the result's (add/sub) or the coarser operand's (cmp) fraction, rounding the
    operands first; else the exact alignment in int64 (kept below 2^62)."""
    m = _mag(a) + _mag(b) + 1.0
    g = min(max(a.fmt.frac, b.fmt.frac), math.floor(61 - math.log2(m)))
    cmp = node.op == "cmp"
    fr = node.fmt.frac
    for f in (g, min(a.fmt.frac, b.fmt.frac) if cmp else fr):
        if fits32(a, f) and fits32(b, f) and (cmp or _sum_fits32(a, b, f, fr)):
            return f, True
    return g, False


def atan2_frac(y: Node, x: Node) -> int:
    """Fraction length x and y are converted to before the CORDIC, so that |x|, |y| < 2^28."""
    m = max(abs(y.lo), abs(y.hi), abs(x.lo), abs(x.hi), 2.0**-40)
    return min(math.floor(math.log2((2**CORDIC_IN_BITS - 2) / m)), 40)


def interp_tables(node: Node, x: Node) -> tuple[list[int], list[int], list[int], int]:
    """Breakpoints (fraction of x), segment start values (fraction of node), slopes and their
    common fraction length, for the integer table lookup."""
    xs, ys = node.table
    fx, fr = x.fmt.frac, node.fmt.frac
    bq = [quantize(v, fx) for v in xs]
    if any(b1 <= b0 for b0, b1 in zip(bq, bq[1:])):
        raise FirmwareError(f"interp table {xs}", "breakpoints collide after quantization",
                            "space the breakpoints wider than one LSB of the input")
    slopes = [(ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i]) for i in range(len(xs) - 1)]
    ms = max(max(abs(s) for s in slopes), 2.0**-40)
    fs = min(math.floor(math.log2(2**30 / ms)), 62 - max(fx - fr, 0))
    sq = [quantize(s, fs) for s in slopes]
    yq = [quantize(v, fr) for v in ys[:-1]]
    return bq, yq, sq, fs


def checked_limits(n: Node) -> tuple[int, int]:
    """The integer interval `IntInterpreter` checks n's value against on every step: its range
    +- 1 LSB, in int32 (the soundness gate every int32 narrowing relies on)."""
    return (max(math.floor(n.lo * 2.0**n.fmt.frac) - 1, INT32_MIN),
            min(math.ceil(n.hi * 2.0**n.fmt.frac) + 1, INT32_MAX))


def _raw_limits(node: Node) -> tuple[int, int]:
    fr = node.fmt.frac
    lo, hi = (quantize(b, fr) for b in node.bounds)
    return max(lo, node.fmt.int_min), min(hi, node.fmt.int_max)


def int_bounds(i: int, nodes: list[Node], memo: dict[int, tuple[int, int]]) -> tuple[int, int]:
    """Integer interval of node i's value, exact through clamps, selects, constants, booleans and
    negation (conversions are monotone), else the checked range: tighter than the real-valued
    range, whose padding makes a clamp of a clamped value look necessary."""
    if i in memo:
        return memo[i]
    n = nodes[i]
    out = checked_limits(n)
    if n.op == "const":
        q = quantize(n.value, n.fmt.frac)
        out = (q, q)
    elif n.op == "state" and n.bounds is not None:  # by induction: it starts inside its
        out = _raw_limits(n)  # declared range and is stored saturated to it (capture)
    elif n.op in ("cmp", "and", "or", "not"):
        out = (0, 1)
    elif n.op == "neg":
        lo, hi = int_bounds(n.args[0], nodes, memo)
        out = (-hi, -lo)
    elif n.op == "select":
        (tl, th), (fl, fh) = (_conv_bounds(j, n.fmt.frac, nodes, memo, n.fmt.rounding)
                              for j in n.args[1:])
        out = (min(tl, fl), max(th, fh))
    elif n.op == "clamp":
        al, ah = _conv_bounds(n.args[0], n.fmt.frac, nodes, memo, n.fmt.rounding)
        lo, hi = _raw_limits(n)
        out = (min(max(al, lo), hi), max(min(ah, hi), lo))
    memo[i] = (max(out[0], checked_limits(n)[0]), min(out[1], checked_limits(n)[1]))
    return memo[i]


def _conv_bounds(i: int, f_to: int, nodes: list[Node], memo: dict, rounding: str
                 ) -> tuple[int, int]:
    lo, hi = int_bounds(i, nodes, memo)
    f = nodes[i].fmt.frac
    return conv(lo, f, f_to, rounding), conv(hi, f, f_to, rounding)


def clamp_limits(node: Node, arg: Node, nodes: list[Node] | None = None
                 ) -> tuple[int | None, int | None]:
    """Integer saturation limits of a clamp node, or (None, None) when the argument's range
    lies inside them with a margin, or (given the graph's `nodes`) its integer interval
    (`int_bounds`) does: the saturation is then left out, in C too."""
    fr = node.fmt.frac
    lo, hi = _raw_limits(node)
    margin = 8 * node.fmt.lsb
    if (arg.lo - margin) * 2.0**fr > lo and (arg.hi + margin) * 2.0**fr < hi:
        return None, None
    if nodes is not None:
        al, ah = _conv_bounds(arg.id, fr, nodes, {}, node.fmt.rounding)  # (recursion: only
        # through clamps, selects and negations, so a fresh memo is cheap)
        if lo <= al and ah <= hi:
            return None, None
    return lo, hi


def prescaled_limits(lo: int, hi: int, shift: int) -> tuple[int, int]:
    """Limits [ceil(lo / 2^shift), floor(hi / 2^shift)]: a value saturated to them and then
    scaled by 2^shift lies in [lo, hi], within 2^shift of where saturating after scaling puts
    it (one LSB of the unscaled value) — and the scaled value never leaves int32."""
    return -((-lo) >> shift), hi >> shift


def state_init(value: float, node: Node) -> int:
    """A state's initial value in its format (what `<name>_initialize` stores)."""
    return min(max(quantize(value, node.fmt.frac), node.fmt.int_min), node.fmt.int_max)


def input_bounds(node: Node) -> tuple[int, int]:
    """Integer limits an input is saturated to: its declared range, quantized."""
    return quantize(node.bounds[0], node.fmt.frac), quantize(node.bounds[1], node.fmt.frac)


def cordic_atan2(yq: int, xq: int) -> int:
    """atan2 by CORDIC vectoring on int32 values |x|, |y| < 2^28, normalized first so small
    vectors keep their resolution; angle in fraction CORDIC_FRAC; 0 for (0, 0)."""
    if xq == 0 and yq == 0:
        return 0
    m, sh = abs(xq) | abs(yq), 0  # normalize: max(|x|, |y|) into [2^27, 2^28)
    for k in (16, 8, 4, 2, 1):
        if m < (1 << (CORDIC_IN_BITS - k)):
            m, sh = m << k, sh + k
    xq, yq = xq * (1 << sh), yq * (1 << sh)
    z = 0
    if xq < 0:
        if yq >= 0:
            xq, yq, z = yq, -xq, HALF_PI_Q
        else:
            xq, yq, z = -yq, xq, -HALF_PI_Q
    for i in range(CORDIC_ITERS):
        if yq > 0:
            xq, yq, z = xq + (yq >> i), yq - (xq >> i), z + ATAN_TABLE[i]
        else:
            xq, yq, z = xq - (yq >> i), yq + (xq >> i), z - ATAN_TABLE[i]
    return z


def isqrt_16bit(n: int) -> int:
    """floor(sqrt(n >> 2s)) << s with s the fewest 2-bit shifts that bring n below 2^32: the
    square root of a 64-bit radicand by a 32-bit loop, 16 significant bits (rel. error < 2^-15)."""
    hi, s = n >> 32, 0
    while hi:
        hi, s = hi >> 2, s + 1
    return math.isqrt(n >> (2 * s)) << s


def sqrt_shift(a: Node, node: Node) -> int:
    """The radicand is a (fraction fa) converted to fraction 2*fr, so floor(sqrt) has fraction fr."""
    return 2 * node.fmt.frac


def node_fn(node: Node, nodes: list[Node]) -> Callable[[list[int]], int]:
    """The integer semantics of `node`: a function of the integer values `v` of earlier nodes
    (constants of the op — alignment, limits, tables — are worked out once, here)."""
    op, fr, args, rd = node.op, node.fmt.frac, node.args, node.fmt.rounding
    a = nodes[args[0]] if args else None
    i = args[0] if args else 0
    if op in ("add", "sub", "cmp"):
        b, j = nodes[args[1]], args[1]
        g, _ = align(a, b, node)
        fa, fb = a.fmt.frac, b.fmt.frac
        if op == "add":
            return lambda v: conv(conv(v[i], fa, g, rd) + conv(v[j], fb, g, rd), g, fr, rd)
        if op == "sub":
            return lambda v: conv(conv(v[i], fa, g, rd) - conv(v[j], fb, g, rd), g, fr, rd)
        test = {"lt": operator.lt, "le": operator.le, "gt": operator.gt, "ge": operator.ge,
                "eq": operator.eq, "ne": operator.ne}[node.cmp]
        return lambda v: int(test(conv(v[i], fa, g, rd), conv(v[j], fb, g, rd)))
    if op == "mul":
        j, fp = args[1], a.fmt.frac + nodes[args[1]].fmt.frac
        return lambda v: conv(v[i] * v[j], fp, fr, rd)
    if op == "neg":
        return lambda v: -v[i]
    if op == "and":
        return lambda v: v[i] & v[args[1]]
    if op == "or":
        return lambda v: v[i] | v[args[1]]
    if op == "not":
        return lambda v: v[i] ^ 1
    if op == "select":
        t, f = args[1], args[2]
        ft, ff = nodes[t].fmt.frac, nodes[f].fmt.frac
        return lambda v: conv(v[t], ft, fr, rd) if v[i] else conv(v[f], ff, fr, rd)
    if op == "clamp":
        lo, hi = clamp_limits(node, a, nodes)
        fa = a.fmt.frac
        if lo is None:
            return lambda v: conv(v[i], fa, fr, rd)
        if fa < fr:  # scaling up: saturate first, to the limits' multiples of 2^(fr - fa)
            (slo, shi), m = prescaled_limits(lo, hi, fr - fa), 1 << (fr - fa)
            return lambda v: min(max(v[i], slo), shi) * m
        return lambda v: min(max(conv(v[i], fa, fr, rd), lo), hi)
    if op == "interp":
        bq, yq, sq, fs = interp_tables(node, a)
        fp, last = a.fmt.frac + fs, len(bq) - 2

        def lookup(v: list[int]) -> int:
            x, k = v[i], 0
            while k < last and x >= bq[k + 1]:  # segment: interior breakpoints <= x
                k += 1
            return yq[k] + conv((x - bq[k]) * sq[k], fp, fr, rd)
        return lookup
    if op == "atan2":
        j = args[1]
        g = atan2_frac(a, nodes[j])
        fy, fx = a.fmt.frac, nodes[j].fmt.frac
        return lambda v: conv(cordic_atan2(conv(v[i], fy, g, rd), conv(v[j], fx, g, rd)),
                              CORDIC_FRAC, fr, rd)
    if op == "sqrt":
        fa, f2 = a.fmt.frac, sqrt_shift(a, node)
        return lambda v: isqrt_16bit(conv(max(v[i], 0), fa, f2, rd))
    raise FirmwareError(f"node {node.id}", f"op {op!r} has no integer semantics", "generator bug")


