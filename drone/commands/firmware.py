"""`drone firmware --out DIR`: trace the flight software, emit fixed-point C, build and size it.

Writes <name>.c/.h, <name>_params.h, <name>_hook.c/.h (C99, <stdint.h> only), the strict-warning
host library (SIL), the ARM926 object and linked image (PIL), and prints where they are with the
IR hash, .text/.rodata bytes, state struct bytes, stack bytes and (emulated) the worst
instruction count of one step against the budgets.
"""

from __future__ import annotations

import json
from pathlib import Path

NAME = "firmware"
HELP = "emit the flight software as fixed-point C and build it for the host and the ARM926"


def add_arguments(p) -> None:
    p.add_argument("--out", default="firmware/build", help="output folder (default firmware/build)")
    p.add_argument("--controller", default="pid", help="controller to trace: open_loop | p | pid, "
                   "a registered or installed name, path/file.py:Class or package.module:Class")
    p.add_argument("--no-arm", action="store_true", help="skip the ARM926 build")
    p.add_argument("--pil-steps", type=int, default=500,
                   help="emulated steps for the worst-case instruction count (0: skip)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args) -> int:
    from firmware_gen.fsw_spec import default_fsw, trace_fsw
    from firmware_gen.ir import GENERATOR_VERSION
    from firmware_gen.runtime import build_all

    graph = trace_fsw(default_fsw(args.controller))
    out = Path(args.out).resolve()
    built = build_all(graph, out, arm=not args.no_arm)
    summary = {
        "generator": GENERATOR_VERSION, "name": graph.name, "ir_hash": graph.hash(),
        "nodes": len(graph.nodes), "out": str(out),
        "files": {k: str(v) for k, v in built["paths"].items()},
        "host_library": str(built["library"]),
        "state_bytes": 4 * max(len(graph.states), 1),
    }
    if "arm" in built:
        a = built["arm"]
        summary.update(arm_object=str(a.obj), arm_image=str(a.elf), text_bytes=a.text_bytes,
                       rodata_bytes=a.rodata_bytes,
                       stack_bytes=a.step_stack_bytes or a.stack_bytes.get(f"{graph.name}_step"))
        if args.pil_steps > 0:
            from firmware_gen.budget import measure

            summary["budgets"] = measure(graph, a, steps=args.pil_steps)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"firmware {graph.name} (IR {summary['ir_hash']}, {summary['nodes']} nodes) in {out}")
    print(f"  C sources : {', '.join(Path(v).name for v in summary['files'].values())}")
    print(f"  host lib  : {summary['host_library']}")
    if "arm" in built:
        print(f"  ARM926    : {summary['arm_object']} (.text {summary['text_bytes']} B, "
              f".rodata {summary['rodata_bytes']} B, stack {summary['stack_bytes']} B)")
    print(f"  state     : {summary['state_bytes']} B")
    if "budgets" in summary:
        b = summary["budgets"]
        for k, v in b["measured"].items():
            mark = "ok" if b["within"][k] else "OVER"
            print(f"  {k:<22}: {v} (budget {b['budget'][k]}, {mark})")
    return 0
