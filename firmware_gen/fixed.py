"""Integer semantics of every IR op, and the integer interpreter (Python ints model the C exactly).

The emitted C computes every node in `int64_t` from `int32_t` arguments and narrows the result to
`int32_t`; range analysis guarantees the narrowing never truncates and no intermediate exceeds
int64 (the interpreter checks both and raises `FirmwareError` on a generator bug: nothing wraps).
Rounding: `conv` to fewer fraction bits adds half an LSB and shifts right arithmetically (round
to nearest, ties toward +inf); to more fraction bits it multiplies by 2**k. Saturation happens
only in `clamp` nodes (explicit clamps, state stores, outputs).
"""

from __future__ import annotations

import math

from drone.errors import FirmwareError
from firmware_gen.ir import INT32_MAX, INT32_MIN, Graph, Node

INT64_MAX = 2**63 - 1
INT64_MIN = -(2**63)

CORDIC_ITERS = 20
CORDIC_FRAC = 29  # angle accumulator format: pi/2 + sum(atan 2^-i) < 4 fits s2.29
CORDIC_IN_BITS = 28  # x, y scaled to |v| < 2^28 so the CORDIC gain (1.65) and sqrt2 fit int32
ATAN_TABLE = tuple(round(math.atan(2.0**-i) * 2**CORDIC_FRAC) for i in range(CORDIC_ITERS))
HALF_PI_Q = round(math.pi / 2 * 2**CORDIC_FRAC)


def conv(x: int, f_from: int, f_to: int) -> int:
    """x (fraction f_from) in fraction f_to: round to nearest (ties up), arithmetic shift."""
    k = f_from - f_to
    if k > 0:
        return (x + (1 << (k - 1))) >> k
    return x * (1 << -k)


def quantize(v: float, frac: int) -> int:
    """Nearest integer to v * 2**frac (ties up), as the generator folds constants."""
    return math.floor(math.ldexp(v, frac) + 0.5)


def common_frac(a: Node, b: Node) -> int:
    """Fraction length both operands of add/sub/cmp are aligned to, kept inside int64."""
    g = max(a.fmt.frac, b.fmt.frac)
    m = max(abs(a.lo), abs(a.hi)) + max(abs(b.lo), abs(b.hi)) + 1.0
    cap = math.floor(61 - math.log2(m))
    return min(g, cap)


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


def clamp_limits(node: Node, arg: Node) -> tuple[int | None, int | None]:
    """Integer saturation limits of a clamp node, or (None, None) when the argument's range
    lies inside them with a margin (the saturation is then left out, in C too)."""
    fr = node.fmt.frac
    lo, hi = (quantize(b, fr) for b in node.bounds)
    lo, hi = max(lo, node.fmt.int_min), min(hi, node.fmt.int_max)
    margin = 8 * node.fmt.lsb
    if (arg.lo - margin) * 2.0**fr > lo and (arg.hi + margin) * 2.0**fr < hi:
        return None, None
    return lo, hi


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


def eval_int(node: Node, nodes: list[Node], v: list[int]) -> int:
    """Integer value of `node` from the integer values `v` of earlier nodes."""
    op = node.op
    a = nodes[node.args[0]] if node.args else None
    fr = node.fmt.frac
    if op == "add" or op == "sub" or op == "cmp":
        b = nodes[node.args[1]]
        g = common_frac(a, b)
        x, y = conv(v[a.id], a.fmt.frac, g), conv(v[b.id], b.fmt.frac, g)
        if op == "add":
            return conv(x + y, g, fr)
        if op == "sub":
            return conv(x - y, g, fr)
        c = node.cmp
        return int(x < y if c == "lt" else x <= y if c == "le" else x > y if c == "gt" else
                   x >= y if c == "ge" else x == y if c == "eq" else x != y)
    if op == "mul":
        b = nodes[node.args[1]]
        return conv(v[a.id] * v[b.id], a.fmt.frac + b.fmt.frac, fr)
    if op == "neg":
        return -v[a.id]
    if op == "and":
        return v[a.id] & v[node.args[1]]
    if op == "or":
        return v[a.id] | v[node.args[1]]
    if op == "not":
        return v[a.id] ^ 1
    if op == "select":
        t, f = nodes[node.args[1]], nodes[node.args[2]]
        return conv(v[t.id], t.fmt.frac, fr) if v[a.id] else conv(v[f.id], f.fmt.frac, fr)
    if op == "clamp":
        lo, hi = clamp_limits(node, a)
        x = conv(v[a.id], a.fmt.frac, fr)
        return x if lo is None else min(max(x, lo), hi)
    if op == "interp":
        bq, yq, sq, fs = interp_tables(node, a)
        x = v[a.id]
        k = 0
        while k < len(bq) - 2 and x >= bq[k + 1]:
            k += 1
        return yq[k] + conv((x - bq[k]) * sq[k], a.fmt.frac + fs, fr)
    if op == "atan2":
        xn = nodes[node.args[1]]
        g = atan2_frac(a, xn)
        z = cordic_atan2(conv(v[a.id], a.fmt.frac, g), conv(v[xn.id], xn.fmt.frac, g))
        return conv(z, CORDIC_FRAC, fr)
    if op == "sqrt":
        x = max(v[a.id], 0)
        return isqrt_16bit(conv(x, a.fmt.frac, sqrt_shift(a, node)))
    raise FirmwareError(f"node {node.id}", f"op {op!r} has no integer semantics", "generator bug")


class IntInterpreter:
    """Runs a `Graph` on Python ints exactly as the emitted C does; checks every node's range."""

    def __init__(self, graph: Graph, record_saturation: bool = False) -> None:
        self.graph = graph
        self.state: dict[str, int] = {}
        # clamp node id -> {"lo", "hi"}: which saturation paths have been taken (if recording)
        self.saturated: dict[int, set[str]] | None = {} if record_saturation else None
        # integer limits every node's value is checked against: its range +- 1 LSB, in int32
        self._limits = [(max(math.floor(n.lo * 2.0**n.fmt.frac) - 1, INT32_MIN),
                         min(math.ceil(n.hi * 2.0**n.fmt.frac) + 1, INT32_MAX))
                        for n in graph.nodes]
        self.initialize()

    def initialize(self) -> None:
        g = self.graph
        self.state = {s.name: _q_checked(s.init, g.nodes[s.read]) for s in g.states}

    def quantize_inputs(self, inputs: dict[str, float]) -> dict[str, int]:
        """Input values in their formats, saturated to the declared ranges (as the adapter does)."""
        out = {}
        for name, i in self.graph.inputs:
            n = self.graph.nodes[i]
            q = quantize(float(inputs[name]), n.fmt.frac) if math.isfinite(inputs[name]) else 0
            lo, hi = input_bounds(n)
            out[name] = min(max(q, lo), hi)
        return out

    def step(self, inputs_q: dict[str, int]) -> dict[str, int]:
        """One step on integer inputs; updates `state`; returns integer outputs."""
        g = self.graph
        v = [0] * len(g.nodes)
        limits = self._limits
        for n in g.nodes:
            if n.op == "const":
                r = quantize(n.value, n.fmt.frac)
            elif n.op == "input":
                r = inputs_q[n.name]
            elif n.op == "state":
                r = self.state[n.name]
            else:
                r = eval_int(n, g.nodes, v)
                if self.saturated is not None and n.op == "clamp":
                    raw = conv(v[n.args[0]], g.nodes[n.args[0]].fmt.frac, n.fmt.frac)
                    if raw != r:
                        self.saturated.setdefault(n.id, set()).add("lo" if raw < r else "hi")
            lo, hi = limits[n.id]
            if not (lo <= r <= hi):
                raise FirmwareError(f"node {n.id} ({n.op} {n.src or n.name or ''})",
                                    f"integer value {r} (x 2^-{n.fmt.frac}) leaves the node's "
                                    f"range [{n.lo}, {n.hi}]",
                                    "generator bug: range analysis is unsound here")
            v[n.id] = r
        for s in g.states:
            self.state[s.name] = v[s.next]
        return {name: v[i] for name, i in g.outputs}


def _q_checked(value: float, node: Node) -> int:
    q = quantize(value, node.fmt.frac)
    return min(max(q, node.fmt.int_min), node.fmt.int_max)
