"""Outlining: expression trees whose C is identical become one shared C function.

The traced flight software repeats itself — `cos_approx` on four angles, one output chain per
motor, the steps of every `wrap_pi` — and the straight-line C then repeats the same
instructions. A *tree* is a node (its root) with the arguments that nothing else reads, and
theirs, down to its *parameters* (inputs, states, values other nodes also read). Two trees are
the same when every node's C line is the same text up to the names of its arguments: then one
`static` function, called with the parameters, computes both, and the integers cannot differ
(it is the same C, which `IntInterpreter` models node by node). Constants stay in the text, so
only trees with equal constants, formats, alignments and saturation limits are shared.

Only the emitted code changes: the graph, its hash and the interpreters do not. A call costs
a few instructions per step (arguments, branch, return), so a tree is outlined only where the
code saved clearly exceeds that (`worth`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Callable

from firmware_gen.ir import Graph

REF = re.compile(r"\bn(\d+)\b")
LEAVES = ("const", "input", "state")
CALL_COST = 5  # instructions per call: argument moves, bl, return (ARM926, typical)
NODE_COST = 3  # instructions per node of straight-line code (typical)


@dataclass
class Shared:
    name: str  # C function name
    nparams: int
    body: list[str]  # C lines of the function body (parameters p0.., returns the root)
    calls: int = 0


@dataclass
class Outlining:
    functions: list[Shared] = field(default_factory=list)
    call: dict[int, tuple[str, list[int]]] = field(default_factory=dict)  # root -> (fn, params)
    inside: dict[int, int] = field(default_factory=dict)  # tree node (not root) -> root


def worth(size: int, count: int) -> bool:
    """Whether sharing a tree of `size` nodes found `count` times saves code."""
    return (count - 1) * size * NODE_COST > count * CALL_COST + 8


def outline(g: Graph, line: Callable[[int], str], prefix: str, min_size: int = 4) -> Outlining:
    """Find the shared trees of `g`; `line(i)` is node i's C statement (`const int32_t nI = ...;`)."""
    users: dict[int, int] = {}
    for n in g.nodes:
        for a in n.args:
            users[a] = users.get(a, 0) + 1
    for _, i in g.outputs:
        users[i] = users.get(i, 0) + 1
    for s in g.states:
        users[s.next] = users.get(s.next, 0) + 1

    def internal(i: int) -> bool:
        return g.nodes[i].op not in LEAVES and users.get(i, 0) == 1

    def tree(root: int) -> tuple[tuple, list[int], list[int]]:
        """(structural key, tree nodes in evaluation order, parameter nodes in key order)."""
        params: list[int] = []
        nodes: list[int] = []

        def walk(i: int) -> tuple:
            n = g.nodes[i]
            subs = []
            for a in n.args:
                if g.nodes[a].op == "const":
                    subs.append(("k",))
                elif internal(a):
                    subs.append(walk(a))
                else:
                    if a not in params:
                        params.append(a)
                    subs.append(("p", params.index(a)))
            nodes.append(i)
            pos = {a: k for k, a in enumerate(n.args)}
            text = REF.sub(lambda m: "@" if int(m.group(1)) == i else
                           (f"#{pos[int(m.group(1))]}" if int(m.group(1)) in pos else m.group(0)),
                           line(i))
            return (text, tuple(subs))

        key = walk(root)
        return key, sorted(nodes), params

    groups: dict[tuple, list[tuple[int, list[int], list[int]]]] = {}
    for n in g.nodes:
        if n.op in LEAVES or n.op == "interp" and not n.args:
            continue
        key, nodes, params = tree(n.id)
        if len(nodes) >= min_size:
            groups.setdefault(key, []).append((n.id, nodes, params))
    res = Outlining()
    taken: set[int] = set()
    ranked = sorted(groups.values(), key=lambda v: -(len(v) - 1) * len(v[0][1]))
    for members in ranked:
        members = [m for m in members if not taken.intersection(m[1])]
        if len(members) < 2 or not worth(len(members[0][1]), len(members)):
            continue
        root, nodes, params = members[0]
        name = f"{prefix}{len(res.functions)}"
        rename = {p: f"p{k}" for k, p in enumerate(params)}
        body = [REF.sub(lambda m: rename.get(int(m.group(1)), m.group(0)), line(i))
                for i in nodes]
        body.append(f"return n{root};")
        res.functions.append(Shared(name, len(params), body, len(members)))
        for r, ns, ps in members:
            taken.update(ns)
            res.call[r] = (name, ps)
            for i in ns:
                if i != r:
                    res.inside[i] = r
    return res
