"""The drone's firmware against its budgets: `RSEDU_control` -> step as a whole, as the drone
runs it (the ARM librsedu.so), declared once here (`BUDGETS`).

  instructions_static  the static worst case of one RSEDU_control call (`armstatic`: the
                       machine code's longest path, loops at their declared counts), every
                       callee included; checked against the emulator (`pil_max_instructions`,
                       the whole library on unicorn: never above the bound)
  stack_bytes          the static stack of the whole call chain (sp offsets of the machine code)
  text_bytes           the code of everything linked into librsedu.so (every executable
                       section: .text, and .plt if there were one)
  state_bytes          the flight software's state struct
  soft_float_calls     __aeabi_f*/__aeabi_d* helpers reachable from RSEDU_control or referenced
                       by its objects (the ARM926 has no FPU: float32 -> fixed by integer ops)
"""

from __future__ import annotations

import random

from firmware_gen.ir import Graph

BUDGETS = {"instructions_static": 4000, "stack_bytes": 512, "text_bytes": 8 * 1024,
           "state_bytes": 512, "soft_float_calls": 0}
SOFT_FLOAT = ("__aeabi_f", "__aeabi_d")


def measure(graph: Graph, lib: dict, mission, dt_s: float, cycles: int = 1000,
            seed: int = 0) -> dict:
    """Measured figures of a built librsedu (`rsedu.build(..., arm=True)`), the budgets and
    whether each is met. The emulator runs `cycles` RSEDU_control calls with random HAL
    readings across and beyond the declared sensor ranges (NaN, inf among them) and flow
    frames, from counter 1 through the take-off."""
    from firmware_gen import fsw_spec, rsedu
    from firmware_gen.armstatic import Analyzer, load_image
    from firmware_gen.build import elf_summary
    from firmware_gen.rsedu_replay import HAL_FLOATS, RseduPil, f32

    img = load_image(lib["arm_symbols"])
    bound = Analyzer(img, rsedu.loop_trips(graph, mission, dt_s)).bound("RSEDU_control")
    soft = sorted({c for c in bound.calls if c.startswith(SOFT_FLOAT)}
                  | {s for o in lib["arm_objects"] for s in elf_summary(o)[2]
                     if s.startswith(SOFT_FLOAT)})
    pil = RseduPil(lib["arm"])
    rng = random.Random(seed)
    specials = [float("nan"), float("inf"), -float("inf"), 0.0]
    for _ in range(cycles):
        r = {}
        for f in HAL_FLOATS:
            lo, hi = fsw_spec.SENSOR_RANGES[f]
            r[f] = rng.choice(specials) if rng.random() < 0.05 else f32(
                rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo)))
        r["battery_pct"] = rng.randint(0, 120)
        flow = (f32(rng.uniform(-0.1, 0.1)), f32(rng.uniform(-0.1, 0.1)), 1.0) \
            if rng.random() < 0.3 else None
        pil.cycle(r, flow)
    text = sum(size for _, size, flags in _sections(lib["arm"]) if flags & 0x4)  # SHF_EXECINSTR
    measured = {"instructions_static": bound.instructions, "stack_bytes": bound.stack_bytes,
                "text_bytes": text, "state_bytes": 4 * max(len(graph.states), 1),
                "soft_float_calls": len(soft)}
    return {"measured": measured, "budget": dict(BUDGETS), "cycles": cycles,
            "pil_max_instructions": pil.max_instructions, "pil_stack_bytes": pil.stack_bytes,
            "pil_within_static": (pil.max_instructions <= bound.instructions
                                  and pil.stack_bytes <= bound.stack_bytes),
            "soft_float": soft,
            "within": {k: measured[k] <= BUDGETS[k] for k in BUDGETS}}


def _sections(path):
    from elftools.elf.elffile import ELFFile

    with open(path, "rb") as f:
        return [(s.name, s["sh_size"], s["sh_flags"]) for s in ELFFile(f).iter_sections()]
