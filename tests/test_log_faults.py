"""Faults around a flight log: damaged bytes, garbage, a full disk, two writers of one path,
colliding default names, SIGTERM and Ctrl-C. Each ends cleanly: a recoverable log, or a
one-line error."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from drone.cli import main
from drone.errors import LogError
from drone.log import FlightRecorder, read, read_log, recover
from drone.log.mcap_out import McapOut
from drone.log.synthetic import DT_S, model_files, write_flight

ROOT = Path(__file__).resolve().parents[1]
FLIP_BYTES = 50


def _chunked_log(path, seconds=6, per_chunk_s=0.5):
    """A synthetic log flushed every `per_chunk_s` of sim time: one chunk per topic each time."""
    rec = FlightRecorder(path, {"seed": 0}, model_files(), flush_interval_s=1e9)
    rec.declare("/control/internals", ["alt_p", "alt_i", "alt_d"])
    rec.event(0.0, "info", "takeoff")
    steps = int(round(per_chunk_s / DT_S))
    for k in range(int(round(seconds / per_chunk_s))):
        write_flight(rec, per_chunk_s, t0_s=k * steps * DT_S)
        rec.flush()
    rec.event(seconds, "info", "landed")
    rec.close()
    return rec.arrays()


def _chunks(path):
    """(start, end, messages) of every chunk record, from the file's own index."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return [(c.chunk_start_offset, c.chunk_start_offset + c.chunk_length,
             (c.message_index_length - 15 * len(c.message_index_offsets)) // 16)
            for c in summary.chunk_indexes]


def _flip(src, dst, at):
    blob = bytearray(src.read_bytes())
    for i in range(at, at + FLIP_BYTES):
        blob[i] ^= 0x5A
    dst.write_bytes(bytes(blob))


def _assert_subset_of(data, full):
    """Every message kept is one of the flight's (same time, same values): nothing invented."""
    for name, cols in data.items():
        if name == "/events":
            continue
        idx = np.searchsorted(full[name]["t_s"], cols["t_s"] - 1e-10)
        np.testing.assert_allclose(full[name]["t_s"][idx], cols["t_s"], rtol=0, atol=1e-9)
        for f, col in cols.items():
            if f != "t_s":
                np.testing.assert_array_equal(col, full[name][f][idx], err_msg=f"{name}.{f}")


def test_flipped_bytes_in_the_middle_lose_only_the_damaged_chunk(tmp_path, capsys):
    src, bad, fixed = tmp_path / "full.mcap", tmp_path / "bad.mcap", tmp_path / "fixed.mcap"
    full = _chunked_log(src)
    total = sum(len(c["t_s"]) for c in read(src).values())
    chunks = _chunks(src)
    assert len(chunks) > 100
    a, b, _ = chunks[len(chunks) // 2]  # a chunk in the middle of the file
    at = (a + b - FLIP_BYTES) // 2
    _flip(src, bad, at)
    hit = [n for a, b, n in chunks if a < at + FLIP_BYTES and b > at]
    assert len(hit) == 1
    assert main(["log", "recover", str(bad), str(fixed)]) == 0
    out = capsys.readouterr().out
    assert f"1 damaged stretch(es) skipped: bytes {a}-" in out
    kept = sum(len(c["t_s"]) for c in read(fixed).values())
    assert kept >= total - max(n for _, _, n in chunks)  # at most one chunk's messages lost
    assert kept == total - sum(hit)  # exactly the chunks the flipped bytes fell in
    assert f"kept {kept} messages" in out and f"at least {hit[0]} messages lost" in out
    _assert_subset_of(read(fixed), full)


@pytest.mark.parametrize("where", [0.03, 0.2, 0.45, 0.7, 0.9])
def test_damage_anywhere_in_the_data_loses_only_the_chunks_it_hits(tmp_path, where):
    src, bad, fixed = tmp_path / "full.mcap", tmp_path / "bad.mcap", tmp_path / "fixed.mcap"
    full = _chunked_log(src, seconds=3)
    total = sum(len(c["t_s"]) for c in read(src).values())
    chunks = _chunks(src)
    data_start, data_end = chunks[0][0], chunks[-1][1]
    at = int(data_start + where * (data_end - data_start))
    _flip(src, bad, at)
    hit = sum(n for a, b, n in chunks if a < at + FLIP_BYTES and b > at)
    r = recover(bad, fixed)
    assert r.messages == total - hit
    assert not r.was_complete or hit == 0
    log = read_log(fixed)
    assert log.complete and log.metadata == {"seed": 0}
    _assert_subset_of(log.topics, full)


def test_recovered_file_keeps_metadata_and_attachments_and_passes_log_info(tmp_path, capsys):
    src, fixed = tmp_path / "full.mcap", tmp_path / "fixed.mcap"
    _chunked_log(src, seconds=2)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[:src.stat().st_size * 3 // 4])
    assert main(["log", "recover", str(cut), str(fixed)]) == 0
    capsys.readouterr()
    assert main(["log", "info", str(fixed)]) == 0
    out = capsys.readouterr().out
    assert f"{fixed}: complete" in out and "seed: 0" in out and "synthetic.xml" in out
    log, orig = read_log(fixed), read_log(src)
    assert log.metadata == orig.metadata and log.attachments == orig.attachments
    assert list(log.topics) == list(orig.topics)


def test_info_of_a_truncated_log_says_where_in_one_line_and_names_recover(tmp_path, capsys):
    src = tmp_path / "full.mcap"
    _chunked_log(src, seconds=1)
    cut = tmp_path / "cut.mcap"
    size = src.stat().st_size * 2 // 3
    cut.write_bytes(src.read_bytes()[:size])
    assert main(["log", "info", str(cut)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"{cut}: truncated")
    assert lines[1].startswith(f"TRUNCATED at byte {size} (")
    assert f"drone log recover {cut} FIXED.mcap" in lines[1]


def test_info_reports_no_rate_for_events(tmp_path, capsys):
    p = tmp_path / "ev.mcap"
    rec = FlightRecorder(p, {})
    write_flight(rec, 0.5)
    rec.event(0.1, "info", "calibration done")
    rec.event(0.105, "info", "takeoff")  # 5 ms apart, as in a real flight
    rec.close()
    assert main(["log", "info", str(p)]) == 0
    out = capsys.readouterr().out
    events = next(line for line in out.splitlines() if line.strip().startswith("/events"))
    imu = next(line for line in out.splitlines() if line.strip().startswith("/sensors/imu"))
    assert "Hz" not in events and " 2 msgs" in events
    assert "200.0 Hz" in imu


@pytest.mark.parametrize("content", [os.urandom(5000), b"\x89MCAP0\r\n" + os.urandom(5000),
                                     b"\x89MCAP0\r\n"])
def test_recover_of_garbage_exits_2_and_writes_nothing(tmp_path, capsys, content):
    bad, fixed = tmp_path / "garbage.mcap", tmp_path / "fixed.mcap"
    bad.write_bytes(content)
    assert main(["log", "recover", str(bad), str(fixed)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"drone: error: {bad}: ")
    assert not fixed.exists()


def test_recover_of_a_log_without_any_message_exits_2(tmp_path, capsys):
    p, fixed = tmp_path / "empty_flight.mcap", tmp_path / "fixed.mcap"
    FlightRecorder(p, {"seed": 0}, model_files()).close()
    assert main(["log", "recover", str(p), str(fixed)]) == 2
    assert "nothing could be recovered" in capsys.readouterr().err and not fixed.exists()


# -- one writer per log --------------------------------------------------------------------------
def test_a_second_writer_of_the_same_log_is_refused_and_the_first_is_untouched(tmp_path):
    p = tmp_path / "one.mcap"
    first = FlightRecorder(p, {"seed": 0})
    write_flight(first, 0.2)
    first.flush()
    with pytest.raises(LogError, match=r"one.mcap: is being written by another flight"):
        FlightRecorder(p, {"seed": 1})
    write_flight(first, 0.2, t0_s=0.2)
    first.close()
    log = read_log(p)
    assert log.complete and log.metadata == {"seed": 0} and log.count("/motors") == 80
    FlightRecorder(p, {"seed": 2}).close()  # free again once the first has closed


def test_a_second_flight_to_a_log_being_written_is_a_one_line_error(tmp_path, capsys):
    p = tmp_path / "busy.mcap"
    holder = McapOut(p, "another flight")
    try:
        assert main(["fly", "--duration", "0", "--log", str(p)]) == 2
    finally:
        holder.close()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "busy.mcap: is being written by another flight" in err
    assert p.stat().st_size > 0  # the holder's header was not truncated by the refused flight


def test_a_recorder_that_fails_to_start_leaves_no_file_and_frees_the_path(tmp_path):
    from drone.log import doubles_topic

    p = tmp_path / "dup.mcap"
    twice = [doubles_topic("/extra", ["a"]), doubles_topic("/extra", ["b"])]
    with pytest.raises(LogError, match="declared twice"):
        FlightRecorder(p, {}, topics=twice)
    assert not p.exists()
    FlightRecorder(p, {}).close()  # not locked by the failed one


def test_two_default_log_names_in_the_same_second_differ(tmp_path, monkeypatch):
    from drone.commands import fly

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(fly.time, "strftime", lambda fmt, *a: "20260101-120000")
    names = [fly._reserve(fly._default_log("pid", "hover")) for _ in range(3)]
    assert len(set(names)) == 3 and all((tmp_path / n).is_file() for n in names)
    assert names == ["logs/pid_hover_20260101-120000.mcap", "logs/pid_hover_20260101-120000-2.mcap",
                     "logs/pid_hover_20260101-120000-3.mcap"]


def test_a_flight_refused_before_it_starts_leaves_no_default_log(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["fly", "--duration", "-1"]) == 2
    capsys.readouterr()
    assert list(tmp_path.rglob("*.mcap")) == []


# -- a full disk ---------------------------------------------------------------------------------
def test_log_to_dev_full_is_refused_before_the_flight(capsys):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    with pytest.raises(LogError, match="/dev/full: no space left"):
        FlightRecorder("/dev/full", {})
    assert main(["fly", "--duration", "0", "--log", "/dev/full"]) == 2
    err = capsys.readouterr().err  # this, or the CLI's earlier check of the --log path
    assert err.count("\n") == 1 and err.startswith("drone: error: ") and "/dev/full" in err


DISK_BYTES = 1_000_000  # the simulated disk: the model attachments (~200 kB) and some flight


@pytest.mark.parametrize("engine", ["kernel", "python"])
def test_disk_full_mid_flight_is_one_line_exit_2_and_the_log_recovers(tmp_path, monkeypatch,
                                                                      capsys, engine):
    from drone.flight import fly
    from drone.log import writer

    written = {"n": 0}

    def write_until_full(self, data):  # a disk of DISK_BYTES: fills, then ENOSPC
        room = DISK_BYTES - written["n"]
        if room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = os.write(self._fd, data[:room])
        written["n"] += n
        return n

    monkeypatch.setattr(McapOut, "_sys_write", write_until_full)
    monkeypatch.setattr(writer, "FLUSH_INTERVAL_S", 0.0)  # flush throughout the flight
    log, fixed = tmp_path / "full_disk.mcap", tmp_path / "fixed.mcap"
    assert main(["fly", "--duration", "2", "--log", str(log), "--engine", engine]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith(f"drone: error: {log}: disk full")
    assert f"drone log recover {log} FIXED.mcap" in err
    assert log.stat().st_size == DISK_BYTES
    monkeypatch.undo()
    r = recover(log, fixed)
    assert not r.was_complete and r.messages > 0
    data = read(fixed)
    t = data["/motors"]["t_s"]
    assert t[0] == 0.0 and 2.5 < t[-1] < 10.0  # the flight up to the full disk
    np.testing.assert_allclose(np.diff(t), 0.005, atol=1e-9)  # no gaps
    # the events went out with the frames: those up to the last frame kept are all there
    ref = [(ev_t, text) for ev_t, text in fly(duration_s=2.0).events if ev_t <= t[-1]]
    ev = data["/events"]
    assert len(ref) >= 2 and list(ev["text"]) == [text for _, text in ref]
    np.testing.assert_allclose(ev["t_s"], [t for t, _ in ref], rtol=0, atol=1e-9)


def test_a_write_error_keeps_what_was_flushed_and_close_adds_nothing(tmp_path, monkeypatch):
    p, fixed = tmp_path / "eio.mcap", tmp_path / "fixed.mcap"
    rec = FlightRecorder(p, {"seed": 0}, model_files())
    write_flight(rec, 0.5)
    rec.flush()
    size = p.stat().st_size

    def broken(self, data):
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(McapOut, "_sys_write", broken)
    write_flight(rec, 0.5, t0_s=0.5)
    with pytest.raises(LogError, match=r"eio.mcap: writing the log failed after \d+ bytes: "
                                       r"Input/output error \(check the disk, then `drone log "
                                       r"recover .*eio.mcap FIXED.mcap`"):
        rec.flush()
    rec.close()  # releases the file, raises nothing new, writes nothing more
    monkeypatch.undo()
    assert p.stat().st_size == size
    recover(p, fixed)
    assert read(fixed)["/motors"]["t_s"][-1] == pytest.approx(0.495)


# -- SIGTERM and SIGINT --------------------------------------------------------------------------
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_ends_a_flight_like_ctrl_c_exit_143_and_a_complete_log(tmp_path, sig):
    log = tmp_path / "term.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "drone", "fly", "--duration", "100000",
                             "--pace", "20", "--log", str(log), "--heartbeat"], cwd=ROOT,
                            text=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    last_beat, other = 0.0, []
    try:
        for line in proc.stderr:
            if line.startswith("heartbeat"):
                last_beat = float(line.split()[1])
                if last_beat >= 4.0:  # calibrated and in the air
                    proc.send_signal(sig)
                    break
            else:
                other.append(line)
        other += proc.stderr.readlines()
        proc.wait(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 128 + sig, other  # 143 for SIGTERM, 130 for SIGINT
    assert [line for line in other if not line.startswith("heartbeat")] == [
        f"drone: interrupted by {sig.name}\n"]
    flight = read_log(log)
    assert flight.complete
    t = flight.topics["/motors"]["t_s"]
    assert t[-1] >= last_beat and np.all(np.diff(t) > 0)
    texts = list(flight.topics["/events"]["text"])
    assert texts[0].startswith("calibration done") and texts[1].startswith("takeoff")
    assert texts[-1] == f"flight interrupted by {sig.name}"
    assert t[-1] < flight.topics["/events"]["t_s"][-1] <= t[-1] + 0.06  # where it stopped


def test_a_second_sigterm_while_the_log_closes_waits_for_the_close(tmp_path, monkeypatch,
                                                                    capsys):
    log = tmp_path / "twice.mcap"
    real_close = McapOut.close

    def close_after_another_sigterm(self):
        if not self.closed and self.failed is None:
            os.kill(os.getpid(), signal.SIGTERM)  # arrives as the summary is being written
        return real_close(self)

    monkeypatch.setattr(McapOut, "close", close_after_another_sigterm)
    assert main(["fly", "--duration", "0", "--log", str(log)]) == 143
    assert "interrupted by SIGTERM" in capsys.readouterr().err
    assert read_log(log).complete  # the signal waited until the file was whole
