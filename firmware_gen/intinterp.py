"""The integer interpreter: Python ints model the emitted C exactly (semantics in `fixed`).

Every step also checks each node's value against its analysed range (+-1 LSB): the gate that the
range analysis, and hence the C's int32 narrowing, is sound. `record_saturation` notes which
saturation paths (clamp bounds) the steps took, for the stimulus coverage gate.
"""

from __future__ import annotations

import math

from drone.errors import FirmwareError
from firmware_gen.fixed import checked_limits, conv, input_bounds, node_fn, quantize, state_init
from firmware_gen.ir import Graph


class IntInterpreter:
    """Runs a `Graph` on Python ints exactly as the emitted C does; checks every node's range."""

    def __init__(self, graph: Graph, record_saturation: bool = False) -> None:
        self.graph = graph
        self.state: dict[str, int] = {}
        # clamp node id -> {"lo", "hi"}: which saturation paths have been taken (if recording)
        self.saturated: dict[int, set[str]] | None = {} if record_saturation else None
        # integer limits every node's value is checked against: its range +- 1 LSB, in int32
        self._limits = [checked_limits(n) for n in graph.nodes]
        leaves = ("const", "input", "state")
        self._fns = [None if n.op in leaves else node_fn(n, graph.nodes) for n in graph.nodes]
        self._consts = {n.id: quantize(n.value, n.fmt.frac) for n in graph.nodes
                        if n.op == "const"}
        self.initialize()

    def initialize(self) -> None:
        g = self.graph
        self.state = {s.name: state_init(s.init, g.nodes[s.read]) for s in g.states}

    def quantize_inputs(self, inputs: dict[str, float]) -> dict[str, int]:
        """Input values in their formats, saturated to the declared ranges (as the adapter does)."""
        out = {}
        for name, i in self.graph.inputs:
            n = self.graph.nodes[i]
            v = float(inputs[name])
            v = min(max(v, n.bounds[0] - 1.0), n.bounds[1] + 1.0) if math.isfinite(v) else 0.0
            q = quantize(v, n.fmt.frac)  # (huge values were brought near the range: no overflow)
            lo, hi = input_bounds(n)
            out[name] = min(max(q, lo), hi)
        return out

    def step(self, inputs_q: dict[str, int]) -> dict[str, int]:
        """One step on integer inputs; updates `state`; returns integer outputs."""
        g = self.graph
        v = [0] * len(g.nodes)
        for n, fn, (lo, hi) in zip(g.nodes, self._fns, self._limits):
            if fn is not None:
                r = fn(v)
            elif n.op == "const":
                r = self._consts[n.id]
            elif n.op == "input":
                r = inputs_q[n.name]
            else:
                r = self.state[n.name]
            if not (lo <= r <= hi):
                raise FirmwareError(f"node {n.id} ({n.op} {n.src or n.name or ''})",
                                    f"integer value {r} (x 2^-{n.fmt.frac}) leaves the node's "
                                    f"range [{n.lo}, {n.hi}]",
                                    "generator bug: range analysis is unsound here")
            v[n.id] = r
            if self.saturated is not None and n.op == "clamp":
                raw = conv(v[n.args[0]], g.nodes[n.args[0]].fmt.frac, n.fmt.frac,
                           n.fmt.rounding)
                if raw != r:
                    self.saturated.setdefault(n.id, set()).add("lo" if raw < r else "hi")
        for s in g.states:
            self.state[s.name] = v[s.next]
        return {name: v[i] for name, i in g.outputs}
