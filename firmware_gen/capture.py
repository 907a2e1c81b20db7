"""Trace a controller into a `Graph`: declare input/state ranges, run its step once on signals.

    graph = trace_controller("ctrl", step, inputs={"acc_z": (-40, 40), ...},
                             components={"alt": alt_pid, "est": estimator},
                             state_ranges={"alt.integral": (-2, 2), ...},
                             outputs={"m1": OutputDecl(0, 500, word=16), ...})

`step(signals: dict[str, Signal]) -> dict[str, value]` calls the components' ordinary `step`
methods. Each component lists its mutable float attributes in `STATE_FIELDS`; their values after
`reset()` are the initial state. A component may declare `STATE_RANGES = {field: (lo, hi)}`;
`state_ranges` (keys "component.field") override it. While tracing, the functions of
`drone.fsw.ops` (and copies bound by `from drone.fsw.ops import ...` in `drone.fsw.*`) are replaced
by tracing versions and restored afterwards.
"""

from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass
from typing import Any, Callable

from drone.errors import FirmwareError
from drone.fsw import ops as float_ops
from firmware_gen.ir import Graph, QFormat, StateVar, prune
from firmware_gen.trace import Signal, Tracer

OP_NAMES = ("select", "clamp", "minimum", "maximum", "absolute", "logical_and", "logical_or",
            "logical_not", "interp", "atan2", "sqrt", "wrap_pi")


@dataclass(frozen=True)
class OutputDecl:
    """An output saturated to [lo, hi] and stored in `word` bits with `frac` fraction bits."""

    lo: float
    hi: float
    word: int = 32
    frac: int | None = None  # None: chosen from [lo, hi]


def traced_ops(tracer: Tracer) -> dict[str, Callable]:
    """Versions of the ops functions that build nodes when any argument is a signal."""

    def sym(*xs) -> bool:
        return any(isinstance(x, Signal) for x in xs)

    def wrap(name: str, method: Callable, n_sig: int | None = None) -> Callable:
        orig = getattr(float_ops, name)

        def f(*args):
            if sym(*(args if n_sig is None else args[-n_sig:])):
                return method(*args)
            return orig(*args)

        f.__name__ = name
        return f

    t = tracer
    return {
        "select": wrap("select", t.select),
        "clamp": wrap("clamp", t.clamp),
        "minimum": wrap("minimum", t.minimum),
        "maximum": wrap("maximum", t.maximum),
        "absolute": wrap("absolute", t.absolute),
        "logical_and": wrap("logical_and", lambda a, b: t.logical("and", a, b)),
        "logical_or": wrap("logical_or", lambda a, b: t.logical("or", a, b)),
        "logical_not": wrap("logical_not", lambda a: t.logical("not", a)),
        "interp": wrap("interp", t.interp, n_sig=1),
        "atan2": wrap("atan2", t.atan2),
        "sqrt": wrap("sqrt", t.sqrt),
        "wrap_pi": wrap("wrap_pi", t.wrap_pi),
    }


@contextlib.contextmanager
def patched_ops(tracer: Tracer, prefixes: tuple[str, ...] = ("drone.fsw",)):
    """Install tracing ops over `drone.fsw.ops` and over names bound from it in `prefixes`."""
    new = traced_ops(tracer)
    saved = []
    for modname, mod in list(sys.modules.items()):
        if mod is None or not (modname.startswith(prefixes)):
            continue
        for name in OP_NAMES:
            cur = getattr(mod, name, None)
            if cur is not None and cur is getattr(float_ops, name):
                saved.append((mod, name, cur))
    try:
        for mod, name, _ in saved:
            setattr(mod, name, new[name])
        yield new
    finally:
        for mod, name, cur in saved:
            setattr(mod, name, cur)


def _state_range(comp: Any, prefix: str, field: str, overrides: dict) -> tuple[float, float]:
    key = f"{prefix}.{field}"
    if key in overrides:
        return overrides[key]
    ranges = getattr(comp, "STATE_RANGES", {}) or {}
    if field in ranges:
        return ranges[field]
    raise FirmwareError(f"state {key}", "has no declared range",
                        f"add {field!r} to {type(comp).__name__}.STATE_RANGES or pass "
                        f"state_ranges={{{key!r}: (lo, hi)}}")


def trace_controller(name: str, step: Callable[[dict[str, Signal]], dict[str, Any]],
                     inputs: dict[str, tuple[float, float]], components: dict[str, Any],
                     outputs: dict[str, OutputDecl],
                     state_ranges: dict[str, tuple[float, float]] | None = None,
                     prefixes: tuple[str, ...] = ("drone.fsw",)) -> Graph:
    """Run `step` once on signals and return the IR `Graph` (components are left reset)."""
    if not name.isidentifier():
        raise FirmwareError("firmware name", f"{name!r} is not a C identifier", "use [a-z_0-9]")
    state_ranges = dict(state_ranges or {})
    t = Tracer()
    sig_in = {nm: t.input(nm, float(lo), float(hi)) for nm, (lo, hi) in inputs.items()}
    reads: list[tuple[str, Any, str, Signal, float, tuple[float, float]]] = []
    for prefix, comp in components.items():
        if hasattr(comp, "reset"):
            comp.reset()
        for fld in getattr(comp, "STATE_FIELDS", ()):
            init = float(getattr(comp, fld))
            rng = _state_range(comp, prefix, fld, state_ranges)
            s = t.state(f"{prefix}.{fld}", float(rng[0]), float(rng[1]))
            if rng[0] <= init <= rng[1]:  # stored saturated to rng and starting inside it: the
                s.node.bounds = (float(rng[0]), float(rng[1]))  # value read is always in rng
            reads.append((f"{prefix}.{fld}", comp, fld, s, init, rng))
    for _, comp, fld, s, _, _ in reads:
        setattr(comp, fld, s)
    try:
        with patched_ops(t, prefixes):
            result = step(sig_in)
        states = []
        for nm, comp, fld, s, init, rng in reads:
            val = t.lift(getattr(comp, fld))  # what Python stores; the firmware saturates it
            nxt = t.clamp(val, rng[0], rng[1], fmt=s.node.fmt)
            nxt.node.src = f"store {nm}"
            states.append(StateVar(nm, s.id, nxt.id, init, val.id))
        outs, values = [], []
        for nm, decl in outputs.items():
            if nm not in result:
                raise FirmwareError(f"output {nm}", "not returned by the traced step",
                                    f"return a dict with keys {sorted(outputs)}")
            fmt = None
            if decl.frac is not None:
                fmt = QFormat(word=decl.word, frac=decl.frac)
            elif decl.word != 32:
                fmt = QFormat(word=decl.word, frac=0)
            val = t.lift(result[nm])  # what Python returns
            o = t.clamp(val, decl.lo, decl.hi, fmt=fmt)
            values.append(val.id)
            o.node.src = o.node.src if o.node.src.startswith("store") else f"output {nm}"
            outs.append((nm, o.id))
    finally:  # no signal may stay behind in a component
        for _, comp, fld, _, init, _ in reads:
            setattr(comp, fld, init)
        for comp in components.values():
            if hasattr(comp, "reset"):
                comp.reset()
    keep = {s.next for s in states} | {i for _, i in outs}
    keep |= {s.value for s in states} | set(values)  # (read by those anyway)
    nodes, m = prune(t.nodes, keep)
    states = [StateVar(s.name, m[s.read], m[s.next], s.init, m[s.value]) for s in states]
    return Graph(name, nodes, [(nm, m[s.id]) for nm, s in sig_in.items()], states,
                 [(nm, m[i]) for nm, i in outs], [m[i] for i in values])
