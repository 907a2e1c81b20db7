"""Live references (RSE's reference-value protocol) on 127.0.0.1 only: a scripted TCP server
steps the altitude and the yaw of a live flight; the client's parsing and bounds; `drone
reference-server`; `drone fly --view` without a display."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from drone.cli import main
from drone.errors import ConfigError
from drone.flight import fly
from drone.reference import (Reference, ReferenceClient, ReferenceServer, parse,
                             split_address)

LOOPBACK = "127.0.0.1"


def listener():
    s = socket.socket()
    s.bind((LOOPBACK, 0))
    s.listen(1)
    s.settimeout(10.0)
    return s, s.getsockname()[1]


def test_messages_are_rses_integers_angles_10000_plus_1000_rad_altitude_in_cm_ned():
    r = parse("1 9950 10050 10200 -140")
    assert r == Reference(1, -0.05, 0.05, 0.2, 1.4)
    assert Reference(1, -0.05, 0.05, 0.2, 1.4).encode() == b"1 9950 10050 10200 -140\n"
    assert parse("1 10000 10000 10000 -500", previous=r).alt_m == 1.4  # above 4 m: kept
    for bad in ("1 2 3 4", "1 a 3 4 5", ""):
        with pytest.raises(ValueError):
            parse(bad)


def test_split_address():
    assert split_address("127.0.0.1:4000") == ("127.0.0.1", 4000)
    assert split_address("localhost") == ("localhost", 12345)
    with pytest.raises(ConfigError, match="--reference"):
        split_address("127.0.0.1:x")


def test_the_client_reads_rse_style_and_newline_messages_and_skips_junk():
    s, port = listener()
    c = ReferenceClient(LOOPBACK, port, timeout_s=5.0)
    conn, _ = s.accept()
    conn.sendall(b"1 10000 10000 10300 -120")  # RSE's server: one message, no newline
    got = []
    for _ in range(200):  # bounded wait for the bytes to arrive
        got += c.poll()
        if got:
            break
        time.sleep(0.005)
    assert got == [Reference(1, 0.0, 0.0, 0.3, 1.2)]
    conn.sendall(b"garbage here\n" + b"9" * 500 + b"\n1 10000 10000 10000 -110\n")
    got = []
    for _ in range(200):
        got += c.poll()
        if got:
            break
        time.sleep(0.005)
    assert got[-1].alt_m == 1.1 and c.rejected >= 2
    conn.close()
    for _ in range(200):
        c.poll()
        if c.closed:
            break
        time.sleep(0.005)
    assert c.closed
    c.close()
    s.close()


def test_no_server_is_a_config_error_naming_the_option():
    s, port = listener()
    s.close()  # nothing listens there now
    with pytest.raises(ConfigError) as e:
        fly(mission="hover", duration_s=1.0, reference=f"{LOOPBACK}:{port}")
    assert "reference" in str(e.value) and "drone reference-server" in str(e.value)


def test_a_scripted_server_steps_the_altitude_and_yaw_of_a_live_flight():
    s, port = listener()
    sent, hovering = {}, threading.Event()

    def script():
        conn, _ = s.accept()
        with conn:
            conn.sendall(Reference(1, 0.0, 0.0, 0.0, 1.1).encode())
            if hovering.wait(30.0):  # the flight says when it is 1 s into its hover
                conn.sendall(Reference(1, 0.0, 0.0, 0.4, 1.4).encode())
                sent["step"] = True
            time.sleep(3.0)

    def progress(t_s, total_s):  # once per simulated second
        if t_s >= 6.0:
            hovering.set()

    th = threading.Thread(target=script, daemon=True)
    th.start()
    r = fly(mission="hover", duration_s=5.0, pace=4.0, seed=0, progress=progress,
            reference=f"{LOOPBACK}:{port}")
    th.join(10.0)
    s.close()
    assert sent.get("step") and r.summary["exit_status"] == "completed"
    sp, tw = r.arrays["/setpoint"], r.arrays["/truth/twist"]
    hover = (sp["t_s"] >= 5.0) & (sp["t_s"] < 10.0)
    alts, yaws = set(np.round(sp["alt_m"][hover], 6)), set(np.round(sp["yaw_rad"][hover], 6))
    assert alts == {1.1, 1.4} and yaws == {0.0, 0.4}
    t_step = sp["t_s"][hover][np.argmax(sp["alt_m"][hover] > 1.2)]
    assert 6.0 <= t_step < 10.0  # while hovering, after the flight told the server
    assert tw["alt_m"][-1] < 0.1  # landed at the mission's end
    after = (tw["t_s"] > t_step + 1.5) & (tw["t_s"] < 10.0)
    if after.any():
        assert np.abs(tw["alt_m"][after] - 1.4).min() < 0.1
    assert any("reference: alt 1.40 m, yaw 0.400 rad" in text for _, text in r.events)
    modes = r.arrays["/setpoint/modes"]
    assert set(np.unique(modes["mode_x"][hover])) == {0.0}  # no attitude given: hold position


def test_run_0_lands(tmp_path):
    s, port = listener()

    def script():
        conn, _ = s.accept()
        with conn:
            conn.sendall(Reference(0, 0.0, 0.0, 0.0, 1.1).encode())
            time.sleep(2.0)

    th = threading.Thread(target=script, daemon=True)
    th.start()
    log = tmp_path / "live.mcap"
    r = fly(mission="hover", duration_s=3.0, pace=8.0, reference=f"{LOOPBACK}:{port}",
            log_path=log)
    th.join(10.0)
    s.close()
    sp = r.arrays["/setpoint"]
    hover = (sp["t_s"] >= 5.0) & (sp["t_s"] < 8.0)
    assert sp["alt_m"][hover].min() == 0.0
    assert any("run 0" in text for _, text in r.events)
    from drone.log import read_log

    assert any("run 0" in text for text in read_log(log).topics["/events"]["text"])


def test_the_reference_server_sends_rses_keyboard_steps():
    server = ReferenceServer(LOOPBACK, 0)
    port = server.address[1]
    c = ReferenceClient(LOOPBACK, port)
    assert server.accept(5.0)
    refs = [server.key(k) for k in "iljwdx"]  # x: not a key, nothing sent
    assert refs[-1] == refs[-2] == Reference(1, -0.05, 0.05, 0.0, 1.3)
    assert [r.alt_m for r in refs[:2]] == [pytest.approx(1.3)] * 2
    for _ in range(8):
        server.key("y")
    assert server.ref.alt_m == 2.7  # RSE's server limit
    got = []
    for _ in range(200):
        got += c.poll()
        if len(got) >= 13:
            break
        time.sleep(0.005)
    assert got[0].alt_m == pytest.approx(1.3) and got[-1].alt_m == 2.7
    c.close()
    server.close()


def test_drone_reference_server_command_serves_keys_from_stdin():
    s, port = listener()
    s.close()
    proc = subprocess.Popen([sys.executable, "-m", "drone", "reference-server", "--port",
                             str(port), "--wait", "10"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        c = None
        for _ in range(200):  # bounded: until the server listens
            try:
                c = ReferenceClient(LOOPBACK, port, timeout_s=1.0)
                break
            except ConfigError:
                time.sleep(0.05)
        assert c is not None
        proc.stdin.write(b"ik")
        proc.stdin.close()  # the input ends: the server sends run 0
        got = []
        for _ in range(400):
            got += c.poll()
            if got and got[-1].run == 0:
                break
            time.sleep(0.01)
        assert [round(r.alt_m, 2) for r in got] == [1.1, 1.3, 1.1, 1.1]
        assert got[-1].run == 0
        c.close()
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()


def test_drone_reference_server_gives_up_when_no_drone_connects(capsys):
    assert main(["reference-server", "--port", "0", "--wait", "0.2"]) == 2
    assert "no drone connected within 0.2 s" in capsys.readouterr().err


def test_fly_view_without_a_display_says_so_in_one_line(monkeypatch, tmp_path, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    log = tmp_path / "v.mcap"
    assert main(["fly", "--view", "--duration", "1", "--log", str(log)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("drone: error: --view: no display")
    assert not log.exists()


def test_fly_view_opens_the_passive_viewer_on_the_plant_and_syncs_it_while_paced(monkeypatch):
    """Where a display exists (here faked, with a stand-in for MuJoCo's viewer)."""
    import mujoco.viewer

    calls = {"open": [], "sync": 0}

    class FakeViewer:
        def is_running(self):
            return True

        def sync(self):
            calls["sync"] += 1

    def launch_passive(model, data):
        calls["open"].append((type(model).__name__, type(data).__name__))
        return FakeViewer()

    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch_passive)
    assert main(["fly", "--view", "--duration", "0", "--pace", "100", "--no-log"]) == 0
    assert calls["open"] == [("MjModel", "MjData")]  # once, on the flight's own model
    assert calls["sync"] > 100  # every paced chunk (50 ms of flight)
