"""Figures of the logging path for `drone bench`: write() cost, bulk encoding, read and replay
conversion times, on a synthetic flight at the real rate (no simulator needed)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from drone.log.reader import read_log
from drone.log.synthetic import model_files, write_flight
from drone.log.writer import FlightRecorder


def bench_logging(duration_s: float = 60.0, folder: str | Path | None = None) -> dict:
    """Wall-clock figures (s, us) of logging and replaying a synthetic `duration_s` flight."""
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(folder or tmp)
        path = base / "bench.mcap"
        # write() alone: the hot-path call with a constant tuple, into a recorder that never
        # flushes during the loop (the bulk encoding is measured by close below).
        mem = FlightRecorder(None, {}, flush_interval_s=1e9)
        values, write, n = (0.1, 0.2, -9.81, 0.01, 0.02, 0.03), mem.write, 100_000
        t0 = time.perf_counter()
        for _ in range(n):
            write("/sensors/imu", 0.005, values)
        t_calls = time.perf_counter() - t0

        rec = FlightRecorder(path, {"bench": True}, model_files(), flush_interval_s=1.0)
        rec.declare("/control/internals", ["a", "b", "c"])
        t0 = time.perf_counter()
        write_flight(rec, duration_s)
        t_write = time.perf_counter() - t0
        t0 = time.perf_counter()
        rec.close()
        t_close = time.perf_counter() - t0
        size = path.stat().st_size
        t0 = time.perf_counter()
        log = read_log(path)
        t_read = time.perf_counter() - t0
        from drone.replay import build

        res = build(log, base / "bench.rrd")
        messages = sum(log.count(t) for t in log.topics)
    return {
        "log_sim_s": duration_s,
        "log_messages": messages,
        "log_messages_per_sim_s": messages / duration_s,
        "log_write_us": t_calls / n * 1e6,  # one write() call (plus its loop)
        "log_write_loop_s": t_write,  # synthetic generator + write() + flushes during the flight
        "log_encode_close_s": t_close,  # bulk encoding + zstd of what was buffered, summary
        "log_bytes": size,
        "log_read_s": t_read,
        "replay_convert_s": res.convert_s,
        "replay_total_s": t_read + res.convert_s,
    }
