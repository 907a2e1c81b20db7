"""The sensor effects the real flights show, modelled from the rotor state: rotor-synchronous
vibration through the IMU's low-pass and 200 Hz sampling, sonar pings (missed pings, late echoes,
no-echo bursts), the gyro bias drift; their fit from logs (drone.calibration.sensors); and the
default hover against the real flights' statistics."""

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

import drone
from drone import fidelity
from drone.calibration import sensors as calib
from drone.model import cycle
from drone.sensors import SENSOR_PARAMS, Sensors
from drone.signals import ExitStatus, Truth

P = SENSOR_PARAMS.defaults()
DT = 0.005  # the flight software's cycle, s
_HERE = Path(__file__).resolve()
FLIGHTS = next((p for p in (_HERE.parents[2] / "shared" / "data" / "rolling_spider" / "flights",
                            _HERE.parents[3] / "shared" / "data" / "rolling_spider" / "flights")
                if p.is_dir()), None)
needs_flights = pytest.mark.skipif(FLIGHTS is None, reason="the real flights are not there")


def consts(**kw):
    """cycle.measure's constants of Sensors with these parameters, every propeller's axial
    phase 0."""
    c = list(Sensors(np.random.default_rng(0), **kw)._c)
    for i in range(4):
        c[cycle.S_PH_C1 + i], c[cycle.S_PH_S1 + i] = 1.0, 0.0
    return c


def vibration(w, angle, c, rotors=(0, 1, 2, 3)):
    """cycle.rotor_vibration with these rotors at speed w (rad/s), hinge angle `angle`."""
    T = [0.0] * len(cycle.TRUTH)
    for i in rotors:
        T[cycle.T_W1 + i] = w * (1 if i % 2 == 0 else -1)
        T[cycle.T_A1 + i] = angle
    v = [0.0] * 6
    cycle.rotor_vibration(T, c, v)
    return v


def amplitude(w, c, axis, rotors=(0, 1, 2, 3)):
    """Peak reading of one axis over a turn of the rotors."""
    return max(abs(vibration(w, a, c, rotors)[axis]) for a in np.linspace(0.0, 2 * math.pi, 721))


def test_vibration_is_zero_with_the_motors_stopped_and_off_for_ideal_sensors():
    assert vibration(0.0, 1.0, consts()) == [0.0] * 6
    ideal = Sensors(np.random.default_rng(0), noise=False)._c
    assert vibration(1900.0, 1.0, ideal) == [0.0] * 6


def test_vibration_grows_with_rotor_speed_squared_on_the_accelerometer_and_speed_on_the_gyro():
    c = consts(imu_dlpf_hz=260.0)  # the DLPF's gain taken out below
    f_c = 2 * math.pi * 260.0
    h = lambda w: 1.0 / math.sqrt(1.0 + (w / f_c) ** 2)  # noqa: E731  first-order |H|
    for axis, power, k in ((2, 2, P.vib_acc_z), (0, 2, P.vib_acc_x), (1, 2, P.vib_acc_y),
                           (3, 1, P.vib_gyro_x), (4, 1, P.vib_gyro_y), (5, 1, P.vib_gyro_z)):
        for rotor in range(4):
            a1 = amplitude(1000.0, c, axis, (rotor,))
            a2 = amplitude(2000.0, c, axis, (rotor,))
            assert a2 / a1 == pytest.approx(2 ** power * h(2000.0) / h(1000.0), rel=1e-3)
            assert a1 == pytest.approx(k * 1000.0 ** power * h(1000.0), rel=1e-3)  # k w^p |H|


def test_in_plane_vibration_turns_with_the_rotor_and_the_axial_one_keeps_each_propellers_phase():
    c = consts()
    w = 1000.0
    x = w / (2 * math.pi * P.imu_dlpf_hz)
    for a in (0.0, 0.7, 2.0):  # Re(H e^{ja}), Im(H e^{ja}) of the first-order H
        re = (math.cos(a) + x * math.sin(a)) / (1 + x * x)
        im = (math.sin(a) - x * math.cos(a)) / (1 + x * x)
        v = vibration(w, a, c, (0,))
        assert v[0] == pytest.approx(P.vib_acc_x * w * w * re, rel=1e-9, abs=1e-15)
        assert v[1] == pytest.approx(-P.vib_acc_y * w * w * im, rel=1e-9, abs=1e-15)
        assert v[2] == pytest.approx(P.vib_acc_z * w * w * re, rel=1e-9, abs=1e-15)  # phase 0
    c[cycle.S_PH_C1], c[cycle.S_PH_S1] = 0.0, 1.0  # a propeller whose axial phase is 90 deg
    re90 = (math.cos(0.7 + math.pi / 2) + x * math.sin(0.7 + math.pi / 2)) / (1 + x * x)
    assert vibration(w, 0.7, c, (0,))[2] == pytest.approx(P.vib_acc_z * w * w * re90, rel=1e-9)
    drawn = Sensors(np.random.default_rng(1)).vib_phase
    assert len(set(drawn)) == 4 and Sensors(np.random.default_rng(2)).vib_phase != drawn


def test_the_low_pass_delays_and_attenuates_as_a_first_order_filter():
    c = consts()
    w = 2 * math.pi * 300.0
    x = w / (2 * math.pi * P.imu_dlpf_hz)
    # at hinge angle 0 the filtered cosine is Re(H) = 1 / (1 + x^2) of its amplitude
    assert vibration(w, 0.0, c)[2] == pytest.approx(4 * P.vib_acc_z * w * w / (1 + x * x))
    assert amplitude(w, c, 2) == pytest.approx(4 * P.vib_acc_z * w * w / math.sqrt(1 + x * x),
                                               rel=1e-4)


@pytest.mark.parametrize("rotor_hz, folded_hz", [(290.0, 90.0), (330.0, 70.0), (180.0, 20.0)])
def test_the_200_hz_sampling_folds_the_rotor_line_where_aliasing_puts_it(rotor_hz, folded_hz):
    c = consts()
    w = 2 * math.pi * rotor_hz
    t = np.arange(4096) * DT
    z = [vibration(w, w * tk, c)[2] for tk in t]  # rotors turning at w, read every 5 ms
    _, peak = fidelity.band_share(np.array(z), DT, segment=1024)
    assert peak == pytest.approx(folded_hz, abs=200.0 / 1024)


def sonar_series(n=4000, **kw):
    s = Sensors(np.random.default_rng(5), **kw)
    return np.array([s.measure(Truth(t_s=k * DT, sonar_range_m=1.0, battery_v=4.0)).sonar_m
                     for k in range(n)])


def test_sonar_pings_at_its_rate_and_holds_the_reading_in_between():
    so = sonar_series(sonar_miss_prob=0.0, sonar_echo_prob=0.0, sonar_burst_prob=0.0)
    changes = np.flatnonzero(np.diff(so) != 0.0)
    assert set(np.diff(changes).tolist()) == {round(1.0 / (P.sonar_ping_hz * DT))}


def test_missed_pings_hold_the_last_reading_at_the_declared_rate():
    so = sonar_series(n=8000, sonar_miss_prob=0.3, sonar_echo_prob=0.0, sonar_burst_prob=0.0)
    per = round(1.0 / (P.sonar_ping_hz * DT))
    pings = len(so) // per
    changes = np.flatnonzero(np.diff(so) != 0.0)
    missed = int(np.sum(np.rint(np.diff(changes) / per) - 1))
    assert missed / pings == pytest.approx(0.3, abs=0.05)


def test_late_echoes_read_between_the_range_and_the_maximum_for_one_ping():
    so = sonar_series(sonar_miss_prob=0.0, sonar_echo_prob=0.05, sonar_burst_prob=0.0)
    late = so > 1.0 + 0.3
    assert 0 < late.mean() < 0.12
    assert so[late].max() <= P.sonar_max_m
    per = round(1.0 / (P.sonar_ping_hz * DT))
    assert max(b - a for a, b in fidelity._runs(late)) <= 2 * per  # one ping (or two in a row)


def test_no_echo_bursts_read_zero_for_runs_of_pings():
    so = sonar_series(n=8000, sonar_miss_prob=0.0, sonar_echo_prob=0.0, sonar_burst_prob=0.02,
                      sonar_burst_stay=0.75)
    per = round(1.0 / (P.sonar_ping_hz * DT))
    runs = [(b - a) / per for a, b in fidelity._runs(so == 0.0)]
    assert len(runs) >= 3
    assert np.mean(runs) == pytest.approx(1 / (1 - 0.75), rel=0.5)  # mean burst: 4 pings


def test_sonar_faults_grow_with_range_as_declared():
    """Late echoes at 2 m come 2 ** fault_k times as often as at 1 m (k = 2: 4x)."""
    def echoes(r):
        s = Sensors(np.random.default_rng(9), sonar_miss_prob=0.0, sonar_echo_prob=0.02,
                    sonar_burst_prob=0.0, sonar_fault_range_exp=2.0)
        so = np.array([s.measure(Truth(t_s=k * DT, sonar_range_m=r, battery_v=4.0)).sonar_m
                       for k in range(40000)])  # 5000 pings
        return np.sum(so > r + 0.3) / 8 / 5000  # a reading holds for the ping (8 samples)

    near, far = echoes(1.0), echoes(2.0)
    assert near == pytest.approx(0.02 * (4.0 - 1.3) / 3.0, rel=0.3)  # the echo lands past 1.3 m
    assert far / near == pytest.approx(4.0 * (4.0 - 2.3) / 2.0 / ((4.0 - 1.3) / 3.0), rel=0.3)


def test_fault_range_exponent_is_recovered_from_faults_at_known_altitudes():
    rng = np.random.default_rng(4)
    alt = rng.uniform(0.5, 2.0, 200000)  # pings
    for k in (0.0, 3.0):
        hits = alt[rng.random(len(alt)) < 0.001 * alt ** k]
        got, rates = calib.fault_range_exponent(alt, [list(hits), []])
        assert got == pytest.approx(k, abs=0.5) and rates[0] == pytest.approx(0.001, rel=0.3)
    assert calib.fault_range_exponent(alt, [[], []]) == (0.0, None)


def test_gyro_bias_drift_starts_at_zero_settles_to_its_std_and_forgets_over_tau():
    c = consts(gyro_drift=0.01, gyro_drift_tau_s=5.0)
    rng = np.random.default_rng(2)
    runs = np.zeros((4000, 41))  # 4000 power-ups, t = 0..40 s in 1 s steps
    n = [0.0] * len(cycle.NOISE)
    for r in range(len(runs)):
        st = [0.0] * len(cycle.SENS_STATE)
        for t in range(1, 41):
            n[cycle.N_DRIFT_Z] = rng.standard_normal()
            cycle.gyro_drift(float(t), n, c, st)
            runs[r, t] = st[cycle.ST_DRIFT_Z]
    std = runs.std(axis=0)
    assert std[0] == 0.0
    assert std[5] == pytest.approx(0.01 * math.sqrt(1 - math.exp(-2.0)), rel=0.06)
    assert std[40] == pytest.approx(0.01, rel=0.06)
    corr = np.corrcoef(runs[:, 30], runs[:, 35])[0, 1]
    assert corr == pytest.approx(math.exp(-1.0), abs=0.05)  # 5 s apart: e^-1


def test_noise_row_layout_is_declared_once():
    from drone.kernel import layout

    assert layout.NOISE_COLS == len(cycle.NOISE)
    assert Sensors(np.random.default_rng(0)).noise_rows(3).shape == (3, len(cycle.NOISE))
    rows = Sensors(np.random.default_rng(0)).noise_rows(2000)
    for i, name in enumerate(cycle.NOISE):
        uniform = name in cycle.NOISE_UNIFORM
        assert (rows[:, i].min() >= 0.0) == uniform, name


def test_rest_noise_comes_from_rows_without_motion():
    rec = np.genfromtxt(calib.REST_CSV, delimiter=",", names=True)
    runs = calib.quiet_runs(rec)
    assert sum(b - a for a, b in runs) > 500
    for a, b in runs:  # every block inside is still; the recording's moving rows are not taken
        assert rec["gyro_x_radps"][a:b].std() < 2 * calib.QUIET_GYRO_X
    assert P.gyro_noise_x < 0.0015  # quiet rows: about one LSB (the old windows gave 0.0044)


@pytest.fixture(scope="module")
def hover():
    return drone.fly(duration_s=20.0, seed=0)


def test_fitter_recovers_a_known_vibration_from_a_simulated_log():
    k = 2.0 * P.vib_acc_z
    r = drone.fly(duration_s=12.0, seed=3, sensor_options={"vib_acc_z": k})
    got = calib.fit([r.arrays])
    assert got["sensors.vib_acc_z"][0] == pytest.approx(k, rel=0.25)
    assert got["sensors.vib_acc_x"][0] == pytest.approx(P.vib_acc_x, rel=0.25)
    assert got["sensors.sonar_ping_hz"][0] == pytest.approx(P.sonar_ping_hz)
    assert got["sensors.sonar_miss_prob"][0] == pytest.approx(P.sonar_miss_prob, abs=0.05)
    assert all(isinstance(how, str) and how for _, how in got.values())


@pytest.fixture(scope="module")
def real_stats():
    from drone.log import read
    from drone.log.rse_import import import_rse

    mats = sorted(FLIGHTS.glob("*.mat"))
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for m in mats:
            path = Path(tmp) / (m.stem + ".mcap")
            import_rse(m, path)
            out.append(read(path))
    return out


@needs_flights
def test_declared_defaults_are_the_fit_over_the_provided_flights(real_stats):
    got = calib.fit(real_stats)
    for key, (value, how) in got.items():
        name = key.split(".", 1)[1]
        assert P[name] == pytest.approx(value, rel=0.01, abs=1e-12), (key, how)


def _in_real_range(sim, real, key, index=None):
    pick = (lambda s: s[key]) if index is None else (lambda s: s[key][index])
    vals = [pick(s) for s in real if s[key] is not None]
    assert min(vals) <= pick(sim) <= max(vals), (key, index, pick(sim), min(vals), max(vals))


@needs_flights
def test_default_hover_falls_inside_the_real_flights_range(hover, real_stats):
    sim = fidelity.hover_stats(hover)
    real = [fidelity.hover_stats(f) for f in real_stats]
    for i in range(3):
        _in_real_range(sim, real, "acc_std_m_s2", i)
    for i in range(3):
        _in_real_range(sim, real, "gyro_std_rad_s", i)
    for i in range(4):
        _in_real_range(sim, real, "motor_std", i)
    for key in ("sonar_std_m", "motor_mean", "motor_spread_pct", "motor_lowest_pct",
                "battery_sag_v", "battery_drain_v_per_10s", "roll_std_rad", "pitch_std_rad",
                "acc_z_share_60_100hz"):
        _in_real_range(sim, real, key)


@needs_flights
def test_without_the_rotors_inflow_turbulence_the_hover_is_quieter_than_every_real_flight(
        real_stats):
    """What brings the default hover's attitude into the real range: with smooth inflow
    (model.rotor_turbulence = 0) the roll, pitch and gyro x move less than in every real
    flight (roll std ~0.0022 rad against 0.0048-0.043), however the motors lag; with the
    fitted turbulence (the default, `hover`'s) they fall inside."""
    real = [fidelity.hover_stats(f) for f in real_stats]
    smooth = fidelity.hover_stats(drone.fly(duration_s=20.0, seed=0,
                                            model_params={"rotor_turbulence": 0.0}))
    for key, index in (("roll_std_rad", None), ("pitch_std_rad", None), ("gyro_std_rad_s", 0)):
        pick = (lambda s: s[key]) if index is None else (lambda s: s[key][index])
        assert pick(smooth) < min(pick(s) for s in real if s[key] is not None), key


def _roll_acceleration_residual(**model_params):
    from drone.calibration import turbulence

    r = drone.fly(duration_s=20.0, seed=3, controller="rse", model_params=model_params)
    return turbulence.residual(r.arrays)


def test_turbulence_residual_grows_with_the_thrust_fluctuation_and_its_tau_shifts_it_down():
    """The fitter's measure (drone.calibration.turbulence.residual): the angular acceleration
    the motor commands do not explain is small without turbulence, proportional to sigma with
    it, and a longer correlation time puts more of it below 2 Hz."""
    r0 = _roll_acceleration_residual(rotor_turbulence=0.0)
    r1 = _roll_acceleration_residual(rotor_turbulence=0.01, rotor_turbulence_tau_s=0.01)
    r2 = _roll_acceleration_residual(rotor_turbulence=0.02, rotor_turbulence_tau_s=0.01)
    slow = _roll_acceleration_residual(rotor_turbulence=0.01, rotor_turbulence_tau_s=0.15)
    for k in range(2):
        assert r0["std"][k] < 0.3 * r1["std"][k]
        assert r2["std"][k] / r1["std"][k] == pytest.approx(2.0, rel=0.15)
    assert np.mean(slow["low_share"]) > np.mean(r1["low_share"]) + 0.08  # 0.28 against 0.12


def test_turbulence_fitter_recovers_a_known_turbulence_from_a_simulated_log():
    from drone.calibration import turbulence

    flights = [drone.fly(duration_s=20.0, seed=s, controller="rse",
                         model_params={"rotor_turbulence": 0.015,
                                       "rotor_turbulence_tau_s": 0.1}).arrays for s in (4, 5)]
    got = turbulence.fit(flights)
    assert got["model.rotor_turbulence"][0] == pytest.approx(0.015, rel=0.2)
    assert 0.05 <= got["model.rotor_turbulence_tau_s"][0] <= 0.2
    assert all(isinstance(how, str) and how for _, how in got.values())


@needs_flights
def test_declared_turbulence_is_the_fit_over_the_provided_flights(real_stats):
    from drone.calibration import turbulence
    from drone.model.parameters import MODEL_PARAMS

    for key, (value, how) in turbulence.fit(real_stats).items():
        name = key.split(".", 1)[1]
        assert MODEL_PARAMS.params[name].default == pytest.approx(value, rel=0.02), (key, how)


def _yaw_rate_ripple_share(model_params=None, **kw):
    """Share of the true yaw rate's variance at 25-45 Hz in a noise-free hover (no sensor
    noise, smooth inflow)."""
    r = drone.fly(duration_s=6.0, seed=0, sensor_noise=False,
                  model_params={"rotor_turbulence": 0.0, **(model_params or {})}, **kw)
    tw = r.arrays["/truth/twist"]
    hover = (tw["t_s"] > 7.0) & (tw["t_s"] < 11.0)
    share, peak = fidelity.band_share(tw["r_rad_s"][hover], DT, (25.0, 45.0))
    return share, peak


def test_the_33_hz_yaw_rate_ripple_is_the_yaw_damping_against_the_spin_up_torque(hover):
    """Not a sensor effect: at a short motor lag (0.03 s), without any sensor noise or inflow
    turbulence, the true yaw rate rings at ~34 Hz, and without the yaw rate feedback
    (kd_yaw = 0) it does not. Above the motors' corner the yaw torque of a command change is
    the propellers' spin-up reaction I_p dw/dt (I_p / tau_m = 5.3e-6 N m s at 0.03 s against
    the drag torque's 2 k w = 4.3e-7 at hover: ~12x), so the yaw D gain, designed on the drag
    torque, has ~12x its loop gain there; with the loop's delay it is a lightly damped mode at
    ~34 Hz. It is a mode of a flight with nothing else in it: in the default hover (the fitted
    lag, sensor noise, turbulent inflow) 25-45 Hz holds under 5 % of the gyro z's and the true
    yaw rate's variance, as in every real flight (0-3 %)."""
    log = hover.arrays
    for topic, field in (("/sensors/imu", "gyro_z"), ("/truth/twist", "r_rad_s")):
        t = log[topic]["t_s"]
        share, _ = fidelity.band_share(log[topic][field][(t > 8.0) & (t < 20.0)], DT,
                                       (25.0, 45.0))
        assert share < 0.05, (topic, share)
    fast = {"motor_tau_s": 0.03}
    share, peak = _yaw_rate_ripple_share(model_params=fast)
    assert share > 0.5 and 30.0 < peak < 38.0
    share0, _ = _yaw_rate_ripple_share(model_params=fast, gains={"kd_yaw_nm_s_rad": 0.0})
    assert share0 < 0.3
