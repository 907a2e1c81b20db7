"""Closed-loop flights: the thesis's three results, the altitude step, determinism, the loop's
checks. Every flight here runs the whole stack: MuJoCo plant, noisy sensors, estimator (the only
thing the controller sees), controller, mixer, supervisor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drone.flight import FlightConfig, fly
from drone.signals import ExitStatus

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def pid_hover():
    return fly(controller="pid", mission="hover", duration_s=30.0, seed=1)


def test_open_loop_leaves_the_platform_then_tilts_past_30_deg_or_trips_within_5_s():
    r = fly(controller="open_loop", mission="hover", duration_s=10.0, seed=1)
    tw = r.arrays["/truth/twist"]
    t, alt = tw["t_s"], tw["alt_m"]
    t_takeoff = 2.0
    rest = alt[t < t_takeoff][-1]
    left = np.flatnonzero((t > t_takeoff) & (alt > rest + 0.02))
    assert len(left), "open loop never left the platform"
    tilt = np.arccos(np.cos(tw["roll_rad"]) * np.cos(tw["pitch_rad"]))
    over = np.flatnonzero(tilt > 30 * DEG)
    tripped = r.exit_status is not ExitStatus.COMPLETED
    t_fail = t[over[0]] if len(over) else (r.summary["sim_time_s"] if tripped else math.inf)
    assert t[left[0]] < t_fail <= t_takeoff + 5.0


def test_p_control_fails_to_hold_a_stable_hover_within_20_s():
    r = fly(controller="p", mission="hover", duration_s=20.0, seed=1)
    tw = r.arrays["/truth/twist"]
    t = tw["t_s"]
    tilt = np.arccos(np.cos(tw["roll_rad"]) * np.cos(tw["pitch_rad"]))
    stopped = r.exit_status is not ExitStatus.COMPLETED and r.summary["sim_time_s"] <= 2.0 + 3.0 + 20.0
    # or a growing oscillation: the tilt envelope of the last seconds exceeds the first's
    after = t > 3.0
    grows = tilt[after][-400:].max() > 3 * max(tilt[after][:400].max(), 1e-3)
    assert stopped or grows


def test_pid_hovers_30_s_at_1_1_m_on_the_estimator_alone(pid_hover):
    s = pid_hover.summary
    assert s["exit_status"] == "completed", s["exit_reason"]
    assert s["hover_window_s"] >= 25.0
    assert s["altitude_rms_error_m"] <= 0.03
    assert s["max_tilt_hover_rad"] <= 3 * DEG
    assert 0.0 < s["roll_std_rad"] < 3 * DEG and 0.0 < s["pitch_std_rad"] < 3 * DEG


def test_pid_hover_mean_command_is_the_models_hover_command(pid_hover):
    from drone.model import DroneModel

    m = DroneModel.load()
    # a full battery is above the table's voltage, so hovering takes a little less command
    assert 0.8 * m.hover_command < pid_hover.summary["hover_command_mean"] < 1.02 * m.hover_command


def test_pid_altitude_step_1_1_to_1_6_m_meets_overshoot_and_settling():
    """The design with ideal sensors and smooth inflow (as a Simulink step test): overshoot
    <= 15 %, 2 % settling <= 3 s (2.62 s). With the real drone's noise (the default) the 2 %
    band, 1 cm, is the noise floor: the true altitude's hover std is 0.3 cm and the estimate
    wanders +-0.5 cm off it, so the 2 % settling is wherever the last 1 cm excursion falls
    (1.8-3.6 s over seeds 0-5); there the overshoot still holds and the 5 % band settles
    within 3 s (0.9-1.1 s)."""
    from drone.metrics import stepinfo

    s = fly(controller="pid", mission="step", seed=2, sensor_noise=False,
            model_params={"rotor_turbulence": 0.0}).summary
    assert s["exit_status"] == "completed", s["exit_reason"]
    assert s["step_overshoot_pct"] <= 15.0
    assert s["step_settling_time_s"] <= 3.0
    assert 0.0 < s["step_rise_time_s"] < s["step_settling_time_s"] or s["step_overshoot_pct"] == 0
    r = fly(controller="pid", mission="step", seed=2)
    assert r.summary["exit_status"] == "completed" and r.summary["step_overshoot_pct"] <= 15.0
    tw = r.arrays["/truth/twist"]
    within = tw["t_s"] < 15.0  # the step to 1.6 m at 10 s, back down at 15 s
    info = stepinfo(tw["t_s"][within], tw["alt_m"][within], 10.0, 1.1, 1.6, 0.05)
    assert info["settling_time_s"] <= 3.0, info


def test_same_seed_gives_an_identical_flight_and_another_seed_other_noise():
    a = fly(controller="pid", mission="hover", duration_s=2.0, seed=7)
    b = fly(controller="pid", mission="hover", duration_s=2.0, seed=7)
    c = fly(controller="pid", mission="hover", duration_s=2.0, seed=8)
    for topic in ("/sensors/imu", "/truth/twist", "/motors"):
        for name, col in a.arrays[topic].items():
            np.testing.assert_array_equal(col, b.arrays[topic][name], err_msg=f"{topic}.{name}")
    assert not np.array_equal(a.arrays["/sensors/imu"]["acc_x"], c.arrays["/sensors/imu"]["acc_x"])


def test_control_period_not_a_whole_multiple_of_the_physics_step_is_a_value_error():
    with pytest.raises(ValueError, match="whole multiple"):
        FlightConfig(physics_dt_s=0.0015, control_dt_s=0.005).validate()
    FlightConfig(physics_dt_s=0.0025, control_dt_s=0.005).validate()


def test_other_physics_rate_still_hovers():
    r = fly(controller="pid", mission="hover", duration_s=6.0, physics_dt_s=0.0005, seed=3)
    assert r.summary["exit_status"] == "completed"
    assert r.summary["altitude_rms_error_m"] < 0.05
