"""Bad input to the log tools: one-line LogErrors naming the file and the problem."""

from __future__ import annotations

import pytest

from drone.cli import main
from drone.errors import LogError
from drone.log import FlightRecorder, read, read_log
from drone.log import meta
from drone.log.synthetic import model_files, write_flight


def _small_log(path, duration_s=0.2, **kw):
    rec = FlightRecorder(path, {"seed": 1}, model_files(), **kw)
    write_flight(rec, duration_s)
    rec.close()
    return path


def test_empty_file_is_refused_naming_the_file(tmp_path):
    p = tmp_path / "empty.mcap"
    p.write_bytes(b"")
    with pytest.raises(LogError, match="empty.mcap: empty file"):
        read(p)


def test_non_mcap_file_is_refused(tmp_path):
    p = tmp_path / "notes.mcap"
    p.write_text("this is not a flight log\n")
    with pytest.raises(LogError, match="notes.mcap: not an MCAP file"):
        read(p)


def test_missing_file_is_a_log_error(tmp_path):
    with pytest.raises(LogError, match="cannot read"):
        read(tmp_path / "nope.mcap")


def test_mcap_without_drone_metadata_is_not_a_flight_log(tmp_path):
    from mcap.writer import Writer

    p = tmp_path / "foreign.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    with pytest.raises(LogError, match="not a drone flight log"):
        read(p)


def test_log_from_a_newer_schema_version_is_refused(tmp_path, monkeypatch):
    p = tmp_path / "future.mcap"
    with monkeypatch.context() as m:
        m.setattr(meta, "LOG_SCHEMA_VERSION", meta.LOG_SCHEMA_VERSION + 1)
        _small_log(p)
    with pytest.raises(LogError, match=r"future.mcap: written with log schema version 2.*update"):
        read(p)


def test_log_missing_a_needed_topic_is_refused_by_plot_and_replay(tmp_path):
    p = tmp_path / "no_motors.mcap"
    rec = FlightRecorder(p, {}, model_files())
    rec.write("/sensors/imu", 0.0, (0, 0, -9.81, 0, 0, 0))
    rec.write("/truth/pose", 0.0, (0, 0, 0, 1, 0, 0, 0))
    rec.close()
    from drone.plot import plot
    from drone.replay import replay

    with pytest.raises(LogError, match=r"no_motors.mcap: no messages on /motors.*drone plot"):
        plot(p, tmp_path / "x.png")
    with pytest.raises(LogError, match=r"no messages on /motors.*drone replay"):
        replay(p, tmp_path / "x.rrd")


def test_replay_without_attached_model_says_so(tmp_path):
    p = tmp_path / "bare.mcap"
    rec = FlightRecorder(p, {})
    write_flight(rec, 0.05)
    rec.close()
    from drone.replay import replay

    with pytest.raises(LogError, match="no MJCF model attached"):
        replay(p, tmp_path / "x.rrd")


def test_cli_prints_one_line_and_exits_2(tmp_path, capsys):
    p = tmp_path / "bad.mcap"
    p.write_bytes(b"\x89MCAX garbage")
    for argv in (["log", "info", str(p)], ["plot", str(p)], ["replay", str(p)],
                 ["log", "recover", str(p), str(tmp_path / "out.mcap")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "bad.mcap: not an MCAP file" in err


def test_writing_an_undeclared_topic_names_the_choices(tmp_path):
    rec = FlightRecorder(None, {})
    with pytest.raises(LogError, match=r"/control/internals.*not declared.*rec.declare"):
        rec.write("/control/internals", 0.0, (1.0,))
    with pytest.raises(LogError, match="derived from /truth/pose"):
        rec.write("/tf", 0.0, (0, 0, 0, 1, 0, 0, 0))


def test_wrong_number_of_values_names_topic_and_fields_and_keeps_earlier_rows():
    rec = FlightRecorder(None, {})
    rec.write("/sensors/battery", 0.0, (4.0, 99.0))
    with pytest.raises(LogError, match=r"/sensors/battery.*1 values.*give 2: battery_v, "
                                       r"battery_pct"):
        rec.write("/sensors/battery", 0.005, (4.0,))
    rec.write("/sensors/battery", 0.01, (3.9, 98.0))
    assert list(rec.arrays()["/sensors/battery"]["battery_v"]) == [4.0, 3.9]


def test_negative_time_is_refused():
    rec = FlightRecorder(None, {})
    rec.write("/sensors/sonar", -0.005, (1.0,))
    with pytest.raises(LogError, match="t_s must be finite and >= 0"):
        rec.flush()


def test_bad_event_level_and_reserved_metadata_key_are_refused():
    rec = FlightRecorder(None, {})
    with pytest.raises(LogError, match="unknown level"):
        rec.event(0.0, "loud", "x")
    with pytest.raises(LogError, match="reserved"):
        FlightRecorder(None, {"log_schema_version": 3})


def test_declaring_a_topic_twice_or_with_bad_fields_is_refused():
    rec = FlightRecorder(None, {})
    rec.declare("/control/internals", ["a", "b"])
    with pytest.raises(LogError, match="declared twice"):
        rec.declare("/control/internals", ["a"])
    with pytest.raises(LogError, match="not a valid field name"):
        rec.declare("/firmware/pil", ["instr count"])
    with pytest.raises(LogError, match="unique"):
        rec.declare("/firmware/pil", ["a", "a"])


def test_write_after_close_is_refused(tmp_path):
    rec = FlightRecorder(tmp_path / "a.mcap", {})
    rec.close()
    with pytest.raises(LogError, match="after close"):
        rec.write("/sensors/sonar", 0.0, (1.0,))


def test_info_of_a_truncated_log_says_truncated(tmp_path, capsys):
    p = _small_log(tmp_path / "a.mcap")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(p.read_bytes()[:-100])
    assert main(["log", "info", str(cut)]) == 0
    assert "TRUNCATED" in capsys.readouterr().out
    assert not read_log(cut).complete


def test_a_value_that_is_not_a_number_is_refused_and_leaves_no_partial_row():
    rec = FlightRecorder(None, {})
    with pytest.raises(LogError, match=r"/sensors/imu.*not a number.*acc_x"):
        rec.write("/sensors/imu", 0.0, (1.0, 2.0, "high", 0.0, 0.0, 0.0))
    rec.write("/sensors/imu", 0.005, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    assert list(rec.arrays()["/sensors/imu"]["acc_z"]) == [3.0]


def test_unwritable_log_path_is_a_log_error(tmp_path):
    with pytest.raises(LogError, match="cannot write the log"):
        FlightRecorder(tmp_path, {})  # a folder, not a file
