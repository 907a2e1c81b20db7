"""Flying where you point: the square, the figure eight and waypoint CSVs in position mode,
flown on the estimate only; the summary's XY figures; a 30 s position hold; the range limit
on the estimated position."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drone.errors import ConfigError
from drone.flight import fly
from drone.missions import SQUARE_SIDE_M, make_mission
from drone.signals import MODE_POSITION, ExitStatus, SensorReadings, Setpoint
from firmware_gen import fsw_spec

G = 9.80665


def test_square_visits_the_four_corners_with_the_paths_velocity_as_feed_forward():
    m = make_mission("square")
    pts = [(sp.x_m, sp.y_m) for sp in (m.setpoint(t) for t in np.arange(0, m.duration_s, 0.05))]
    a = SQUARE_SIDE_M
    for corner in ((a, 0.0), (a, a), (0.0, a)):
        assert min(math.dist(p, corner) for p in pts) < 1e-9
    sp = m.setpoint(8.0 + 2.5)  # halfway along the first edge
    assert sp.mode_x == sp.mode_y == MODE_POSITION and sp.alt_m == 1.1
    assert sp.vx_m_s == pytest.approx(math.pi / 2 * a / 5.0, rel=0.02) and sp.vy_m_s == 0.0


def test_figure8_crosses_the_takeoff_point_and_reaches_its_ends():
    m = make_mission("figure8")
    xs = [m.setpoint(t).x_m for t in np.arange(8.0, 28.0, 0.05)]
    assert max(xs) == pytest.approx(1.0, abs=1e-3) and min(xs) == pytest.approx(-1.0, abs=1e-3)


def test_a_waypoint_csv_arrives_at_each_row_at_its_time(tmp_path):
    p = tmp_path / "wp.csv"
    p.write_text("time,x,y,z,yaw\n0,0,0,1.1,0\n4,1,0,1.1,0\n8,1,-1,1.3,0\n")
    m = make_mission(str(p))
    t0 = 2.0 + 3.0  # calibration and takeoff
    for t, x, y, z in ((4, 1, 0, 1.1), (8, 1, -1, 1.3)):
        sp = m.setpoint(t0 + t + 1e-6)
        assert (sp.x_m, sp.y_m, sp.alt_m) == pytest.approx((x, y, z), abs=1e-9)
    mid = m.setpoint(t0 + 6.0)
    assert mid.y_m == pytest.approx(-0.5, abs=0.03) and mid.alt_m == pytest.approx(1.2, abs=0.01)
    assert m.duration_s == pytest.approx(t0 + 8.0 + 1.0 + 3.0 + 0.5)


@pytest.mark.parametrize("text, where, what", [
    ("time,x,y,z,yaw\n0,0,0,1.1,0\n0,1,0,1.1,0\n", ":3", "not after"),
    ("time,x,y,z,yaw\n0,30,0,1.1,0\n", ":2", "'x' is 30 m, outside [-20, 20] m"),
    ("time,x,y,z,yaw\n0,a,0,1.1,0\n", ":2", "'x' is not a number"),
])
def test_bad_waypoints_are_config_errors_naming_the_line(tmp_path, text, where, what):
    p = tmp_path / "wp.csv"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        make_mission(str(p))
    assert f"wp.csv{where}" in str(e.value) and what in str(e.value)


@pytest.mark.parametrize("controller", ["pid"])
def test_the_square_is_flown_within_15_cm_rms_on_the_estimate_only(controller):
    s = fly(mission="square", controller=controller, seed=0).summary
    assert s["exit_status"] == "completed" and s["fsw_runs_in"] == "c"
    assert s["xy_tracking_rms_m"] <= 0.15
    assert s["xy_final_drift_m"] < 0.15 and s["xy_estimate_error_max_m"] < 0.15
    assert s["max_drift_m"] > SQUARE_SIDE_M  # it went round


@pytest.mark.parametrize("controller", ["pid", "rse"])
def test_the_30_s_hover_holds_the_takeoff_point_within_20_cm(controller):
    r = fly(mission="hover", controller=controller, seed=0)  # 30 s hover in position mode
    tw = r.arrays["/truth/twist"]
    t = tw["t_s"]
    hold = (t >= 2.0 + 3.0 + 3.0) & (t < 2.0 + 3.0 + 30.0)  # after 3 s to settle the takeoff
    drift = np.hypot(tw["x_m"] - tw["x_m"][0], tw["y_m"] - tw["y_m"][0])[hold]
    assert drift.max() <= 0.2
    assert r.summary["xy_tracking_max_m"] == pytest.approx(drift.max())
    assert r.summary["xy_estimate_error_max_m"] < 0.15  # logged on /estimate, compared


def test_the_range_limit_trips_on_the_estimated_position():
    """A drone hovering still whose optical flow reports 2 m/s forward: nothing moves, no
    truth exists here, only the estimate runs past 10 m, and that cuts the motors."""
    def readings(flow_vx, k):
        return SensorReadings(acc_z=-G, sonar_m=1.0 + 1e-4 * (k % 2),
                              pressure_pa=101325.0 - 12.01725, battery_v=4.0,
                              battery_pct=90.0, flow_vx_m_s=flow_vx, flow_vy_m_s=0.0,
                              flow_valid=1.0)

    def run(flow_vx):
        fsw = fsw_spec.default_fsw()
        fsw.reset()
        for k in range(400):
            fsw.step(readings(0.0, k), Setpoint(phase="calibrate"))
        fsw.estimator.alt = 1.0  # as if it had climbed
        for k in range(int(8.0 / 0.005)):
            fsw.step(readings(flow_vx, k), Setpoint(alt_m=1.0, armed=True, phase="hover"))
            if fsw.status is not None:
                return fsw, k * 0.005
        return fsw, None

    fsw, t_cut = run(2.0)
    assert fsw.status is ExitStatus.POSITION_LIMIT
    assert t_cut == pytest.approx(10.0 / 2.0, abs=0.2) and fsw.estimate.x_m > 10.0
    still, _ = run(0.0)
    assert still.status is None


def test_waypoints_with_a_speed_take_their_distance_over_that_speed(tmp_path):
    p = tmp_path / "sp.csv"
    p.write_text("x,y,z,yaw,speed\n1,0,1.1,0,0.5\n1,1,1.1,0,0.25\n")
    m = make_mission(str(p))
    t0 = 2.0 + 3.0
    assert m.setpoint(t0 + 1.0).x_m == pytest.approx(0.5, abs=0.02)  # 1 m at 0.5 m/s: 2 s
    sp = m.setpoint(t0 + 2.0 + 4.0 + 1e-6)  # then 1 m at 0.25 m/s: 4 s
    assert (sp.x_m, sp.y_m) == pytest.approx((1.0, 1.0), abs=1e-9)
    p.write_text("x,y,z,yaw,speed\n1,0,1.1,0,0\n")
    with pytest.raises(ConfigError, match="sp.csv:2.*speed 0 m/s"):
        make_mission(str(p))


def test_the_example_waypoint_file_flies_within_15_cm_rms():
    from pathlib import Path

    p = Path(__file__).resolve().parent.parent / "examples" / "waypoints.csv"
    s = fly(mission=str(p), seed=0).summary
    assert s["exit_status"] == "completed" and s["xy_tracking_rms_m"] <= 0.15


@pytest.mark.parametrize("text, what", [
    ("time,x,y,z,yaw\n0,0,0,1.1,0\n1,5,0,1.1,0\n", "peaks at 7.85 m/s, over the envelope's 5"),
    ("time,z,roll,pitch,yaw,mode_x,x_m\n0,1.1,0,0,0,0,25\n", "'x_m' is 25 m, outside"),
    ("time,z,roll,pitch,yaw,mode_x\n0,1.1,0,0,0,3\n", "'mode_x' is 3, outside the flight "
     "envelope [0, 2]"),
])
def test_references_outside_the_envelope_the_firmware_is_declared_for_are_refused(tmp_path,
                                                                                  text, what):
    from firmware_gen.fsw_spec import COMMAND_RANGES
    from drone.missions import EXTRA_ENVELOPE

    assert all(COMMAND_RANGES[f"cmd_{f}"] == (lo, hi) for f, (lo, hi, _) in EXTRA_ENVELOPE.items())
    p = tmp_path / "m.csv"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        make_mission(str(p))
    assert "m.csv:2" in str(e.value) or "m.csv:3" in str(e.value)
    assert what in str(e.value)
