"""Tracing: running the ordinary flight-software Python once on symbolic `Signal`s builds the IR.

`Signal` overloads + - * unary-, comparisons and `/` by a constant; `ops_traced` (installed over
`drone.fsw.ops` only while tracing, so the float path is untouched) turns select/clamp/interp/...
into nodes. Python branching on a signal (`if x > 0:`), `float(x)` or `math.*` on a signal raise
a `FirmwareError` naming the offending source line. Every node gets its range by interval
arithmetic and its `QFormat` from that range the moment it is created.
"""

from __future__ import annotations

import math
import sys

from drone.errors import FirmwareError
from firmware_gen import fixed
from drone.fsw.ops import interp as _float_interp  # the float function, bound before patching
from firmware_gen.ir import BOOL, Node, QFormat, format_for_range

Number = (int, float)


def _caller() -> str:
    """The traced source line that is creating a node: "path:line (function)"."""
    fr = sys._getframe(2)  # frame objects, not traceback.extract_stack: no source reads
    while fr is not None:
        name = fr.f_code.co_filename
        if ("firmware_gen" not in name or "demo" in name) and not name.endswith("/ops.py"):
            return f"{name}:{fr.f_lineno} ({fr.f_code.co_name})"
        fr = fr.f_back
    return "traced code"


class Signal:
    """A symbolic value in the traced step: a node of the tracer's graph."""

    __slots__ = ("tracer", "id")

    def __init__(self, tracer: Tracer, node_id: int) -> None:
        self.tracer = tracer
        self.id = node_id

    @property
    def node(self) -> Node:
        return self.tracer.nodes[self.id]

    def __repr__(self) -> str:
        n = self.node
        return f"Signal(#{n.id} {n.op} [{n.lo:.4g}, {n.hi:.4g}] {n.fmt.label()})"

    # arithmetic
    def __add__(self, o): return self.tracer.binary("add", self, o)
    def __radd__(self, o): return self.tracer.binary("add", o, self)
    def __sub__(self, o): return self.tracer.binary("sub", self, o)
    def __rsub__(self, o): return self.tracer.binary("sub", o, self)
    def __mul__(self, o): return self.tracer.binary("mul", self, o)
    def __rmul__(self, o): return self.tracer.binary("mul", o, self)
    def __neg__(self): return self.tracer.neg(self)
    def __pos__(self): return self
    def __abs__(self): return self.tracer.absolute(self)

    def __truediv__(self, o):
        if isinstance(o, Number) and not isinstance(o, bool) and o != 0:
            return self.tracer.binary("mul", self, 1.0 / o, div=float(o))
        raise FirmwareError(_caller(), "division by a signal or by zero",
                            "divide only by non-zero Python constants (they fold to reciprocals)")

    def __rtruediv__(self, o):
        raise FirmwareError(_caller(), "division by a signal", "divide only by Python constants")

    def __pow__(self, k):
        if k == 2:
            return self * self
        raise FirmwareError(_caller(), f"power {k!r} of a signal", "use x * x")

    # comparisons (bool signals)
    def __lt__(self, o): return self.tracer.compare("lt", self, o)
    def __le__(self, o): return self.tracer.compare("le", self, o)
    def __gt__(self, o): return self.tracer.compare("gt", self, o)
    def __ge__(self, o): return self.tracer.compare("ge", self, o)
    def __eq__(self, o): return self.tracer.compare("eq", self, o)  # type: ignore[override]
    def __ne__(self, o): return self.tracer.compare("ne", self, o)  # type: ignore[override]
    __hash__ = object.__hash__

    def _refuse(self, *_):
        raise FirmwareError(_caller(), "Python branching or conversion on a traced signal",
                            "write the choice as ops.select(cond, a, b); keep float()/int()/"
                            "math.* out of step()")

    __bool__ = __float__ = __int__ = __index__ = __round__ = __trunc__ = __floor__ = _refuse


class NotYetWritten:
    """Stands, while tracing, in an attribute the controller logs (`INTERNAL_FIELDS`) but does
    not declare as state: any use before step() writes it is an error, since the value would
    be the previous step's, i.e. undeclared state, which C would read as a constant."""

    __slots__ = ("key", "owner")

    def __init__(self, key: str, owner: str) -> None:
        self.key, self.owner = key, owner

    def refuse(self, *_):
        from firmware_gen.capture import UndeclaredStateError

        fld = self.key.rpartition(".")[2]
        raise UndeclaredStateError(self.key, "is read in step() before step() writes it, so it "
                                   "carries the previous step's value, but it is not declared "
                                   "state", f"add {fld!r} to {self.owner}.STATE_FIELDS, or write "
                                   "it before reading it")

    __add__ = __radd__ = __sub__ = __rsub__ = __mul__ = __rmul__ = __truediv__ = refuse
    __rtruediv__ = __neg__ = __pos__ = __abs__ = __lt__ = __le__ = __gt__ = __ge__ = refuse
    __bool__ = __float__ = __int__ = __index__ = __pow__ = refuse

    def __eq__(self, o):
        self.refuse()

    __ne__ = __eq__
    __hash__ = object.__hash__


class Tracer:
    """Builds the node list; each method returns a `Signal` (or folds constants)."""

    def __init__(self, float_only: bool = False) -> None:
        self.float_only = float_only  # tracing for the double-precision C only: no fixed point,
        #   so a range that has no 32-bit format is no error (the format is never used)
        self.nodes: list[Node] = []
        self._consts: dict[tuple[float, float], int] = {}
        self._memo: dict[tuple, int] = {}
        self.bools: set[int] = set()

    # -- node creation ------------------------------------------------------------------
    def _format(self, lo: float, hi: float, where: str) -> QFormat:
        if not self.float_only:
            return format_for_range(lo, hi, where)
        try:
            return format_for_range(lo, hi, where)
        except FirmwareError:
            return QFormat(frac=0)

    def _add(self, op: str, args: tuple[int, ...], lo: float, hi: float, *, fmt: QFormat | None
             = None, pad: bool = True, **kw) -> Signal:
        key = (op, args, fmt, kw.get("cmp"), kw.get("table"), kw.get("bounds"), kw.get("div"),
               kw.get("float_op"), kw.get("float_args"))
        if op not in ("input", "state", "const") and key in self._memo:
            return Signal(self, self._memo[key])  # common subexpression
        where = f"{op} at {_caller()}"
        if fmt is None:
            f0 = self._format(lo, hi, where)
            if pad:
                p = 1e-9 * max(abs(lo), abs(hi)) + 3 * f0.lsb
                lo, hi = lo - p, hi + p
            fmt = self._format(lo, hi, where)
        node = Node(len(self.nodes), op, args, lo, hi, fmt, src="" if op in ("input", "state", "const") else where.split(" at ", 1)[1], **kw)
        self.nodes.append(node)
        self._memo[key] = node.id
        return Signal(self, node.id)

    def const(self, value: float) -> Signal:
        value = float(value)
        if not math.isfinite(value):
            raise FirmwareError(_caller(), f"constant {value} is not finite", "fix the parameter")
        ck = (value, math.copysign(1.0, value))  # -0.0 and 0.0 are two constants to Python
        if ck in self._consts:
            return Signal(self, self._consts[ck])
        fmt = self._format(value, value, f"constant {value}")
        q = fixed.quantize(value, fmt.frac) * fmt.lsb
        s = self._add("const", (), q, q, fmt=fmt, value=value)
        self._consts[ck] = s.id
        return s

    def input(self, name: str, lo: float, hi: float) -> Signal:
        f = self._format(lo, hi, f"input {name}")
        return self._add("input", (), lo - f.lsb, hi + f.lsb, fmt=f, name=name, bounds=(lo, hi))

    def state(self, name: str, lo: float, hi: float) -> Signal:
        return self._add("state", (), lo, hi, fmt=self._format(lo, hi, f"state {name}"),
                         name=name)

    def lift(self, x) -> Signal:
        if isinstance(x, Signal):
            return x
        if isinstance(x, NotYetWritten):
            x.refuse()
        if isinstance(x, bool):
            s = self.const(float(x))
            self.bools.add(s.id)
            return s
        if isinstance(x, Number):
            return self.const(x)
        raise FirmwareError(_caller(), f"unsupported value {x!r} in traced arithmetic",
                            "use floats and signals only")

    def is_const(self, s: Signal) -> bool:
        return s.node.op == "const"

    # -- ops ----------------------------------------------------------------------------
    def binary(self, op: str, a, b, div: float | None = None) -> Signal:
        """a op b; `div`: a mul traced from `a / div` (b is 1 / div)."""
        a, b = self.lift(a), self.lift(b)
        na, nb = a.node, b.node
        if na.op == "const" and nb.op == "const":
            x, y = na.value, nb.value
            if div is not None:
                return self.const(x / div)
            return self.const(x + y if op == "add" else x - y if op == "sub" else x * y)
        if op == "add":
            lo, hi = na.lo + nb.lo, na.hi + nb.hi
        elif op == "sub":
            lo, hi = na.lo - nb.hi, na.hi - nb.lo
        else:
            ps = (na.lo * nb.lo, na.lo * nb.hi, na.hi * nb.lo, na.hi * nb.hi)
            lo, hi = min(ps), max(ps)
            if a.id == b.id:  # a square is never negative
                lo = 0.0 if na.lo <= 0.0 <= na.hi else min(na.lo * na.lo, na.hi * na.hi)
        return self._add(op, (a.id, b.id), lo, hi, **({} if div is None else {"div": div}))

    def neg(self, a) -> Signal:
        a = self.lift(a)
        if self.is_const(a):
            return self.const(-a.node.value)
        n = a.node
        return self._add("neg", (a.id,), -n.hi, -n.lo, fmt=n.fmt, pad=False)

    def compare(self, cmp: str, a, b) -> Signal:
        a, b = self.lift(a), self.lift(b)
        s = self._add("cmp", (a.id, b.id), 0.0, 1.0, fmt=BOOL, pad=False, cmp=cmp)
        self.bools.add(s.id)
        return s

    def as_bool(self, c) -> Signal:
        c = self.lift(c)
        return c if c.id in self.bools else self.compare("ne", c, 0.0)

    def logical(self, op: str, a, b=None) -> Signal:
        args = (self.as_bool(a).id,) if op == "not" else (self.as_bool(a).id, self.as_bool(b).id)
        s = self._add(op, args, 0.0, 1.0, fmt=BOOL, pad=False)
        self.bools.add(s.id)
        return s

    def select(self, c, a, b) -> Signal:
        c, a, b = self.as_bool(c), self.lift(a), self.lift(b)
        if a.id == b.id:
            return a
        na, nb = a.node, b.node
        return self._add("select", (c.id, a.id, b.id), min(na.lo, nb.lo), max(na.hi, nb.hi))

    def minimum(self, a, b) -> Signal:
        return self.select(self.compare("lt", a, b), a, b)

    def maximum(self, a, b) -> Signal:
        return self.select(self.compare("gt", a, b), a, b)

    def absolute(self, a) -> Signal:
        return self.select(self.compare("lt", a, 0.0), self.neg(a), a)

    def clamp(self, a, lo, hi, fmt: QFormat | None = None, guard: bool = False,
              **float_of) -> Signal:
        """Saturation to constant bounds (`guard`: a safety net no valid input reaches;
        `float_of`: float_op=, float_args= of the Python computation a guard stands for)."""
        if isinstance(lo, Signal) or isinstance(hi, Signal):  # as ops.clamp computes it
            return self.select(self.compare("lt", a, lo), lo,
                               self.select(self.compare("gt", a, hi), hi, a))
        a = self.lift(a)
        n = a.node
        rlo, rhi = min(max(n.lo, lo), hi), max(min(n.hi, hi), lo)
        if fmt is None:
            f0 = self._format(rlo, rhi, f"clamp at {_caller()}")
            fmt = self._format(rlo - f0.lsb, rhi + f0.lsb, f"clamp at {_caller()}")
        return self._add("clamp", (a.id,), rlo - fmt.lsb, rhi + fmt.lsb,
                         fmt=QFormat(fmt.word, fmt.frac, fmt.signed, rounding="nearest",
                                     saturate=True),
                         bounds=(float(lo), float(hi)), name="guard" if guard else None,
                         **float_of)

    def interp(self, xs, ys, x) -> Signal:
        xs, ys = tuple(float(v) for v in xs), tuple(float(v) for v in ys)
        if len(xs) < 2 or len(xs) != len(ys) or any(b <= a for a, b in zip(xs, xs[1:])):
            raise FirmwareError(_caller(), "interp table needs >= 2 strictly increasing xs and "
                                "as many ys", "fix the table")
        x = self.lift(x)
        n = x.node
        pts = [n.lo, n.hi] + [v for v in xs if n.lo < v < n.hi]
        vals = [_float_interp(xs, ys, p) for p in pts]
        lo, hi = min(vals), max(vals)
        p = 1e-6 * max(abs(lo), abs(hi))
        return self._add("interp", (x.id,), lo - p, hi + p, table=(xs, ys))

    def atan2(self, y, x) -> Signal:
        y, x = self.lift(y), self.lift(x)
        return self._add("atan2", (y.id, x.id), -math.pi - 1e-4, math.pi + 1e-4)

    def sqrt(self, a) -> Signal:
        a = self.lift(a)
        n = a.node
        lo = math.sqrt(max(n.lo, 0.0)) * (1.0 - 2.0**-14)  # the integer root has 16 bits
        return self._add("sqrt", (a.id,), lo, math.sqrt(max(n.hi, 0.0)))

    def wrap_pi(self, a) -> Signal:
        """ops.wrap_pi's four steps; a step the range shows cannot fire is left out, and the
        range after a step is that of its two branches given the condition."""
        two_pi, pi = 2 * math.pi, math.pi
        a = self.lift(a)
        orig = a
        for up in (True, False, True, False):
            n = a.node
            m = 2 * n.fmt.lsb  # beyond quantization of the bound
            if (up and n.lo >= -pi + m) or (not up and n.hi < pi - m):
                continue  # never fires
            moved = a + two_pi if up else a - two_pi
            if (up and n.hi < -pi - m) or (not up and n.lo >= pi + m):
                a = moved  # always fires
                continue
            c = self.compare("lt", a, -pi) if up else self.compare("ge", a, pi)
            if up:  # true: a in [lo, -pi) moved up; false: a in [-pi, hi]
                lo, hi = min(n.lo + two_pi, -pi), max(-pi + two_pi, n.hi)
            else:  # true: a in [pi, hi] moved down; false: a in [lo, pi)
                lo, hi = min(n.lo, pi - two_pi), max(n.hi - two_pi, pi)
            a = self._add("select", (c.id, moved.id, a.id), lo, hi)
        # the float path computes all four steps on the argument, as Python does
        return self.clamp(a, -pi, pi, guard=True, float_op="wrap_pi", float_args=(orig.id,))

