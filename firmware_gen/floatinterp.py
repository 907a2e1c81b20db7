"""Float interpreter of the IR: the traced controller in double precision, no quantization.

By default it runs the fixed-point graph's structure in float: it must match the plain Python
float execution of the flight software up to `x / c` becoming `x * (1 / c)`, inputs clamped to
their declared ranges, states and outputs saturated to theirs and `wrap_pi` steps the ranges
show idle left out; it is the reference the fixed-point execution is compared against in LSB.
With `exact=True` it computes what `firmware_gen.emit_f64` emits, Python's own float semantics
(true division, no clamping or saturation the tracer added, every `wrap_pi` step), and equals
the Python flight software bit for bit (motor outputs then rounded as `FlightSoftware.step`).
"""

from __future__ import annotations

import math

from drone.fsw import ops
from firmware_gen.ir import Graph


class FloatInterpreter:
    def __init__(self, graph: Graph, exact: bool = False) -> None:
        self.graph = graph
        self.exact = exact
        if exact:
            from firmware_gen.emit_c import motor_outputs

            self._motors = set(motor_outputs(graph))
        self.state: dict[str, float] = {}
        self.initialize()

    def initialize(self) -> None:
        self.state = {s.name: float(s.init) for s in self.graph.states}

    def step(self, inputs: dict[str, float]) -> dict[str, float]:
        g = self.graph
        nodes = g.nodes
        v = [0.0] * len(nodes)
        for n in nodes:
            op, a = n.op, n.args
            if op == "const":
                r = n.value
            elif op == "input":
                r = float(inputs[n.name])
                if not self.exact:
                    r = min(max(r, n.bounds[0]), n.bounds[1])
            elif op == "state":
                r = self.state[n.name]
            elif op == "add":
                r = v[a[0]] + v[a[1]]
            elif op == "sub":
                r = v[a[0]] - v[a[1]]
            elif op == "mul":
                r = v[a[0]] / n.div if self.exact and n.div is not None else v[a[0]] * v[a[1]]
            elif op == "neg":
                r = -v[a[0]]
            elif op == "cmp":
                x, y, c = v[a[0]], v[a[1]], n.cmp
                r = float(x < y if c == "lt" else x <= y if c == "le" else x > y if c == "gt"
                          else x >= y if c == "ge" else x == y if c == "eq" else x != y)
            elif op == "and":
                r = float(bool(v[a[0]]) and bool(v[a[1]]))
            elif op == "or":
                r = float(bool(v[a[0]]) or bool(v[a[1]]))
            elif op == "not":
                r = float(not v[a[0]])
            elif op == "select":
                r = v[a[1]] if v[a[0]] else v[a[2]]
            elif op == "clamp" and self.exact and n.float_op == "wrap_pi":
                r = ops.wrap_pi(v[n.float_args[0]])
            elif op == "clamp" and self.exact and n.name == "guard":
                r = v[a[0]]
            elif op == "clamp" and self.exact:
                r = ops.clamp(v[a[0]], n.bounds[0], n.bounds[1])
            elif op == "clamp":
                r = min(max(v[a[0]], n.bounds[0]), n.bounds[1])
            elif op == "interp":
                r = ops.interp(n.table[0], n.table[1], v[a[0]])
            elif op == "atan2":
                r = math.atan2(v[a[0]], v[a[1]])
            elif op == "sqrt":
                r = math.sqrt(v[a[0]]) if v[a[0]] > 0 else 0.0
            else:
                raise ValueError(f"unknown op {op}")
            v[n.id] = r
        if self.exact:
            for s in g.states:
                self.state[s.name] = v[s.value]
            return {name: float(math.floor(v[i] + 0.5)) if name in self._motors else v[i]
                    for (name, _), i in zip(g.outputs, g.output_values)}
        for s in g.states:
            self.state[s.name] = v[s.next]
        return {name: v[i] for name, i in g.outputs}
