"""Safety supervisor: each rule trips in a scenario built for it, none in a nominal flight."""

import math
from dataclasses import replace

import pytest

from drone.fsw.supervisor import Supervisor, SupervisorConfig
from drone.signals import Estimate, ExitStatus, SensorReadings

CAL = 400


def rd(**kw) -> SensorReadings:
    base = dict(acc_z=-9.81, pressure_pa=101325.0, battery_pct=90.0, battery_v=4.0)
    base.update(kw)
    return SensorReadings(**base)


def fly(steps, sup=None):
    """steps: iterable of (readings, estimate, armed, takeoff, x, y), x, y the estimated
    position (put into the estimate); returns the supervisor."""
    sup = sup or Supervisor()
    for r, e, armed, takeoff, x, y in steps:
        sup.step(r, replace(e, x_m=x, y_m=y), armed, takeoff)
    return sup


def nominal(n_flight=2000, r_flight=None, e_flight=None, xy=(0.0, 0.0), **ground):
    """Calibrate 400 cycles at rest, take off for 600 cycles, then fly n_flight cycles;
    `ground`: reading fields during calibration and takeoff."""
    for _ in range(CAL):
        yield rd(**ground), Estimate(), False, False, 0.0, 0.0
    for _ in range(600):  # 10 m/s^2 < 3 x 6 during takeoff
        yield rd(**{"acc_x": 10.0, **ground}), Estimate(alt_m=0.5), True, True, 0.0, 0.0
    for k in range(n_flight):
        r = r_flight(k) if r_flight else rd(acc_x=1.0, acc_y=-1.0)
        e = e_flight(k) if e_flight else Estimate(alt_m=1.1, roll_rad=0.1, pitch_rad=-0.1)
        yield r, e, True, False, xy[0], xy[1]


def test_nominal_flight_trips_no_rule():
    s = fly(nominal())
    assert s.status is None and s.land == 0.0


def test_not_level_at_takeoff_trips_when_mean_acc_z_is_off_by_more_than_0_7():
    s = fly(nominal(acc_z=-9.0))
    assert s.status is ExitStatus.NOT_LEVEL_AT_TAKEOFF
    assert fly(nominal(acc_z=-9.2)).status is None


def test_pressure_that_never_reads_non_zero_trips_at_takeoff():
    s = fly(nominal(pressure_pa=0.0, r_flight=lambda k: rd(pressure_pa=0.0)))
    assert s.status is ExitStatus.NO_PRESSURE


def test_battery_below_50_percent_at_takeoff_trips():
    s = fly(nominal(battery_pct=45.0))
    assert s.status is ExitStatus.BATTERY_LOW_AT_TAKEOFF
    # 45 % in flight is fine: only below 30 % matters then
    assert fly(nominal(r_flight=lambda k: rd(battery_pct=45.0))).status is None


def test_battery_below_30_percent_in_flight_lands_then_cuts():
    alt = [1.1]
    s = Supervisor()
    for r, e, armed, takeoff, x, y in nominal(n_flight=3000,
                                                r_flight=lambda k: rd(battery_pct=29.0)):
        if not takeoff and armed:
            # follow the landing setpoint like a perfect controller would
            e = Estimate(alt_m=alt[0])
        cut, land, land_alt = s.step(r, replace(e, x_m=x, y_m=y), armed, takeoff)
        if land:
            assert s.status is None or s.status is ExitStatus.BATTERY_LOW_LANDED
            alt[0] = max(land_alt, 0.02)
        if cut:
            break
    assert s.status is ExitStatus.BATTERY_LOW_LANDED
    assert land_alt <= s.cfg.land_floor_m


@pytest.mark.parametrize("axis", ["acc_x", "acc_y"])
def test_lateral_acceleration_over_6_after_takeoff_trips(axis):
    s = fly(nominal(r_flight=lambda k: rd(**{axis: -6.5 if k == 500 else 0.0})))
    assert s.status is ExitStatus.ACCEL_LIMIT


def test_lateral_acceleration_limit_is_three_times_higher_during_takeoff():
    assert fly(nominal()).status is None  # 10 m/s^2 during takeoff
    steps = list(nominal(n_flight=0))
    steps[CAL + 5] = (rd(acc_y=19.0),) + steps[CAL + 5][1:]
    assert fly(steps).status is ExitStatus.ACCEL_LIMIT


@pytest.mark.parametrize("xy", [(10.5, 0.0), (0.0, -10.5)])
def test_position_beyond_10_m_trips(xy):
    assert fly(nominal(xy=xy)).status is ExitStatus.POSITION_LIMIT
    assert fly(nominal(xy=(9.5, -9.5))).status is None


def test_upside_down_trips_at_once():
    s = fly(nominal(e_flight=lambda k: Estimate(alt_m=1.0, roll_rad=3.0 if k > 100 else 0.0)))
    assert s.status is ExitStatus.UPSIDE_DOWN


def test_tilt_past_60_degrees_trips_only_after_0_3_s():
    tilt = math.radians(65)
    short = fly(nominal(e_flight=lambda k: Estimate(alt_m=1.0, pitch_rad=tilt if k < 50 else 0.0)))
    assert short.status is None  # 0.25 s
    long_ = fly(nominal(e_flight=lambda k: Estimate(alt_m=1.0, pitch_rad=tilt if k < 70 else 0.0)))
    assert long_.status is ExitStatus.TILT_LIMIT


def test_first_trip_latches_even_when_the_condition_clears():
    s = fly(nominal(xy=(11.0, 0.0), n_flight=10))
    s.step(rd(), Estimate(alt_m=1.0), True, False)
    assert s.status is ExitStatus.POSITION_LIMIT


def test_disarmed_drone_on_the_ground_trips_no_flight_rule():
    s = Supervisor(SupervisorConfig())
    for _ in range(2000):
        s.step(rd(acc_x=20.0), Estimate(roll_rad=3.0, x_m=20.0), False, False)
    assert s.status is None
