"""Tune the PID's gains for hover in gusts and with mass variation, by the cross-entropy method
over the Gymnasium environment `drone/Hover-v0` (no GPU, no deep learning: a few minutes on two
cores).

    python examples/tune_hover_cem.py                    # the full run (~2 min on one core)
    python examples/tune_hover_cem.py --quick            # the CI configuration (seconds)
    python examples/tune_hover_cem.py --out logs/cem     # + before/after figures (matplotlib)

Each candidate is a set of PID gains (log scale around the designed ones); its objective is the
mean return of the hover task (reward 1 / (1 + (d / 0.25 m)^2) per 5 ms, d the CoG's distance
to the hover point) over the same scenarios for every candidate: Dryden gusts of 0.5 m/s and
the airframe's mass scaled by 0.9 or 1.1 (common random numbers: the scenarios' seeds are
fixed, so candidates differ only by their gains). The action holds the hover point; the
flight software's position, velocity, attitude and altitude loops do the flying, with the
candidate's gains (the takeoff before the handover too). The designed gains are generation 0's
mean, so "before" is the designed PID and "after" the best candidate found; both are then
flown on as many held-out scenarios (other seeds), which the search never saw.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# the gains tuned (drone.fsw.controllers.pid.PidConfig fields)
TUNED = ("kp_alt_n_m", "kd_alt_n_s_m", "ki_alt_n_m_s", "kp_pos_1_s", "kv_rad_s_m")
HOLD = np.array([0.0, 0.0, 1.1, 0.0], dtype=np.float32)  # x, y, altitude (m), yaw (rad)


@dataclass(frozen=True)
class CemConfig:
    generations: int = 6
    population: int = 10
    elite: int = 3
    scenarios: int = 4  # (seed, mass scale) pairs every candidate flies
    episode_s: float = 4.0
    wind_sigma_m_s: float = 0.5
    sigma0: float = 0.35  # initial std of the log-gains (x1.4 per sigma)
    seed: int = 0


QUICK = CemConfig(generations=2, population=4, elite=2, scenarios=2, episode_s=1.0)


def designed_gains() -> dict:
    from drone.flight import FlightConfig
    from drone.flight_setup import fsw_config
    from drone.fsw.flight_software import FlightSoftware

    c = FlightSoftware(fsw_config(FlightConfig())).controller.cfg
    return {k: float(getattr(c, k)) for k in TUNED}


def episode_return(gains: dict, seed: int, mass_scale: float, cfg: CemConfig,
                   trace: list | None = None) -> float:
    import gymnasium

    import drone.envs  # noqa: F401  (registers drone/Hover-v0)

    env = gymnasium.make("drone/Hover-v0", privileged=True, time_limit_s=cfg.episode_s,
                         wind_sigma_m_s=cfg.wind_sigma_m_s, gains=gains,
                         plant_options={"mass_scale": mass_scale})
    obs, _ = env.reset(seed=seed)
    names = env.unwrapped.observation_names
    ix = [names.index(f"truth.{f}") for f in ("x_m", "y_m", "alt_m")]
    total, done = 0.0, False
    while not done:
        obs, r, term, trunc, info = env.step(HOLD)
        total += r
        done = term or trunc
        if trace is not None:
            trace.append(np.linalg.norm(obs[ix] - HOLD[:3]))
    env.close()
    return total


def scenarios(cfg: CemConfig, held_out: bool = False) -> list[tuple[int, float]]:
    """(seed, mass scale) pairs; `held_out`: as many others, never seen by the search."""
    rng = np.random.default_rng(cfg.seed + (2000 if held_out else 1000))
    return [(int(rng.integers(2**31)), (0.9, 1.1)[i % 2]) for i in range(cfg.scenarios)]


def objective(gains: dict, cfg: CemConfig, held_out: bool = False) -> float:
    return float(np.mean([episode_return(gains, s, m, cfg)
                          for s, m in scenarios(cfg, held_out)]))


def clip_gains(log_g: np.ndarray) -> dict:
    """Gains from log-gains, held inside their declared ranges (drone.fieldspec)."""
    from dataclasses import fields

    from drone.fieldspec import spec_of
    from drone.fsw.controllers.pid import PidConfig

    specs = {f.name: spec_of(f) for f in fields(PidConfig)}
    out = {}
    for k, v in zip(TUNED, np.exp(log_g)):
        s = specs.get(k)
        lo = s.lo if s is not None and s.lo is not None else 0.0
        hi = s.hi if s is not None and s.hi is not None else math.inf
        out[k] = float(min(max(v, lo + 1e-9), hi))
    return out


def cem(cfg: CemConfig, log=print) -> dict:
    rng = np.random.default_rng(cfg.seed)
    g0 = designed_gains()
    mean = np.log([g0[k] for k in TUNED])
    std = np.full(len(TUNED), cfg.sigma0)
    before = objective(g0, cfg)
    best = (before, g0)
    history = [{"generation": 0, "best": before, "mean_objective": before}]
    log(f"designed gains: objective {before:.1f}")
    for gen in range(1, cfg.generations + 1):
        cands = mean + std * rng.standard_normal((cfg.population, len(TUNED)))
        scores = []
        for c in cands:
            g = clip_gains(c)
            scores.append(objective(g, cfg))
            if scores[-1] > best[0]:
                best = (scores[-1], g)
        order = np.argsort(scores)[::-1][:cfg.elite]
        mean = cands[order].mean(axis=0)
        std = np.maximum(cands[order].std(axis=0), 0.05)
        history.append({"generation": gen, "best": best[0], "mean_objective": float(np.mean(scores))})
        log(f"generation {gen}: best so far {best[0]:.1f}, population mean {np.mean(scores):.1f}")
    held = {"before": objective(g0, cfg, True), "after": objective(best[1], cfg, True)}
    log(f"held-out scenarios: designed {held['before']:.1f}, tuned {held['after']:.1f}")
    return {"before": before, "after": best[0], "designed_gains": g0, "best_gains": best[1],
            "held_out": held, "history": history, "config": cfg.__dict__}


def figures(result: dict, cfg: CemConfig, out: Path) -> list[Path]:
    from drone.extras import require

    plt = require("matplotlib.pyplot", "--out", "the figures")
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, ax = plt.subplots(figsize=(6, 3.5))
    h = result["history"]
    ax.plot([r["generation"] for r in h], [r["best"] for r in h], "o-", label="best so far")
    ax.plot([r["generation"] for r in h], [r["mean_objective"] for r in h], "s--",
            label="population mean")
    ax.set_xlabel("generation")
    ax.set_ylabel(f"mean return ({cfg.scenarios} scenarios, {cfg.episode_s:g} s)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / "cem_objective.png")
    fig.savefig(paths[-1], dpi=120)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    seed, mass = scenarios(cfg)[0]
    for label, g in (("designed", result["designed_gains"]), ("tuned", result["best_gains"])):
        tr: list = []
        episode_return(g, seed, mass, cfg, tr)
        ax.plot(np.arange(len(tr)) * 0.005, tr, label=label)
    ax.set_xlabel("time after handover, s")
    ax.set_ylabel("distance to the hover point, m")
    ax.set_title(f"scenario 1: gusts {cfg.wind_sigma_m_s} m/s, mass x{mass}")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / "cem_before_after.png")
    fig.savefig(paths[-1], dpi=120)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the small CI configuration")
    ap.add_argument("--out", type=Path, help="folder for result.json and the figures")
    args = ap.parse_args(argv)
    cfg = QUICK if args.quick else CemConfig()
    t0 = time.perf_counter()
    result = cem(cfg)
    result["wall_s"] = time.perf_counter() - t0
    print(f"objective {result['before']:.1f} -> {result['after']:.1f} "
          f"in {result['wall_s']:.0f} s; gains {json.dumps(result['best_gains'])}")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "result.json").write_text(json.dumps(result, indent=1))
        for p in figures(result, cfg, args.out):
            print(f"figure: {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
