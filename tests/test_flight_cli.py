"""`drone fly` as a user runs it: JSON summary, one-line errors, and a SIGKILLed flight whose log
`drone log recover` brings back with all but the last second."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drone.log import read

ROOT = Path(__file__).resolve().parents[1]


def drone(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "drone", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout)


def test_fly_json_last_line_has_the_summary_fields(tmp_path):
    log = tmp_path / "f.mcap"
    r = drone("fly", "--duration", "3", "--seed", "4", "--log", str(log), "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("exit_status", "sim_time_s", "wall_time_s", "hover_command_mean",
                "altitude_rms_error_m", "roll_std_rad", "pitch_std_rad", "max_tilt_rad",
                "log_path"):
        assert key in s, key
    assert s["exit_status"] == "completed"
    assert s["log_path"] == str(log) and log.stat().st_size > 0
    data = read(log)
    assert abs(data["/motors"]["t_s"][-1] - (s["sim_time_s"] - 0.005)) < 1e-6


def test_fly_json_is_strict_json_with_null_for_figures_a_failed_flight_lacks_and_exits_1():
    r = drone("fly", "--controller", "open_loop", "--no-log", "--json")
    assert r.returncode == 1, r.stderr  # the supervisor cut the motors: the flight did not complete

    def no_constants(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    s = json.loads(r.stdout.strip().splitlines()[-1], parse_constant=no_constants)
    assert s["exit_status"] != "completed" and s["altitude_rms_error_m"] is None


@pytest.mark.parametrize("args, where", [
    (("--controller", "lqr"), "--controller"),
    (("--mission", "circle"), "--mission"),
    (("--power-gain", "1.5"), "--power-gain"),
    (("--power-gain", "0"), "--power-gain"),
    (("--duration", "-1"), "--duration"),
    (("--controller-impl", "gpu"), "--controller-impl"),
])
def test_bad_fly_option_is_one_line_naming_it_and_exits_2(args, where):
    r = drone("fly", "--no-log", *args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("drone: error:") and where in lines[0], r.stderr


def test_malformed_setpoint_csv_error_names_the_file_line(tmp_path):
    bad = tmp_path / "sp.csv"
    bad.write_text("time,z,roll,pitch,yaw\n0,1.0,0,0,0\n1,high,0,0,0\n")
    r = drone("fly", "--no-log", "--mission", str(bad))
    assert r.returncode == 2
    assert str(bad) in r.stderr and ":3" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_csv_mission_flies_its_setpoints(tmp_path):
    sp = tmp_path / "sp.csv"
    sp.write_text("time,z,roll,pitch,yaw\n0,0.8,0,0,0\n4,1.3,0,0,0\n8,1.3,0,0,0\n")
    from drone.flight import fly

    r = fly(mission=str(sp), seed=5)
    tw, t = r.arrays["/truth/twist"], r.arrays["/truth/twist"]["t_s"]
    assert r.summary["exit_status"] == "completed"
    start = 2.0 + 3.0  # calibration + takeoff
    near = lambda a, b: abs(t - a) < b
    assert abs(tw["alt_m"][near(start + 3.5, 0.1)].mean() - 0.8) < 0.08
    assert abs(tw["alt_m"][near(start + 7.5, 0.1)].mean() - 1.3) < 0.08


def test_sigkilled_flight_loses_at_most_the_last_second_after_recover(tmp_path):
    log, fixed = tmp_path / "killed.mcap", tmp_path / "fixed.mcap"
    # paced at 20x real time, so the kill lands mid-flight however fast the machine is
    proc = subprocess.Popen([sys.executable, "-m", "drone", "fly", "--duration", "100000",
                             "--pace", "20", "--log", str(log), "--heartbeat"], cwd=ROOT, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    beats = []  # (sim time, monotonic time) as the flight reported them
    t_kill = None
    try:
        for line in proc.stderr:
            if line.startswith("heartbeat"):
                _, sim, mono = line.split()
                beats.append((float(sim), float(mono)))
                if t_kill is None and float(sim) >= 3.0:  # calibrated, in the air
                    t_kill = time.monotonic() + 3.0
                if t_kill is not None and time.monotonic() >= t_kill:
                    os.kill(proc.pid, signal.SIGKILL)
                    t_kill = time.monotonic()
                    break
    finally:
        proc.kill()
        proc.wait(timeout=30)
    assert t_kill is not None and len(beats) > 5
    r = drone("log", "recover", str(log), str(fixed))
    assert r.returncode == 0, r.stderr
    data = read(fixed)
    kept_until = data["/motors"]["t_s"][-1]
    # everything simulated up to one wall second before the kill must be in the log
    due = max(sim for sim, mono in beats if mono <= t_kill - 1.0)
    assert kept_until >= due - 0.005, (kept_until, due)
    assert kept_until <= beats[-1][0] + 2.0  # and nothing from after the kill is invented
    import numpy as np

    from drone.flight import fly

    # the events are flushed with the frames: every one up to the kept time is there, the same
    # as in a finished flight of the same seed (whose first seconds do not depend on --duration)
    ref = [(t, text) for t, text in fly(duration_s=0.0).events if t <= kept_until]
    ev = data["/events"]
    assert len(ref) >= 2 and list(ev["text"]) == [text for _, text in ref]
    np.testing.assert_allclose(ev["t_s"], [t for t, _ in ref], rtol=0, atol=1e-9)


def test_fly_pil_hovers_with_the_firmware_on_the_emulated_arm926_and_logs_instructions(tmp_path):
    log = tmp_path / "pil.mcap"
    r = drone("fly", "--controller-impl", "pil", "--duration", "8", "--seed", "2",
              "--log", str(log), "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["exit_status"] == "completed" and s["controller_impl"] == "pil"
    assert s["altitude_rms_error_m"] <= 0.03 and s["max_tilt_hover_rad"] <= 0.0524
    pil = read(log)["/firmware/pil"]
    n = len(read(log)["/motors"]["t_s"])
    assert len(pil["t_s"]) == n
    from firmware_gen.budget import BUDGETS  # the drone's whole RSEDU_control call's budget

    assert 0 < pil["instr_count"].min() and pil["instr_count"].max() <= BUDGETS["instructions_static"]


def test_gain_override_reaches_the_controller_and_the_log_metadata(tmp_path):
    from drone.flight import fly
    from drone.log import read_log

    log = tmp_path / "soft.mcap"
    soft = fly(duration_s=4.0, seed=3, gains={"kp_alt_n_m": 0.4, "kd_alt_n_s_m": 0.2},
               log_path=str(log))
    base = fly(duration_s=4.0, seed=3)
    md = read_log(log).metadata
    assert md["controller_gains"]["kp_alt_n_m"] == 0.4 and md["flight_config"]["gains"]
    # a softer altitude loop climbs later: the altitude traces differ after takeoff
    a, b = soft.arrays["/truth/twist"]["alt_m"], base.arrays["/truth/twist"]["alt_m"]
    assert abs(a[800] - b[800]) > 0.01


@pytest.mark.parametrize("arg, says", [("kp_alt=3", "has no such gain"),
                                       ("kp_alt_n_m=soft", "not a number"),
                                       ("kp_alt_n_m", "NAME=VALUE")])
def test_bad_gain_is_a_one_line_error_naming_it(arg, says):
    r = drone("fly", "--no-log", "--gain", arg)
    assert r.returncode == 2 and says in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("engine", ["kernel", "python"])
def test_fly_engine_flag_picks_the_loop_and_reports_it(engine):
    r = drone("fly", "--engine", engine, "--duration", "0", "--no-log", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["engine"] == engine and s["exit_status"] == "completed"


def test_fly_kernel_engine_refuses_an_implementation_it_cannot_run():
    r = drone("fly", "--engine", "kernel", "--controller-impl", "pil", "--duration", "0", "--no-log")
    assert r.returncode == 2 and "--engine" in r.stderr and len(r.stderr.strip().splitlines()) == 1
