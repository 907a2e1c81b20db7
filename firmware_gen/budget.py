"""The firmware's resource figures against their budgets (reported by `drone firmware`).

`measure(graph, arm)` runs the ARM926 image on the emulator over the back-to-back stimulus
(random cases across every declared range, hover cases, a visited-state start) and reports the
worst instruction count of one step, with .text, state-struct and stack bytes.
"""

from __future__ import annotations

import random

from firmware_gen.build import ArmBuild
from firmware_gen.ir import Graph

# The one declaration of the firmware's budgets (the flashable-firmware limits: everything
# linked into the library's step within 4000 ARM926 instructions, 8 KiB of .text, 512 B of
# stack; the state struct within 512 B); `drone firmware` and `drone bench` report against it
# and tests/test_firmware_budget.py holds the built-in controllers to it.
BUDGETS = {"instructions_per_step": 4000, "text_bytes": 8 * 1024, "state_bytes": 512,
           "stack_bytes": 512}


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
