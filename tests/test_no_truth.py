"""The flight software is given no ground truth: its inputs are the sensor readings and the
setpoint; the supervisor's range limit reads the estimator's position (flow velocity turned by
the estimated yaw, integrated)."""

from __future__ import annotations

import inspect
import math

import pytest

from drone.fsw.estimator import Estimator, EstimatorConfig
from drone.fsw.flight_software import FlightSoftware
from drone.signals import SETPOINT_EXTRAS, SensorReadings
from firmware_gen import fsw_spec

G = 9.80665


P0_PA = 101325.0


def hovering(flow_vx=0.0, flow_vy=0.0, alt_m=1.0, k=0):
    """Readings of a level drone at `alt_m` with fresh optical flow (no biases; the sonar
    jitters by 0.1 mm from cycle `k` to the next, as a live one does)."""
    return SensorReadings(acc_z=-G, sonar_m=alt_m + 1e-4 * (k % 2),
                          pressure_pa=P0_PA - EstimatorConfig().pressure_gradient_pa_m * alt_m,
                          battery_v=4.0,
                          battery_pct=90.0, flow_vx_m_s=flow_vx, flow_vy_m_s=flow_vy,
                          flow_valid=1.0)


def flown(yaw_rad: float, seconds: float, **flow) -> Estimator:
    e = Estimator(EstimatorConfig())
    for _ in range(e.cfg.cal_cycles):
        e.step(hovering(alt_m=0.0))
    e.yaw, e.alt = yaw_rad, 1.0  # as if it had turned and climbed
    for k in range(int(seconds / e.cfg.dt_s)):
        e.step(hovering(k=k, **flow))
    return e


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, -math.pi / 2, 3.0, -2.5])
def test_position_is_the_flow_velocity_turned_by_the_yaw_and_integrated(yaw):
    est = flown(yaw, 4.0, flow_vx=0.5).estimate  # 0.5 m/s forward for 4 s: 2 m along yaw
    assert est.vel_valid
    assert est.x_m == pytest.approx(2.0 * math.cos(yaw), abs=0.08)
    assert est.y_m == pytest.approx(2.0 * math.sin(yaw), abs=0.08)
    side = flown(yaw, 4.0, flow_vy=0.5).estimate  # to the right: yaw + 90 degrees
    assert side.x_m == pytest.approx(-2.0 * math.sin(yaw), abs=0.08)
    assert side.y_m == pytest.approx(2.0 * math.cos(yaw), abs=0.08)


def test_the_position_starts_at_the_takeoff_point():
    e = Estimator(EstimatorConfig())
    for _ in range(e.cfg.cal_cycles):
        e.step(hovering(flow_vx=1.0, alt_m=0.0))  # whatever flows during calibration is not travel
    assert e.estimate.x_m == 0.0 and e.estimate.y_m == 0.0


def test_the_flight_softwares_inputs_hold_no_truth():
    assert list(inspect.signature(FlightSoftware.step).parameters) == ["self", "readings",
                                                                       "setpoint"]
    graph = fsw_spec.trace_fsw(fsw_spec.default_fsw())
    names = {nm for nm, _ in graph.inputs}
    assert names == (set(SensorReadings.__slots__)
                     | {"alt_sp_m", "roll_sp_rad", "pitch_sp_rad", "yaw_sp_rad", "armed",
                        "takeoff"} | {f"cmd_{f}" for f in SETPOINT_EXTRAS})
    assert not names & {"x_m", "y_m", "alt_m", "truth"}
