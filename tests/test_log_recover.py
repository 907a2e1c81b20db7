"""Durability: truncated logs read up to the cut; `drone log recover` rebuilds a valid file;
a writer killed with SIGKILL loses at most the last second.

The SIGKILL test runs WRITER (a paced synthetic flight that prints the sim time it has written,
one line per 50 ms of sim time). To test a real flight instead, point WRITER at a command that
prints the same progress lines (e.g. a `drone fly --log PATH` with a progress option).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from drone.cli import main
from drone.log import FlightRecorder, read, read_log, recover
from drone.log.synthetic import DT_S, model_files, write_flight

ROOT = Path(__file__).resolve().parents[1]
KILL_AFTER_S = 3.0  # wall time before the SIGKILL
SPEED = 1.0  # sim seconds per wall second of the paced writer: 1 s of wall = 1 s of flight
WRITER = """
import sys, time
from drone.log import FlightRecorder
from drone.log.synthetic import model_files, write_flight
rec = FlightRecorder(sys.argv[1], {"seed": 0}, model_files(), flush_interval_s=1.0)
rec.declare("/control/internals", ["alt_p", "alt_i", "alt_d"])
speed = float(sys.argv[2]); t0 = time.monotonic(); k = 0
while True:
    write_flight(rec, 0.05, t0_s=k * 0.05)
    k += 1
    print(f"{k * 0.05:.3f}", flush=True)
    time.sleep(max(0.0, t0 + k * 0.05 / speed - time.monotonic()))
"""


def _log(path, duration_s=2.0, flush_interval_s=0.0):
    rec = FlightRecorder(path, {"seed": 0}, model_files(), flush_interval_s=flush_interval_s)
    rec.declare("/control/internals", ["alt_p", "alt_i", "alt_d"])
    write_flight(rec, duration_s)
    rec.close()
    return rec


def _assert_prefix_of(data, full, upto_s=None):
    """Every topic in `data` is an exact prefix of `full` (nothing invented, nothing skipped)."""
    for name, cols in data.items():
        if name == "/events":
            continue
        n = len(cols["t_s"])
        if upto_s is not None:
            assert n == 0 or cols["t_s"][-1] >= upto_s, name
        np.testing.assert_allclose(cols["t_s"], full[name]["t_s"][:n], rtol=0, atol=1e-9)
        for f, col in cols.items():
            if f != "t_s":  # the log keeps time in whole nanoseconds
                np.testing.assert_array_equal(col, full[name][f][:n], err_msg=f"{name}.{f}")


def test_a_log_cut_anywhere_reads_and_recovers_everything_before_the_cut(tmp_path):
    src = tmp_path / "full.mcap"
    rec = _log(src)
    full = rec.arrays()
    blob = src.read_bytes()
    kept_before = -1
    for frac in np.linspace(0.05, 0.999, 9):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(blob[:int(len(blob) * frac)])
        data = read(cut)
        _assert_prefix_of(data, full)
        fixed = tmp_path / "fixed.mcap"
        r = recover(cut, fixed)
        assert not r.was_complete and r.dropped_bytes > 0
        assert r.messages == sum(len(c["t_s"]) for c in data.values())
        assert r.messages >= kept_before  # a later cut never keeps less
        kept_before = r.messages
        again = read_log(fixed)
        assert again.complete
        _assert_prefix_of(again.topics, full)


def test_recovered_file_is_a_valid_indexed_mcap_for_the_mcap_library(tmp_path):
    from mcap.reader import make_reader

    src = tmp_path / "full.mcap"
    _log(src)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[:src.stat().st_size * 2 // 3])
    fixed = tmp_path / "fixed.mcap"
    r = recover(cut, fixed)
    with open(fixed, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        n = sum(1 for _ in reader.iter_messages())
        assert [a.name for a in reader.iter_attachments()] == [a[0] for a in model_files()]
    assert summary is not None and summary.statistics.message_count == n == r.messages > 0


def test_recover_of_a_complete_log_keeps_every_message(tmp_path, capsys):
    src = tmp_path / "full.mcap"
    rec = _log(src)
    fixed = tmp_path / "fixed.mcap"
    assert main(["log", "recover", str(src), str(fixed)]) == 0
    out = capsys.readouterr().out
    total = sum(len(c["t_s"]) for c in read(src).values())
    assert f"kept {total} messages" in out and "(complete)" in out
    _assert_prefix_of(read(fixed), rec.arrays())


def test_recover_refuses_to_overwrite_its_source(tmp_path):
    from drone.errors import LogError

    src = tmp_path / "full.mcap"
    _log(src, 0.1)
    with pytest.raises(LogError, match="is the file being recovered"):
        recover(src, src)


def test_writer_killed_with_sigkill_loses_at_most_the_last_second(tmp_path):
    path = tmp_path / "killed.mcap"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(SPEED)],
                            stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    written_s = 0.0
    start = time.monotonic()
    try:
        for line in proc.stdout:
            written_s = float(line)
            if time.monotonic() - start >= KILL_AFTER_S:
                break
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert written_s > 1.5, "writer did not get going"
    fixed = tmp_path / "fixed.mcap"
    r = recover(path, fixed)
    assert not r.was_complete
    data = read(fixed)
    # what a full recorder would hold for the same sim time
    ref = FlightRecorder(None, {})
    ref.declare("/control/internals", ["alt_p", "alt_i", "alt_d"])
    for k in range(int(round(written_s / 0.05)) + 40):
        write_flight(ref, 0.05, t0_s=k * 0.05)
    full = ref.arrays()
    lost_s = 1.0 * SPEED + 0.05  # one flush interval of flight, plus one progress line
    for name in ("/sensors/imu", "/motors", "/truth/pose", "/tf", "/control/internals"):
        t = data[name]["t_s"]
        assert t[-1] >= written_s - lost_s, (name, t[-1], written_s)
        np.testing.assert_allclose(np.diff(t), DT_S, atol=1e-9)  # no gaps
    _assert_prefix_of({k: v for k, v in data.items() if k != "/tf"}, full)
