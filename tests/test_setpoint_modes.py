"""One setpoint with a mode per axis (position / velocity / attitude for x and y, position /
velocity for z, yaw angle / rate), from a CSV mission through the flight software (kernel and
Python alike) to the log."""

from __future__ import annotations

import numpy as np
import pytest

from drone.errors import ConfigError
from drone.flight import fly
from drone.missions import make_mission
from drone.signals import MODE_ATTITUDE, MODE_POSITION, MODE_VELOCITY, SETPOINT_EXTRAS


def mission(tmp_path, header: str, rows) -> str:
    p = tmp_path / "modes.csv"
    p.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return str(p)


def after(r, t0_s: float):
    tw = r.arrays["/truth/twist"]
    return tw, tw["t_s"] >= t0_s


T_ROWS = 2.0 + 3.0  # calibration + takeoff: CSV row times count from here, s


def test_position_mode_flies_to_a_point_from_the_takeoff_point(tmp_path):
    m = mission(tmp_path, "time,z,roll,pitch,yaw,mode_x,x_m,mode_y,y_m",
                [(0, 1.1, 0, 0, 0, 2, 0, 2, 0), (1, 1.1, 0, 0, 0, 0, 1.0, 0, -0.5),
                 (12, 1.1, 0, 0, 0, 0, 1.0, 0, -0.5)])
    r = fly(mission=m, seed=1)
    assert r.summary["exit_status"] == "completed"
    tw, late = after(r, T_ROWS + 9.0)
    x0, y0 = tw["x_m"][0], tw["y_m"][0]
    assert np.abs(tw["x_m"][late] - x0 - 1.0).max() < 0.25
    assert np.abs(tw["y_m"][late] - y0 + 0.5).max() < 0.25
    modes = r.arrays["/setpoint/modes"]
    assert set(np.unique(modes["mode_x"])) == {MODE_POSITION, MODE_ATTITUDE}
    assert modes["x_m"].max() == 1.0


def test_velocity_modes_and_yaw_rate(tmp_path):
    m = mission(tmp_path, "time,z,roll,pitch,yaw,mode_y,vy_m_s,mode_z,vz_up_m_s,mode_yaw,"
                "yaw_rate_rad_s",
                [(0, 1.1, 0, 0, 0, 1, 0.3, 0, 0, 0, 0), (1, 1.1, 0, 0, 0, 1, 0.3, 1, 0.2, 1, 0.5),
                 (3, 1.1, 0, 0, 0, 1, 0.0, 0, 0, 1, 0.0), (4, 1.1, 0, 0, 0, 1, 0.0, 0, 0, 1, 0.0)])
    r = fly(mission=m, seed=2)
    assert r.summary["exit_status"] == "completed"
    tw = r.arrays["/truth/twist"]
    t = tw["t_s"]
    climb = (t > T_ROWS + 1.5) & (t < T_ROWS + 3.0)
    assert np.mean(-tw["vz_m_s"][climb]) == pytest.approx(0.2, abs=0.05)  # (vz is down)
    assert np.mean(tw["r_rad_s"][climb]) == pytest.approx(0.5, abs=0.1)
    sliding = (t > T_ROWS + 0.5) & (t < T_ROWS + 3.0)  # heading turns: the speed, not y
    speed = np.hypot(tw["vx_m_s"][sliding], tw["vy_m_s"][sliding])
    assert np.mean(speed) == pytest.approx(0.3, abs=0.1)


def test_modes_fly_the_same_in_the_kernel_the_python_loop_and_as_sil(tmp_path):
    from test_kernel import assert_same_flight

    m = mission(tmp_path, "time,z,roll,pitch,yaw,mode_x,x_m,mode_yaw,yaw_rate_rad_s,mode_z,"
                "vz_up_m_s", [(0, 1.1, 0, 0, 0, 0, 0.5, 1, 0.3, 1, 0.1), (1.5, 1.1, 0, 0, 0, 0,
                                                                         0.5, 0, 0, 0, 0)])
    for impl in ("float", "sil"):
        kw = dict(mission=m, seed=3, duration_s=2.0, controller_impl=impl)
        k = fly(**kw)
        assert k.summary["fsw_runs_in"] == "c"
        assert_same_flight(fly(engine="python", **kw), k)


def test_a_battery_landing_overrides_the_modes(tmp_path):
    m = mission(tmp_path, "time,z,roll,pitch,yaw,mode_x,vx_m_s,mode_z,vz_up_m_s",
                [(0, 1.1, 0, 0, 0, 1, 0.0, 1, 0.0), (30, 1.1, 0, 0, 0, 1, 0.0, 1, 0.0)])
    r = fly(mission=m, seed=1, battery_soc=0.55, model_params={"battery_capacity_ah": 0.01})
    assert r.summary["exit_status"] == "battery_low_landed"
    modes = r.arrays["/setpoint/modes"]
    assert modes["mode_x"][-1] == MODE_ATTITUDE and modes["mode_z"][-1] == MODE_POSITION
    assert MODE_VELOCITY in set(modes["mode_z"])


def test_csv_modes_are_checked(tmp_path):
    with pytest.raises(ConfigError, match="unknown column.*mode_q.*" + SETPOINT_EXTRAS[0]):
        make_mission(mission(tmp_path, "time,z,roll,pitch,yaw,mode_q", [(0, 1, 0, 0, 0, 1)]))
    with pytest.raises(ConfigError, match=":2: column 'x_m' is not a number"):
        make_mission(mission(tmp_path, "time,z,roll,pitch,yaw,x_m", [(0, 1, 0, 0, 0, "far")]))
    sp = make_mission(mission(tmp_path, "time,z,roll,pitch,yaw,mode_x,x_m",
                              [(0, 1, 0, 0, 0, 0, 2.5)])).setpoint(T_ROWS + 0.5)
    assert (sp.mode_x, sp.x_m, sp.mode_y, sp.mode_z) == (MODE_POSITION, 2.5, MODE_ATTITUDE,
                                                         MODE_POSITION)
