"""The learning example (examples/tune_hover_cem.py) in its small configuration: it runs, its
best-so-far never falls, what it reports is what its gains fly (same seeds, same episodes), and
its gains stay in their declared ranges. Plus the bench's environment figures run."""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import fields
from pathlib import Path

import pytest

pytest.importorskip("dm_control")
pytest.importorskip("gymnasium")

ROOT = Path(__file__).resolve().parent.parent


def _example():
    spec = importlib.util.spec_from_file_location("tune_hover_cem",
                                                  ROOT / "examples" / "tune_hover_cem.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (its dataclasses look their module up)
    spec.loader.exec_module(mod)
    return mod


def test_cem_example_quick():
    ex = _example()
    res = ex.cem(ex.QUICK, log=lambda *a: None)
    best = [h["best"] for h in res["history"]]
    assert best == sorted(best) and res["after"] == best[-1] >= res["before"] == best[0]
    assert len(res["history"]) == ex.QUICK.generations + 1
    # the reported objective is what the reported gains fly (common random numbers)
    assert ex.objective(res["best_gains"], ex.QUICK) == res["after"]
    assert ex.objective(res["designed_gains"], ex.QUICK) == res["before"]
    assert res["held_out"]["after"] == ex.objective(res["best_gains"], ex.QUICK, held_out=True)
    assert ex.scenarios(ex.QUICK, True) != ex.scenarios(ex.QUICK)
    from drone.fieldspec import spec_of
    from drone.fsw.controllers.pid import PidConfig

    specs = {f.name: spec_of(f) for f in fields(PidConfig)}
    for k, v in res["best_gains"].items():
        s = specs[k]
        assert (s.lo is None or v >= s.lo) and (s.hi is None or v <= s.hi), (k, v)


def test_bench_env_figures_run():
    from drone import bench

    assert {"env_steps_per_s", "batched_env_steps_per_s"} <= set(bench.FIGURES)
    assert "gym_env_steps_per_s" in bench.CONTEXT
    assert bench.env_speed(20) > 0 and bench.env_speed(20, gym=True) > 0
