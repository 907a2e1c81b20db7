"""Motors and battery as the real flights show them: the firmware's battery gauge, the
polarization of the Thevenin battery, the motors' voltage exponent and efficiencies, and the
fitter (drone.calibration.power) recovering known parameters from a simulated flight."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import drone
from drone.calibration import power
from drone.model import DroneModel, Plant, cycle
from drone.model.parameters import MODEL_PARAMS

FLIGHTS = Path(__file__).resolve().parents[2] / "shared" / "data" / "rolling_spider" / "flights"


@pytest.fixture(scope="module")
def model():
    return DroneModel.load()


def test_gauge_percentage_is_linear_from_3_0_to_3_8_volts_truncated():
    assert cycle.battery_gauge_pct(3.8) == 100.0 and cycle.battery_gauge_pct(4.2) == 100.0
    assert cycle.battery_gauge_pct(3.0) == 0.0 and cycle.battery_gauge_pct(2.5) == 0.0
    assert cycle.battery_gauge_pct(3.4) == 50.0
    assert cycle.battery_gauge_pct(3.4079) == 50.0  # truncated, not rounded (50.99 %)
    v = cycle.battery_gauge_v(3.7)
    assert abs(v - 3.7) <= cycle.GAUGE_LSB_V / 2 and round(v / cycle.GAUGE_LSB_V, 9) % 1 == 0


@pytest.mark.skipif(not FLIGHTS.is_dir(), reason="real flights not present")
def test_gauge_reproduces_every_voltage_percentage_pair_of_the_real_logs():
    from drone.log.rse_import import load

    n = 0
    for mat in sorted(FLIGHTS.glob("*.mat")):
        sig = load(mat).signals
        if "batteryStatus_datout" not in sig:
            continue
        v, pct = sig["batteryStatus_datout"].T
        got = np.array([cycle.battery_gauge_pct(x) for x in v])
        assert np.array_equal(got, pct), mat.name
        steps = v / cycle.GAUGE_LSB_V
        assert np.max(np.abs(steps - np.round(steps))) < 1e-3, mat.name  # whole ADC steps
        n += 1
    assert n == 6


def test_simulated_battery_reading_is_the_gauge_of_its_voltage_not_the_charge():
    r = drone.fly(duration_s=4.0, seed=2, battery_soc=0.6)
    bat = r.arrays["/sensors/battery"]
    assert np.array_equal(bat["battery_pct"],
                          [cycle.battery_gauge_pct(v) for v in bat["battery_v"]])
    pct = bat["battery_pct"]
    assert pct[0] == 100.0  # at rest at 60 % charge: above 3.8 V
    assert pct.min() < 90.0  # the sag under the motors' current, not the charge (still ~60 %)


def test_polarization_builds_with_its_time_constant_under_a_constant_current(model):
    plant = Plant(model, start="air")
    b = plant.battery
    b.rest(0.0)
    b.soc, b.capacity_ah = 0.7, 1e9  # no drain: only the RC branch moves
    current, h = 4.0, 0.005
    v0 = b.ocv()
    b.current_a = current
    instant = b.voltage_v
    assert v0 - instant == pytest.approx(current * b.r_ohm)  # the series step
    a = math.exp(-h / b.tau_p_s)
    for _ in range(round(b.tau_p_s / h)):
        b.vp_v = cycle.battery_polarization(b.vp_v, current, b.rp_ohm, a)
    assert b.vp_v == pytest.approx(current * b.rp_ohm * (1 - math.exp(-1.0)), rel=1e-3)
    assert b.voltage_v == pytest.approx(instant - b.vp_v)


def test_rotor_speed_scales_with_voltage_to_the_fitted_exponent(model):
    plant = Plant(model, start="air")
    m = plant.motors
    g = model.params.motor_voltage_exponent
    assert 0.0 < g < 1.0  # the real hovers: weaker than a DC motor straight from the battery
    ratio = m.steady_speed(250.0, 4.0) / m.steady_speed(250.0, 3.6)
    assert ratio == pytest.approx((4.0 / 3.6) ** g, rel=1e-12)
    assert m.steady_speed(250.0, 0.0) == 0.0


def test_each_motor_gives_its_efficiency_times_the_table_thrust(model):
    plant = Plant(model, start="air", ground_effect=False, drag=False)
    v = plant.battery.voltage_v
    plant.motors.settle(260.0, v)
    plant.set_commands((260.0,) * 4, True, 0.005)
    table = model.thrust_at(260.0, v)
    for i, eff in enumerate(model.motor_eff):
        assert plant.thrust_n[i] == pytest.approx(eff * table, rel=1e-3)
    assert min(model.motor_eff) < 0.95 * max(model.motor_eff)  # the airframe's mismatch


def test_fitter_recovers_known_motor_and_battery_parameters_from_a_simulated_flight():
    known = {"motor_eff_1": 0.86, "motor_eff_2": 1.02, "motor_eff_3": 0.95, "motor_eff_4": 1.05,
             "battery_r_ohm": 0.08, "battery_rp_ohm": 0.03}
    r = drone.fly(duration_s=12.0, seed=1, model_params=known)
    fitted = power.fit([r.arrays])
    for i in range(1, 5):
        assert fitted[f"model.motor_eff_{i}"][0] == pytest.approx(known[f"motor_eff_{i}"],
                                                                  rel=0.02)
    assert fitted["model.battery_r_ohm"][0] == pytest.approx(0.08, rel=0.1)
    assert "model.motor_voltage_exponent" not in fitted  # one flight, one voltage: not fitted
    assert all(isinstance(how, str) and how for _, how in fitted.values())


@pytest.fixture(scope="module")
def real_flights(tmp_path_factory):
    """The provided real flights, imported (drone log import) and read back."""
    from drone import log
    from drone.log.rse_import import import_rse

    folder = tmp_path_factory.mktemp("real")
    out = []
    for mat in sorted(FLIGHTS.glob("*.mat")):
        import_rse(mat, folder / f"{mat.stem}.mcap")
        out.append(log.read(folder / f"{mat.stem}.mcap"))
    return out


@pytest.mark.skipif(not FLIGHTS.is_dir(), reason="real flights not present")
def test_declared_defaults_are_the_fit_over_the_provided_flights(real_flights):
    fitted = power.fit(real_flights)
    assert len(fitted) == 10  # exponent, four efficiencies, lag, R, R_p, tau_p, capacity
    for key, (value, _) in fitted.items():
        name = key.split(".", 1)[1]
        assert MODEL_PARAMS.params[name].default == pytest.approx(value, rel=0.01, abs=1e-3), key


def test_fitter_recovers_the_voltage_exponent_from_hovers_at_two_charges():
    known = {"motor_voltage_exponent": 0.9}
    flights = [drone.fly(duration_s=8.0, seed=1, battery_soc=soc, model_params=known).arrays
               for soc in (1.0, 0.15)]
    volts = [power.hover_points([f])[0]["voltage_v"] for f in flights]
    assert volts[0] - volts[1] > 0.15  # two voltages apart
    fitted = power.fit(flights)
    assert fitted["model.motor_voltage_exponent"][0] == pytest.approx(0.9, abs=0.05)


@pytest.mark.skipif(not FLIGHTS.is_dir(), reason="real flights not present")
def test_default_hover_falls_inside_the_real_flights_for_the_motor_and_battery_statistics(
        real_flights):
    from drone.fidelity import hover_stats

    real = [hover_stats(f) for f in real_flights]
    sim = hover_stats(drone.fly(duration_s=20.0))  # `drone fly --duration 20`
    for key in ("motor_mean", "motor_spread_pct", "motor_lowest_pct", "battery_sag_v",
                "battery_drain_v_per_10s"):
        values = [s[key] for s in real if s[key] is not None]
        assert min(values) <= sim[key] <= max(values), (key, sim[key], min(values), max(values))


@pytest.mark.parametrize("tau", [0.03, 0.06, 0.1])
def test_motor_lag_fit_recovers_the_simulated_time_constant(tau):
    """Through the rotors' inflow turbulence (on by default), which the equation-error (ARX)
    fit used before read as lag: 0.081 s for 0.03 s, 0.124 s for 0.06 s."""
    r = drone.fly(duration_s=12.0, seed=1, model_params={"motor_tau_s": tau})
    value, how = power.fit_motor_tau([r.arrays])
    assert value == pytest.approx(tau, abs=0.01) and "output-error" in how


def test_the_equation_error_fit_would_read_the_turbulence_as_lag():
    """Why the lag fit is output error: an ARX fit of a 0.04 s lag reads over twice it once
    the rotors' inflow is turbulent (and 1.5 times what it reads without), where the
    output-error fit stays within 0.01 s."""
    from scipy.signal import butter, lfilter

    def arx(flight):  # y[k] = a y[k-1] + b u[k-1] + c, roll axis, tau = -dt / ln a
        imu, mot = flight["/sensors/imu"], flight["/motors"]
        win = power.fidelity.hover_stats(flight)["window"]
        t = np.asarray(imu["t_s"])
        sel = (t >= win["t_start_s"]) & (t <= win["t_end_s"])
        c = [np.asarray(mot[f"cmd{i}"]) for i in range(1, 5)]
        b, a = butter(2, 25.0 / 100.0)
        u = lfilter(b, a, (c[0] + c[3]) - (c[1] + c[2]))[sel]
        y = lfilter(b, a, np.gradient(np.asarray(imu["gyro_x"]), 0.005))[sel]
        x = np.column_stack([y[:-1], u[:-1], np.ones(len(u) - 1)])
        coef, *_ = np.linalg.lstsq(x, y[1:], rcond=None)
        return -0.005 / math.log(coef[0])

    kw = dict(duration_s=12.0, seed=1)
    smooth = drone.fly(model_params={"motor_tau_s": 0.04, "rotor_turbulence": 0.0}, **kw)
    rough = drone.fly(model_params={"motor_tau_s": 0.04}, **kw)
    smooth_tau, rough_tau = arx(smooth.arrays), arx(rough.arrays)  # 0.059, 0.102 s
    assert rough_tau > 2.0 * 0.04 and rough_tau > 1.5 * smooth_tau, (smooth_tau, rough_tau)
    assert power.fit_motor_tau([rough.arrays])[0] == pytest.approx(0.04, abs=0.01)
