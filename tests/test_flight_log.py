"""The log of a real flight: every value the flight recorded reads back equal, the `mcap`
library alone decodes every message, the metadata reproduces the flight, the replay verifies."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drone.flight import fly
from drone.log import read, read_log

RERUN = str(Path(sys.executable).parent / "rerun")


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    path = tmp_path_factory.mktemp("flight") / "hover.mcap"
    result = fly(controller="pid", mission="hover", duration_s=3.0, seed=9, log_path=str(path))
    return path, result


def test_every_topic_of_a_real_flight_reads_back_equal(flown):
    path, result = flown
    back = read(path)
    for topic, cols in result.arrays.items():
        assert topic in back, topic
        for name, col in cols.items():
            if name == "t_s":  # log time is integer nanoseconds
                np.testing.assert_allclose(back[topic][name], col, rtol=0, atol=1e-9)
            elif col.dtype.kind in "fiu":
                np.testing.assert_array_equal(back[topic][name], col, err_msg=f"{topic}.{name}")
            else:
                assert list(back[topic][name]) == list(col), f"{topic}.{name}"
    assert len(back["/motors"]["t_s"]) == round(result.summary["sim_time_s"] / 0.005)


def test_metadata_holds_what_reproduces_the_flight_and_the_model_is_attached(flown):
    path, result = flown
    log = read_log(path)
    md = log.metadata
    for key in ("model_hash", "model_params", "controller_gains", "controller", "mission", "seed",
                "package_version", "git_revision", "flight_config"):
        assert key in md, key
    assert md["seed"] == 9 and md["controller"] == "pid"
    names = {name for name, _, _ in log.attachments}
    assert {"rolling_spider.xml", "scene.xml", "assets/frame.stl"} <= names
    again = fly(**{k: v for k, v in md["flight_config"].items()
                   if k in ("controller", "mission", "duration_s", "seed", "power_gain")})
    np.testing.assert_array_equal(again.arrays["/truth/twist"]["alt_m"],
                                  result.arrays["/truth/twist"]["alt_m"])


def test_mcap_library_decodes_every_message_of_a_real_flight(flown):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    path, result = flown
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert decoded is not None
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    for topic, cols in result.arrays.items():
        assert counts.get(topic, 0) == len(cols["t_s"]), topic


def test_replay_of_a_real_flight_passes_rerun_rrd_verify(flown, tmp_path):
    from drone.replay import replay

    path, _ = flown
    res = replay(path, tmp_path / "hover.rrd")
    env = dict(os.environ, RERUN_TELEMETRY_ENABLED="false")
    out = subprocess.run([RERUN, "rrd", "verify", str(res.rrd_path)], capture_output=True,
                         text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert res.parts >= 6 and res.spinners == 4


def test_plot_of_a_real_flight_writes_a_png(flown, tmp_path):
    from drone.plot import plot

    path, _ = flown
    out = plot(path, tmp_path / "hover.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
