"""The firmware's resource figures against their budgets (reported, never asserted).

`measure(graph, arm)` runs the ARM926 image on the emulator over the back-to-back stimulus
(random cases across every declared range, hover cases, a visited-state start) and reports the
worst instruction count of one step, with .text, state-struct and stack bytes.
"""

from __future__ import annotations

import random

from firmware_gen.build import ArmBuild
from firmware_gen.ir import Graph

BUDGETS = {"instructions_per_step": 3000, "text_bytes": 6 * 1024, "state_bytes": 512,
           "stack_bytes": 256}


def measure(graph: Graph, arm: ArmBuild, steps: int = 1000, seed: int = 0) -> dict:
    """Measured figures, the budgets and whether each is met."""
    from firmware_gen.pil import PilTarget
    from firmware_gen.stimulus import hover_states, random_case

    pil = PilTarget(graph, arm.elf)
    rng = random.Random(seed)
    start = hover_states(graph, rng)
    for k in range(steps):
        q, st = random_case(graph, rng, hover=k % 2 == 1, start=start if k % 3 else None)
        pil.state = st
        pil.step(q)
    measured = {
        "instructions_per_step": pil.max_instructions,
        "text_bytes": arm.text_bytes,
        "state_bytes": 4 * max(len(graph.states), 1),
        # the larger of -fstack-usage (step + deepest helper chain) and the emulator's mark
        "stack_bytes": max(arm.step_stack_bytes, arm.stack_bytes.get(f"{graph.name}_step", 0),
                           pil.stack_bytes),
    }
    return {"measured": measured, "budget": dict(BUDGETS), "steps": steps,
            "rodata_bytes": arm.rodata_bytes,
            "within": {k: measured[k] <= BUDGETS[k] for k in BUDGETS}}
