"""`drone sweep`: a Monte Carlo robustness campaign over the envelope; table, JSON and plot."""

from __future__ import annotations

import math
import sys
import time

NAME = "sweep"
HELP = "Monte Carlo campaign over mass, inertia, thrust, motors, IMU, battery, wind, sonar"


def add_arguments(p) -> None:
    from drone.sweep.envelope import NAMES

    p.add_argument("--flights", type=int, default=200, metavar="N", help="flights (default 200)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument("--jobs", type=int, default=None, metavar="J",
                   help="parallel workers (default: all cores; 1: in this process)")
    p.add_argument("--backend", default="process", help="process | ray (default process)")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="Ray cluster to join (default: $RAY_ADDRESS, else a local instance)")
    p.add_argument("--out", default="sweeps", metavar="DIR",
                   help="folder for sweep.json and sweep.png (default sweeps)")
    p.add_argument("--vary", default="all", metavar="LIST",
                   help=f"all, none, or a comma list of: {', '.join(NAMES)} (default all)")
    p.add_argument("--amplitude", type=float, default=1.0, metavar="A",
                   help="fraction of every variation's range, 0..1 (default 1: full envelope)")
    p.add_argument("--controller", default="pid", help="open_loop | p | pid (default pid)")
    p.add_argument("--mission", default="hover",
                   help="hover | step | square | figure8 | FILE.csv (default hover)")
    p.add_argument("--duration", type=float, default=10.0, metavar="S",
                   help="hover phase of each flight, s (default 10)")
    p.add_argument("--alt-rms-limit", type=float, default=0.05, metavar="M",
                   help="success: hover altitude RMS error at most this, m (default 0.05)")
    p.add_argument("--tilt-limit", type=float, default=20.0, metavar="DEG",
                   help="success: max tilt over the flight at most this, deg (default 20)")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")


def run(args) -> int:
    from rich.console import Console

    from drone.fieldspec import CLI
    from drone.outputs import output_dir
    from drone.sweep import (SweepConfig, config_dict, parse_vary, plot, run_campaign, summarize,
                             table, write_json)

    cfg = SweepConfig(flights=args.flights, seed=args.seed, vary=parse_vary(args.vary),
                      amplitude=args.amplitude,
                      controller=args.controller, mission=args.mission, duration_s=args.duration,
                      alt_rms_limit_m=args.alt_rms_limit,
                      tilt_limit_rad=math.radians(args.tilt_limit))
    cfg.validate(CLI)
    out = output_dir(args.out, "--out")
    progress, stop = _progress(cfg.flights)
    t0 = time.perf_counter()
    try:
        records = run_campaign(cfg, jobs=args.jobs, backend=args.backend, progress=progress,
                               ray_address=args.ray_address)
    finally:
        stop()
    wall = time.perf_counter() - t0
    summary = summarize(records)
    console = Console()
    from drone.sweep.envelope import NAMES

    vary = "all" if cfg.vary == NAMES else ",".join(cfg.vary) or "none"
    amp = "" if cfg.amplitude == 1.0 else f" at {cfg.amplitude:g} of the ranges"
    title = f"sweep: {cfg.flights} flights, seed {cfg.seed}, vary {vary}{amp}"
    console.print(table(summary, title))
    timing = {"wall_s": wall, "backend": args.backend, "jobs": args.jobs,
              "flights_per_s": len(records) / wall if wall > 0 else None}
    js = write_json(out / "sweep.json", config_dict(cfg), summary, records, timing)
    console.print(f"json: {js}")
    if not args.no_plot:
        console.print(f"plot: {plot(out / 'sweep.png', records, cfg.vary, title)}")
    console.print(f"wall time {wall:.1f} s ({timing['flights_per_s']:.2f} flights/s, "
                  f"backend {args.backend})")
    return 0


def _progress(total: int):
    if not sys.stderr.isatty():
        return None, lambda: None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(TextColumn("flights"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    transient=True)
    prog.start()
    task = prog.add_task("sweep", total=total)

    def update(done: int, n: int) -> None:
        prog.update(task, completed=done)

    return update, prog.stop
