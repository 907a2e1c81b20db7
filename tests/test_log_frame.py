"""`FlightRecorder.frame`: several topics in one write per cycle, read back as if written apart."""

from __future__ import annotations

import numpy as np
import pytest

from drone.errors import LogError
from drone.log import FlightRecorder, read

TOPICS = ("/sensors/sonar", "/sensors/battery", "/control")


def _rows(n):
    rng = np.random.default_rng(3)
    return [(k * 0.005, tuple(rng.normal(size=7).tolist())) for k in range(n)]


def test_frame_rows_read_back_like_separate_writes(tmp_path):
    rows = _rows(500)
    a = FlightRecorder(tmp_path / "frame.mcap", {"seed": 0})
    b = FlightRecorder(tmp_path / "apart.mcap", {"seed": 0})
    frame = a.frame(TOPICS)
    for t, v in rows:
        frame.write(t, v)
        b.write("/sensors/sonar", t, v[:1])
        b.write("/sensors/battery", t, v[1:3])
        b.write("/control", t, v[3:])
    mem = a.arrays()  # before close: pending frame rows are included
    a.close(), b.close()
    fa, fb = read(tmp_path / "frame.mcap"), read(tmp_path / "apart.mcap")
    for topic in TOPICS:
        for name, col in fb[topic].items():
            np.testing.assert_array_equal(fa[topic][name], col)
            if name == "t_s":  # the file keeps integer nanoseconds, memory the float
                np.testing.assert_allclose(mem[topic][name], col, rtol=0, atol=1e-9)
            else:
                np.testing.assert_array_equal(mem[topic][name], col)
    assert len(fa["/control"]["t_s"]) == 500


def test_frame_with_the_wrong_number_of_values_is_refused_and_keeps_earlier_rows(tmp_path):
    rec = FlightRecorder(None, {})
    frame = rec.frame(TOPICS)
    frame.write(0.0, (1.0,) * 7)
    with pytest.raises(LogError, match="7 fields"):
        frame.write(0.005, (1.0,) * 6)
    with pytest.raises(LogError, match="not a number"):
        frame.write(0.005, (1.0,) * 5 + ("x", 1.0))
    frame.write(0.01, (2.0,) * 7)
    out = rec.arrays()
    np.testing.assert_array_equal(out["/control"]["t_s"], [0.0, 0.01])
    np.testing.assert_array_equal(out["/sensors/sonar"]["sonar_m"], [1.0, 2.0])


def test_frame_of_an_undeclared_topic_is_an_error():
    with pytest.raises(LogError, match="not declared"):
        FlightRecorder(None, {}).frame(("/sensors/sonar", "/nope"))
