"""Test stimulus for the back-to-back gates: random integer inputs and states, saturation paths.

`random_case(graph, rng, hover)` draws one step's integer inputs and a starting state: every
value uniform in its declared range, at an end of it, or near zero/mid (so comparisons and
saturations flip), or — `hover` — sensor readings near a level hover with the state's own
random extremes (so integrators and output limits saturate). `saturation_paths(graph)` lists the
clamp bounds range analysis says can be exceeded by more than rounding (guards excluded): the
paths a stimulus must hit.
"""

from __future__ import annotations

import random

from firmware_gen.fixed import quantize
from firmware_gen.ir import Graph, Node

HOVER_SI = {"acc_x": (0.0, 0.3), "acc_y": (0.0, 0.3), "acc_z": (-9.81, 0.3),
            "gyro_x": (0.0, 0.05), "gyro_y": (0.0, 0.05), "gyro_z": (0.0, 0.05),
            "sonar_m": (1.0, 0.3), "pressure_pa": (101325.0, 10.0), "battery_v": (3.9, 0.1),
            "battery_pct": (90.0, 3.0), "flow_vx_m_s": (0.0, 0.1), "flow_vy_m_s": (0.0, 0.1),
            "flow_valid": (1.0, 0.0)}  # name -> (mean, std), SI
HOVER_COMMANDS = {"alt_sp_m": 1.0, "armed": 1.0}  # the rest 0
# setpoint modes of the hover cases, exactly (drone.signals: x, y attitude, z position, yaw
# angle, as the built-in missions fly); other cases draw them at random like every input
HOVER_MODES = {"cmd_mode_x": 2.0, "cmd_mode_y": 2.0, "cmd_mode_z": 0.0, "cmd_mode_yaw": 0.0}


def hover_states(graph: Graph, rng: random.Random, steps: int = 700) -> list[dict[str, int]]:
    """States visited by the integer interpreter fed noisy level-hover readings (disarmed for
    the first 450 steps, then armed), from step 460 on: realistic starting points for the
    random cases."""
    from firmware_gen.intinterp import IntInterpreter

    ii = IntInterpreter(graph)
    out = []
    for k in range(steps):
        si = {nm: rng.gauss(*HOVER_SI[nm]) if nm in HOVER_SI else HOVER_MODES[nm]
              if nm in HOVER_MODES else (HOVER_COMMANDS.get(nm, 0.0) if k >= 450 else 0.0)
              for nm, _ in graph.inputs}
        up = 1.0 if k >= 450 else 0.0  # m: the readings of a drone 1 m up once armed
        si.update(sonar_m=up + rng.gauss(0.0, 0.01),
                  pressure_pa=101325.0 - 12.0 * up + rng.gauss(0.0, 2.0))
        ii.step(ii.quantize_inputs(si))
        if k >= 460:
            out.append(dict(ii.state))
    return out


def _draw(rng: random.Random, node: Node, lo: float, hi: float) -> int:
    f = node.fmt.frac
    a, b = quantize(lo, f), quantize(hi, f)
    u = rng.random()
    if u < 0.15:
        return a
    if u < 0.3:
        return b
    if u < 0.65:
        return rng.randint(a, b)
    span = (b - a) // 200 + 1
    centre = rng.choice((a, b, min(max(0, a), b), (a + b) // 2))
    return min(max(centre + rng.randint(-span, span), a), b)


def random_case(graph: Graph, rng: random.Random, hover: bool = False,
                start: list[dict[str, int]] | None = None
                ) -> tuple[dict[str, int], dict[str, int]]:
    """(inputs, state) as integers in the graph's formats, within the declared ranges; with
    `start` (e.g. `hover_states`) the state is a visited one with some fields at random."""
    inputs = {}
    for nm, i in graph.inputs:
        n = graph.nodes[i]
        if hover and nm in HOVER_MODES:
            inputs[nm] = quantize(HOVER_MODES[nm], n.fmt.frac)
        elif hover and (nm in HOVER_SI or rng.random() < 0.8):
            mu, sd = HOVER_SI.get(nm, (HOVER_COMMANDS.get(nm, 0.0), 0.3))
            v = min(max(rng.gauss(mu, sd), n.bounds[0]), n.bounds[1])
            inputs[nm] = quantize(v, n.fmt.frac)
        else:
            inputs[nm] = _draw(rng, n, *n.bounds)
    state = {s.name: _draw(rng, graph.nodes[s.read], graph.nodes[s.read].lo,
                           graph.nodes[s.read].hi) for s in graph.states}
    if start:  # a visited state with one to three fields at random (often at an end)
        base = dict(rng.choice(start))
        for s in rng.sample(graph.states, min(len(graph.states), rng.randint(1, 3))):
            n = graph.nodes[s.read]
            ends = (quantize(n.lo, n.fmt.frac), quantize(n.hi, n.fmt.frac))
            base[s.name] = rng.choice(ends) if rng.random() < 0.5 else state[s.name]
        state = base
    return inputs, state


def saturation_paths(graph: Graph, slack_lsb: int = 64, slack_rel: float = 1e-5
                     ) -> dict[int, set[str]]:
    """Clamp node id -> {"lo", "hi"} bounds its argument's range exceeds by more than rounding
    (slack_lsb LSB of the clamp, or slack_rel of the bound)."""
    out: dict[int, set[str]] = {}
    for n in graph.nodes:
        if n.op != "clamp" or n.name == "guard":
            continue
        a = graph.nodes[n.args[0]]
        slack = max(slack_lsb * n.fmt.lsb, slack_rel * max(abs(b) for b in n.bounds))
        p = set()
        if a.lo < n.bounds[0] - slack:
            p.add("lo")
        if a.hi > n.bounds[1] + slack:
            p.add("hi")
        if p:
            out[n.id] = p
    return out


def missed_paths(graph: Graph, saturated: dict[int, set[str]]) -> dict[int, set[str]]:
    return {i: p - saturated.get(i, set()) for i, p in saturation_paths(graph).items()
            if p - saturated.get(i, set())}
