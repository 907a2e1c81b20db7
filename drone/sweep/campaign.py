"""Monte Carlo campaigns: N flights over the envelope, in parallel processes or on a Ray cluster.

    cfg = SweepConfig(flights=200, seed=0)
    records = run_campaign(cfg, jobs=2, backend="process", progress=lambda done, n: ...)

Every flight is `run_flight(cfg, i)`: a pure function of (cfg, i), so the records (sorted by
index) are the same whatever the backend, the number of jobs or the order of completion.

Outcome of a flight ("success"): the flight software did the right thing for the drawn drone.
  * expected exit status: `battery_low_at_takeoff` if the battery read below 50 % at the takeoff
    cycle (the firmware's battery rule: a correct refusal is a correct outcome), else `completed`;
  * success = the exit status is the expected one and, for a flight that flew, the hover-window
    altitude RMS error <= `alt_rms_limit_m` and the max tilt while flying (from takeoff to the
    start of the landing; touchdown, e.g. on the platform's edge, is left out) <= `tilt_limit_rad`.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Callable

from drone.errors import ConfigError, DroneError
from drone.fieldspec import INT, PATH, PYTHON, STR, Naming, check_fields, spec
from drone.signals import ExitStatus
from drone.sweep.envelope import NAMES, draw, flight_kwargs, flight_seed

BACKENDS = ("process", "ray")
BATTERY_TAKEOFF_PCT = 50.0  # the firmware's takeoff rule, %


@dataclass(frozen=True)
class SweepConfig:
    flights: int = spec(200, kind=INT, lo=1, hi=10**6, option="--flights")  # number of flights
    # campaign seed: flight i's draws depend only on (seed, i)
    seed: int = spec(0, kind=INT, lo=0, hi=2**64 - 1, option="--seed")
    vary: tuple[str, ...] = NAMES  # enabled variations (drone.sweep.envelope.NAMES)
    # fraction of every variation's range (1: the full envelope)
    amplitude: float = spec(1.0, lo=0.0, hi=1.0, option="--amplitude")
    controller: str = spec("pid", kind=STR, option="--controller")
    mission: str = spec("hover", kind=PATH, option="--mission")
    # hover phase, s (the flight is 8.5 s longer: calibrate, takeoff, land)
    duration_s: float = spec(10.0, lo=0.0, hi=1e6, unit="s", option="--duration")
    # success: hover altitude RMS error at most this
    alt_rms_limit_m: float = spec(0.05, lo=0.0, hi=10.0, lo_open=True, unit="m",
                                  option="--alt-rms-limit")
    # success: max tilt over the flight at most this
    tilt_limit_rad: float = spec(math.radians(20.0), lo=0.0, hi=math.pi, lo_open=True, unit="rad",
                                 option="--tilt-limit", option_scale=180.0 / math.pi,
                                 option_unit="deg")
    base: dict = field(default_factory=dict)  # extra FlightConfig fields for every flight

    def validate(self, naming: Naming = PYTHON) -> None:
        """Every field, then flight 0's FlightConfig (which reads the mission), here and not
        in a worker: a bad setting stops the campaign before any flight."""
        check_fields(self, naming)
        bad = [v for v in self.vary if v not in NAMES]
        if bad:
            raise ConfigError("--vary" if naming.cli else "vary", f"unknown variation(s) {bad}",
                              f"choose from {NAMES}")
        flight_config(self, 0)[0].validate(naming)


def flight_config(cfg: SweepConfig, index: int, draws: dict | None = None):
    """The FlightConfig of flight `index` and its draws (given, e.g. an envelope corner, or
    drawn from (cfg.seed, index))."""
    from drone.flight import FlightConfig

    draws = draw(cfg.seed, index, cfg.vary, cfg.amplitude) if draws is None else dict(draws)
    kw = dict(controller=cfg.controller, mission=cfg.mission, duration_s=cfg.duration_s,
              seed=flight_seed(cfg.seed, index), log_path=None)
    kw.update(cfg.base)
    for key, value in flight_kwargs(draws).items():
        kw[key] = {**kw.get(key, {}), **value} if isinstance(value, dict) else value
    return FlightConfig(**kw), draws


def _max_tilt_flying(result, mission) -> float:
    """Max tilt (rad) from the first armed cycle to the first landing cycle."""
    import numpy as np

    tw = result.arrays["/truth/twist"]
    sel = np.array([mission.setpoint(float(x)).phase not in ("calibrate", "land", "idle")
                    for x in tw["t_s"]], dtype=bool)
    if not sel.any():
        return math.nan
    tilt = np.arccos(np.clip(np.cos(tw["roll_rad"][sel]) * np.cos(tw["pitch_rad"][sel]), -1, 1))
    return float(tilt.max())


def _battery_at_takeoff(result, mission) -> float:
    bat = result.arrays["/sensors/battery"]
    for t, pct in zip(bat["t_s"], bat["battery_pct"]):
        if mission.setpoint(float(t)).armed:
            return float(pct)
    return math.nan  # never reached takeoff


def run_flight(cfg: SweepConfig, index: int, draws: dict | None = None) -> dict:
    """Fly flight `index` of the campaign (with `draws` instead of its own, if given); a
    JSON-friendly record of its draws and outcome."""
    from drone.flight import fly
    from drone.missions import make_mission

    fc, draws = flight_config(cfg, index, draws)
    rec = {"index": index, "seed": fc.seed, "draws": draws}
    t0 = time.perf_counter()
    try:
        res = fly(fc)
    except DroneError as e:  # a campaign reports a broken flight, it does not stop
        rec.update(exit_status="error", expected_status=ExitStatus.COMPLETED.value, success=False,
                   flew=False, error=str(e), wall_time_s=time.perf_counter() - t0)
        return rec
    s = res.summary
    mission = make_mission(fc.mission, fc.duration_s)
    pct = _battery_at_takeoff(res, mission)
    tilt_flying = _max_tilt_flying(res, mission)
    expected = (ExitStatus.BATTERY_LOW_AT_TAKEOFF if pct < BATTERY_TAKEOFF_PCT
                else ExitStatus.COMPLETED)
    flew = expected is ExitStatus.COMPLETED
    ok = s["exit_status"] == expected.value
    if ok and flew:
        ok = (s["altitude_rms_error_m"] <= cfg.alt_rms_limit_m
              and tilt_flying <= cfg.tilt_limit_rad)
    rec.update(exit_status=s["exit_status"], expected_status=expected.value, success=bool(ok),
               flew=flew, battery_pct_at_takeoff=pct,
               altitude_rms_error_m=_num(s["altitude_rms_error_m"]),
               max_tilt_rad=_num(s["max_tilt_rad"]), max_tilt_flying_rad=_num(tilt_flying),
               max_tilt_hover_rad=_num(s["max_tilt_hover_rad"]),
               max_altitude_m=_num(s["max_altitude_m"]), sim_time_s=s["sim_time_s"],
               wall_time_s=time.perf_counter() - t0)
    return rec


def _num(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def run_campaign(cfg: SweepConfig, jobs: int | None = None, backend: str = "process",
                 progress: Callable[[int, int], None] | None = None,
                 ray_address: str | None = None) -> list[dict]:
    """All flights' records, sorted by index. `jobs`: worker processes (None: all cores;
    1 with the process backend: in this process; with Ray: the local instance's CPUs).
    `progress(done, total)` after each flight. `ray_address`: a Ray cluster to join."""
    cfg.validate()
    jobs = jobs or os.cpu_count() or 1
    if jobs < 1:
        raise ConfigError("--jobs", f"{jobs} is not a positive count", "e.g. 2")
    if backend not in BACKENDS:
        raise ConfigError("--backend", f"unknown backend {backend!r}", f"choose {BACKENDS}")
    n = cfg.flights
    tick = progress or (lambda done, total: None)
    if backend == "ray":
        from drone.sweep.ray_backend import run_on_ray

        records = run_on_ray(cfg, jobs, tick, ray_address)
    elif jobs == 1:
        records = []
        for i in range(n):
            records.append(run_flight(cfg, i))
            tick(len(records), n)
    else:
        records = _run_processes(cfg, jobs, tick)
    return sorted(records, key=lambda r: r["index"])


def _run_processes(cfg: SweepConfig, jobs: int, tick) -> list[dict]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    n = cfg.flights
    # spawn: clean workers (no inherited MuJoCo or rerun state); each imports drone once
    ctx = multiprocessing.get_context("spawn")
    records: list[dict] = []
    with ProcessPoolExecutor(max_workers=min(jobs, n), mp_context=ctx) as pool:
        futures = [pool.submit(run_flight, cfg, i) for i in range(n)]
        for fut in as_completed(futures):
            records.append(fut.result())
            tick(len(records), n)
    return records


def config_dict(cfg: SweepConfig) -> dict:
    d = asdict(cfg)
    d["vary"] = list(cfg.vary)
    return d
