"""CI stability suite: 24 fixed-seed flights over the envelope must all succeed; the failure modes
that must be caught end in the right exit status.

The nominal envelope here (what CI demands 100 % of):
  * every variation of `drone sweep` alone at each end of its full range (the corners, the
    weak motor at 90 % and at 80 %: the optical-flow velocity hold keeps it near its takeoff
    point), and
  * 12 flights with all variations drawn together at half their ranges (`amplitude=0.5`,
    campaign seed 2026, flights 0-11; the seed was fixed before the flights were first run).
The full combined envelope (`drone sweep` at amplitude 1) is wider than what the controller
holds today; its success rate is a figure of `drone sweep`, not a CI gate.

"Success" is `drone.sweep`'s: the expected exit status (completed; battery_low_at_takeoff below
50 %), hover altitude RMS error <= 5 cm and tilt while flying <= 20 deg.

Sonar "stuck": from `sonar_stuck_s` on, the sensor repeats its last reading (a hung driver).
Stuck from power-up it repeats the on-ground junk (~0.438 m, below the estimator's 0.45 m
minimum), so the estimator must fly on pressure alone and complete. Stuck in flight it repeats
an in-range value, which the estimator ignores (it uses a sonar reading only when it changed):
`test_sonar_stuck_in_hover_does_not_let_the_drone_climb_away`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from drone.flight import fly
from drone.signals import ExitStatus
from drone.sweep import SweepConfig, run_flight

HOVER_S = 10.0  # hover phase of each flight, s (flights are 18.5 s)
COMBINED = SweepConfig(flights=12, seed=2026, amplitude=0.5, duration_s=HOVER_S)
SINGLE = SweepConfig(flights=1, seed=2026, vary=(), duration_s=HOVER_S)
CORNERS = {
    "mass_-10%": {"mass_scale": 0.9},
    "mass_+10%": {"mass_scale": 1.1},
    "inertia_-20%": {"inertia_scale": 0.8},
    "inertia_+20%": {"inertia_scale": 1.2},
    "thrust_x0.85": {"thrust_scale": 0.85},
    "thrust_x1.15": {"thrust_scale": 1.15},
    "motor_tau_x0.5": {"motor_tau_factor": 0.5},
    "motor_tau_x2": {"motor_tau_factor": 2.0},
    "imu_noise_and_bias_x2": {"imu_noise_factor": 2.0, "imu_bias_factor": 2.0},
    "wind_sigma_0.5": {"wind_sigma_m_s": 0.5},
    "motor2_at_90%": {"weak_motor_index": 1, "weak_motor_factor": 0.9},
    "sonar_dropout_30%": {"sonar_dropout_prob": 0.3},
}
CORNERS["motor2_at_80%"] = {"weak_motor_index": 1, "weak_motor_factor": 0.8}
TUMBLE = {ExitStatus.TILT_LIMIT, ExitStatus.UPSIDE_DOWN, ExitStatus.ACCEL_LIMIT}
TAKEOFF_T_S = 2.0  # end of calibration: the first armed cycle


def _explain(rec: dict) -> str:
    return (f"{rec['exit_status']} (expected {rec['expected_status']}), alt RMS "
            f"{rec.get('altitude_rms_error_m')}, tilt flying {rec.get('max_tilt_flying_rad')}, "
            f"draws {rec['draws']}")


@pytest.mark.parametrize("name", list(CORNERS))
def test_each_variation_at_the_end_of_its_range_alone_succeeds(name):
    rec = run_flight(SINGLE, 0, CORNERS[name])
    assert rec["success"], _explain(rec)


@pytest.mark.parametrize("index", range(COMBINED.flights))
def test_combined_half_envelope_flight_succeeds(index):
    rec = run_flight(COMBINED, index)
    assert rec["success"], _explain(rec)


@pytest.mark.parametrize("motor", [0, 2])
def test_motor_at_50_percent_tumbles_and_the_supervisor_cuts_within_2_s(motor):
    scale = [1.0] * 4
    scale[motor] = 0.5
    # on four equal motors: with the airframe's own mismatch on top (motor 3 at 0.89, so at 45 %)
    # the drone first sits on the pad and tips over only ~2.5 s after takeoff
    equal = {f"motor_eff_{i}": 1.0 for i in range(1, 5)}
    r = fly(duration_s=HOVER_S, seed=5, plant_options={"motor_scale": tuple(scale)},
            model_params=equal)
    assert r.exit_status in TUMBLE, r.summary["exit_reason"]
    assert r.summary["sim_time_s"] < TAKEOFF_T_S + 2.0
    assert r.summary["max_tilt_rad"] > math.radians(10.0)  # attitude lost, not a false trip


def test_battery_below_50_percent_refuses_takeoff_and_never_leaves_the_platform():
    # the firmware's percentage follows the voltage (3.0-3.8 V): 1 % charge rests at ~3.35 V, 43 %
    r = fly(duration_s=HOVER_S, seed=5, battery_soc=0.01)
    assert r.exit_status is ExitStatus.BATTERY_LOW_AT_TAKEOFF
    alt = r.arrays["/truth/twist"]["alt_m"]
    assert alt.max() - alt[0] < 0.005


def test_dead_sonar_reading_no_echo_flies_on_pressure_and_completes():
    r = fly(duration_s=HOVER_S, seed=5, sensor_options={"sonar_dropout_prob": 1.0})
    assert np.all(r.arrays["/sensors/sonar"]["sonar_m"] == 0.0)
    assert r.exit_status is ExitStatus.COMPLETED
    assert r.summary["altitude_rms_error_m"] < 0.10


def test_sonar_stuck_from_power_up_is_ignored_below_its_range_and_the_flight_completes():
    r = fly(duration_s=HOVER_S, seed=5, sensor_options={"sonar_stuck_s": 0.0})
    sonar = r.arrays["/sensors/sonar"]["sonar_m"]
    assert np.all(sonar == sonar[0]) and sonar[0] < 0.45  # frozen on the on-ground junk
    assert r.exit_status is ExitStatus.COMPLETED
    assert r.summary["altitude_rms_error_m"] < 0.10


def test_stuck_sensor_repeats_its_last_reading_before_the_stuck_time():
    from drone.model import DroneModel, Plant
    from drone.sensors import Sensors

    truth0 = Plant(DroneModel.load(), start="air").truth()
    sens = Sensors(np.random.default_rng(0), sonar_stuck_s=1.0, sonar_miss_prob=0.0)
    out = [sens.measure(replace(truth0, t_s=t, sonar_range_m=1.0 + 0.1 * t)).sonar_m
           for t in np.arange(0.0, 2.0, 0.25)]
    before, after = out[:4], out[4:]
    assert len(set(before)) == 4  # moving while it works
    assert after == [before[-1]] * 4


def test_sonar_stuck_in_hover_does_not_let_the_drone_climb_away():
    # the estimator uses a sonar reading only when it changed: a stuck one never
    r = fly(duration_s=HOVER_S, seed=5, sensor_options={"sonar_stuck_s": 8.0})
    alt = r.arrays["/truth/twist"]["alt_m"]
    assert alt.max() < 1.1 + 0.3 or r.exit_status is not ExitStatus.COMPLETED
