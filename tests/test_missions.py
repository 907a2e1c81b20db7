"""Missions: hover and step profiles, CSV setpoints, bad input."""

import pytest

from drone.errors import ConfigError
from drone.missions import ALT_STEP_T_S, HOVER_ALT_M, make_mission
from drone.signals import SETPOINT_EXTRAS


def test_hover_calibrates_disarmed_takes_off_smoothly_holds_and_lands():
    m = make_mission("hover")
    assert m.duration_s == pytest.approx(2 + 3 + 30 + 3 + 0.5)
    sp = m.setpoint(1.0)
    assert (sp.phase, sp.armed) == ("calibrate", False)
    alts = [m.setpoint(2.0 + 0.005 * k).alt_m for k in range(601)]
    assert alts[0] == pytest.approx(0.0) and alts[-1] == pytest.approx(HOVER_ALT_M)
    assert all(b >= a for a, b in zip(alts, alts[1:]))  # monotone ramp
    assert alts[1] - alts[0] < 1e-4  # starts with zero slope
    assert m.setpoint(20.0).phase == "hover" and m.setpoint(20.0).alt_m == HOVER_ALT_M
    assert m.setpoint(36.5).phase == "land" and 0 < m.setpoint(36.5).alt_m < HOVER_ALT_M
    end = m.setpoint(m.duration_s + 1)
    assert (end.phase, end.armed) == ("idle", False)


def test_hover_duration_sets_the_hold_time():
    assert make_mission("hover", 10.0).duration_s == pytest.approx(18.5)


def test_step_mission_exposes_its_altitude_and_attitude_step_times():
    m = make_mission("step")
    t, fld, before, after = m.steps[0]
    assert (t, fld, before, after) == (ALT_STEP_T_S, "alt_m", 1.1, 1.6)
    assert m.setpoint(t - 0.01).alt_m == 1.1 and m.setpoint(t + 0.01).alt_m == 1.6
    assert m.setpoint(t + 0.01).phase == "step"
    fields = {s[1] for s in m.steps}
    assert fields == {"alt_m", "roll_rad", "pitch_rad", "yaw_rad"}
    for t, fld, before, after in m.steps:
        assert getattr(m.setpoint(t - 0.01), fld) == before
        assert getattr(m.setpoint(t + 0.01), fld) == after


def test_csv_setpoints_are_held_until_the_next_row(tmp_path):
    f = tmp_path / "path.csv"
    f.write_text("time,z,roll,pitch,yaw\n0,1.0,0,0,0\n2,1.5,0.05,0,0\n4,1.2,0,0,0.3\n")
    m = make_mission(str(f))
    t0 = 2.0 + 3.0  # after calibration and takeoff
    assert m.setpoint(t0 + 1.0).alt_m == 1.0
    sp = m.setpoint(t0 + 3.0)
    assert (sp.alt_m, sp.roll_rad, sp.armed) == (1.5, 0.05, True)
    assert m.setpoint(t0 + 4.5).yaw_rad == 0.3
    assert m.duration_s == pytest.approx(t0 + 5.0 + 3.0 + 0.5)


@pytest.mark.parametrize("text, where, what", [
    ("time,z,roll,pitch\n0,1,0,0\n", ":1", "yaw"),
    ("time,z,roll,pitch,yaw\n0,1,0,0,0\n1,high,0,0,0\n", ":3", "not a number"),
    ("time,z,roll,pitch,yaw\n0,1,0,0,0\n1,1,0,0,0\n1,1,0,0,0\n", ":4", "increasing"),
    ("time,z,roll,pitch,yaw\n", "", "no setpoint rows"),
    ("", "", "empty"),
])
def test_bad_setpoint_csv_is_a_config_error_naming_file_and_line(tmp_path, text, where, what):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        make_mission(str(f))
    assert f"{f}{where}" in str(e.value) and what in str(e.value)


def test_missing_csv_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        make_mission(str(tmp_path / "nope.csv"))


def test_unknown_mission_name_lists_the_valid_ones():
    with pytest.raises(ConfigError, match="hover, step"):
        make_mission("loop")


def test_negative_duration_is_a_config_error():
    with pytest.raises(ConfigError, match="negative"):
        make_mission("hover", -1.0)


def test_csv_rows_count_from_the_end_of_takeoff_and_duration_cuts_them(tmp_path):
    f = tmp_path / "late.csv"
    f.write_text("time,z,roll,pitch,yaw\n1.0,1.0,0,0,0\n3,1.5,0,0,0\n")
    t0 = 2.0 + 3.0
    m = make_mission(str(f))
    assert m.setpoint(t0 + 0.5).alt_m == 1.0  # first row's z held until its time
    assert m.setpoint(t0 + 3.5).alt_m == 1.5
    short = make_mission(str(f), 2.0)
    assert short.setpoint(t0 + 2.5).phase == "land"
    assert short.duration_s == pytest.approx(t0 + 2.0 + 3.0 + 0.5)


@pytest.mark.parametrize("spec", ["hover", "step", "csv"])
@pytest.mark.parametrize("chunk", [1, 7, 200, 5000])
def test_setpoint_block_equals_the_per_cycle_setpoints(spec, chunk, tmp_path):
    import numpy as np

    from drone.missions import make_mission

    if spec == "csv":
        path = tmp_path / "sp.csv"
        path.write_text("time,z,roll,pitch,yaw\n0,1.0,0,0,0\n1.5,1.4,0.05,0,0\n3,0.8,0,-0.05,0.3\n")
        spec = str(path)
    m = make_mission(spec, None)
    dt = 0.005
    n_total = int(round(m.duration_s / dt)) + 40  # runs past the end: idle
    ref, changes, prev = [], [], None
    for k in range(n_total):
        sp = m.setpoint(k * dt)
        ref.append((sp.alt_m, sp.roll_rad, sp.pitch_rad, sp.yaw_rad, float(sp.armed),
                    float(sp.phase in ("takeoff", "land")),
                    *(getattr(sp, f) for f in SETPOINT_EXTRAS)))
        if sp.phase != prev:
            prev = sp.phase
            changes.append((k, k * dt, sp.phase))
    got, got_changes = [], []
    for k0 in range(0, n_total, chunk):
        block, ch = m.setpoint_block(k0, min(chunk, n_total - k0), dt)
        got.append(block)
        got_changes += [(k0 + j, t, p) for j, t, p in ch]
    assert np.array_equal(np.concatenate(got), np.array(ref))  # bit for bit
    assert got_changes == changes
