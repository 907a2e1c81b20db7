"""`--backend ray`: the same flights as tasks on a Ray cluster (optional extra: `pip install ray`).

Connects to the cluster named by `RAY_ADDRESS` (or `address`) when given, otherwise starts a
local Ray instance with `jobs` CPUs and stops it afterwards. Each task is `run_flight(cfg, i)`,
the function the process backend runs, so the records are identical.
"""

from __future__ import annotations

import os


LOCAL_OBJECT_STORE_BYTES = 100 * 1024 * 1024  # records are small; keep /dev/shm use low


def _ray():
    from drone.extras import require

    return require("ray", "--backend ray", "a Ray campaign (or use --backend process)")


def init_local(num_cpus: int) -> None:
    """Start a quiet local Ray instance with `num_cpus` CPUs in this process (no dashboard,
    a small object store). `run_on_ray` uses one already running and leaves it running."""
    _ray().init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False,
                object_store_memory=LOCAL_OBJECT_STORE_BYTES, logging_level="warning",
                configure_logging=True)


def run_on_ray(cfg, jobs: int, tick, address: str | None = None) -> list[dict]:
    ray = _ray()
    from drone.sweep.campaign import run_flight

    address = address or os.environ.get("RAY_ADDRESS")
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            init_local(jobs)
    try:
        task = ray.remote(num_cpus=1)(run_flight)
        pending = [task.remote(cfg, i) for i in range(cfg.flights)]
        records: list[dict] = []
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            records.extend(ray.get(done))
            tick(len(records), cfg.flights)
        return records
    finally:
        if started:
            ray.shutdown()
