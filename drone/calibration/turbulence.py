"""Fitter: the rotors' inflow turbulence, from the angular acceleration the motors do not explain.

A hovering drone's roll and pitch accelerations are the motors' torques over the inertia plus
whatever else pushes it: the turbulence of the air each rotor draws in (indoors, much of it the
drone's own recirculating wake) changes that rotor's thrust by a percent or so, independently
of the others. The motor commands are in the log, so the part they explain can be taken out:

    dp/dt = sum_i k_i T_i(t) + c + r(t)                                  (rad/s^2)

p the gyro's roll (or pitch) rate low-passed at LOWPASS_HZ (above it the rotors' vibration),
T_i each motor's thrust from its command through the thrust table, the battery's voltage and
the model's first-order lag (`motor_tau_s`), k_i and c a least-squares fit per flight and axis
(so neither the arms nor the inertia nor the efficiencies need be known), r the residual,
high-passed at HIGHPASS_HZ (the attitude estimate's slow drift is not the airframe's). Over the
longest airborne stretch of a flight (all motors > 100, the estimate above 0.45 m, EDGE_S cut
at each end; at least MIN_S left) this gives the residual's std per axis and the share of its
variance below LOW_BAND_HZ.

On the provided real flights r is 0.79-4.0 rad/s^2 (roll) and 0.84-3.95 (pitch); on the
simulator without turbulence 0.18-0.32 (what the fit's form misses: the lag's exact shape, the
propellers' reaction torque). The closed loop makes the residual a biased measure of the
disturbance (the controller's commands answer it, and the fit gives part of it to the k_i), so
the fit is not inverted analytically but against the simulator itself: hovers flown by the
controller of the real flights (`rse`) at REF_SIGMA and each correlation time of TAU_GRID_S,
analysed the same way, give the residual per unit sigma and the low-band share per tau
(`reference`, computed once per process). The residual grows linearly with sigma (0.005 /
0.01 / 0.02 give 1.42 / 2.78 / 5.62 rad/s^2 on roll at tau 0.05 s, `rse`, seed 3), and its
low-band share with tau (the reference's 0.11 / 0.12 / 0.19 / 0.23 at 0.01 / 0.02 / 0.05 /
0.1 s; 0.20 at 0.2 s, so the grid's top is kept to the monotone part).

  * model.rotor_turbulence_tau_s: the tau whose share is the flights' median share (log-linear
    between grid points, clamped to the grid);
  * model.rotor_turbulence: per flight the RMS over roll and pitch of
    REF_SIGMA sqrt((r^2 - r0^2) / (r_ref^2 - r0^2)) at that tau (r0: the simulator's residual
    without turbulence), the median over the flights.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from drone.errors import DroneError, LogError

PREFIX = "model."
LOWPASS_HZ = 12.0  # Hz: the gyro and thrusts are low-passed here (above: rotor vibration)
HIGHPASS_HZ = 0.3  # Hz: the residual is high-passed here (the estimate's slow drift)
LOW_BAND_HZ = 2.0  # Hz: the residual's share below this gives the correlation time
MOTOR_MIN = 100.0  # firmware units: airborne when all four commands are above (drone.fidelity)
ALT_MIN_M = 0.45  # m: and the estimate's altitude above this (the sonar's minimum range)
EDGE_S = 1.0  # s: cut at each end of the airborne stretch (spin-up, landing)
MIN_S = 3.0  # s: a flight needs this much airborne data to enter the fit
AXES = ("gyro_x", "gyro_y")  # roll, pitch (FRD); yaw has no fast torque lever to fit
REF_SIGMA = 0.01  # the reference hovers' relative thrust std
TAU_GRID_S = (0.01, 0.02, 0.05, 0.1, 0.2)  # s: the reference hovers' correlation times
REF_CONTROLLER = "rse"  # the controller of the real RSE flights (drone twin's default)
REF_DURATION_S = 25.0  # s of each reference flight
REF_SEEDS = (0, 1)  # the reference hovers are averaged over these seeds


def _signal():
    try:
        from scipy import signal
    except ImportError:
        raise DroneError("drone.calibration.turbulence", "the turbulence fit needs SciPy",
                         "pip install 'drone[mat]'") from None
    return signal


def _model():
    from drone.model import DroneModel

    return DroneModel.load()


def residual(flight, model=None) -> dict | None:
    """The unexplained angular acceleration of one flight's longest airborne stretch:
    {"seconds": its length, "std": [roll, pitch] rad/s^2, "low_share": [roll, pitch]}, or None
    when the flight has less than MIN_S of it (or no motors, IMU or estimate)."""
    from drone.calibration.power import table_thrust

    sig = _signal()
    model = model or _model()
    need = {"/motors": [f"cmd{i}" for i in range(1, 5)], "/estimate": ["alt_m"],
            "/sensors/imu": list(AXES)}
    for topic, fields in need.items():
        cols = flight.get(topic)
        if cols is None or len(cols.get("t_s", ())) < 2:
            return None
        missing = [f for f in fields if f not in cols]
        if missing:
            raise LogError(getattr(flight, "name", "flight"), f"{topic} lacks "
                           f"{', '.join(missing)}", "import the flight with drone log import")
    m = flight["/motors"]
    t = np.asarray(m["t_s"], dtype=np.float64)
    dt = float(np.median(np.diff(t)))
    cmd = np.column_stack([np.asarray(m[f"cmd{i}"], dtype=np.float64) for i in range(1, 5)])
    est = flight["/estimate"]
    alt = np.interp(t, est["t_s"], est["alt_m"])
    bat = flight.get("/sensors/battery")
    volts = (np.interp(t, bat["t_s"], bat["battery_v"])
             if bat is not None and len(bat.get("t_s", ())) else
             np.full(len(t), model.params.table_voltage_v))
    air = np.flatnonzero(np.all(cmd > MOTOR_MIN, axis=1) & (alt > ALT_MIN_M))
    if len(air) == 0:
        return None
    runs = np.split(air, np.flatnonzero(np.diff(air) > 1) + 1)
    run = max(runs, key=len)
    edge = int(round(EDGE_S / dt))
    sl = slice(run[0] + edge, run[-1] + 1 - edge)
    if (sl.stop - sl.start) * dt < MIN_S:
        return None
    exponent = model.params.motor_voltage_exponent
    thrust = np.array([[table_thrust(model, c, v, exponent) for c in row]
                       for row, v in zip(cmd[sl], volts[sl])])
    a = dt / (model.params.motor_tau_s + dt)  # the motors' first-order lag, sampled
    thrust = sig.lfilter([a], [1.0, a - 1.0], thrust - thrust[0], axis=0) + thrust[0]
    b, aa = sig.butter(2, LOWPASS_HZ * 2.0 * dt)
    bh, ah = sig.butter(2, HIGHPASS_HZ * 2.0 * dt, "high")
    thrust = sig.filtfilt(b, aa, thrust, axis=0)
    x = np.column_stack([thrust, np.ones(len(thrust))])
    imu = flight["/sensors/imu"]
    stds, shares = [], []
    for axis in AXES:
        rate = sig.filtfilt(b, aa, np.interp(t, imu["t_s"], imu[axis])[sl])
        acc = np.gradient(rate, dt)
        coef, *_ = np.linalg.lstsq(x, acc, rcond=None)
        r = sig.filtfilt(bh, ah, acc - x @ coef)
        f = np.fft.rfftfreq(len(r), dt)
        power = np.abs(np.fft.rfft(r)) ** 2
        stds.append(float(r.std()))
        shares.append(float(power[f < LOW_BAND_HZ].sum() / power.sum()))
    return {"seconds": (sl.stop - sl.start) * dt, "std": stds, "low_share": shares}


def _simulated(sigma: float, tau_s: float, seed: int) -> dict:
    import drone

    r = drone.fly(duration_s=REF_DURATION_S, seed=seed, controller=REF_CONTROLLER,
                  model_params={"rotor_turbulence": sigma, "rotor_turbulence_tau_s": tau_s})
    res = residual(r.arrays)
    if res is None:
        raise DroneError("drone.calibration.turbulence", "a reference hover did not stay "
                         "airborne", "check the model (drone fly --controller rse)")
    return res


@functools.lru_cache(maxsize=None)
def reference() -> dict:
    """The simulator's residual, analysed as the real flights are (the mean over REF_SEEDS):
    {"floor": [roll, pitch] without turbulence, "tau_s": TAU_GRID_S, "std": per tau [roll,
    pitch] at REF_SIGMA, "low_share": per tau the mean share over both axes}."""
    def mean(runs, key):
        return np.mean([r[key] for r in runs], axis=0)

    floor = mean([_simulated(0.0, TAU_GRID_S[0], s) for s in REF_SEEDS], "std")
    std, share = [], []
    for tau in TAU_GRID_S:
        runs = [_simulated(REF_SIGMA, tau, s) for s in REF_SEEDS]
        std.append(mean(runs, "std").tolist())
        share.append(float(np.mean(mean(runs, "low_share"))))
    return {"floor": floor.tolist(), "tau_s": TAU_GRID_S, "std": std, "low_share": share}


def _tau_for_share(ref: dict, share: float) -> float:
    """The correlation time whose reference low-band share is `share`: log-linear between the
    grid's points, clamped to the grid (the share rises with tau)."""
    s = np.maximum.accumulate(np.asarray(ref["low_share"]))
    return float(np.exp(np.interp(share, s, np.log(ref["tau_s"]))))


def _at_tau(ref: dict, tau_s: float) -> np.ndarray:
    """The reference residual per axis at REF_SIGMA, log-linear in tau between grid points."""
    logt = np.log(ref["tau_s"])
    std = np.asarray(ref["std"])
    return np.array([np.interp(math.log(tau_s), logt, std[:, k]) for k in range(std.shape[1])])


def flight_sigma(res: dict, ref: dict, tau_s: float) -> float:
    """One flight's relative thrust std: the RMS over its axes of the turbulence that gives
    the simulator its residual."""
    r_ref, r0 = _at_tau(ref, tau_s), np.asarray(ref["floor"])
    r = np.asarray(res["std"])
    ratio = np.maximum(r ** 2 - r0 ** 2, 0.0) / (r_ref ** 2 - r0 ** 2)
    return float(REF_SIGMA * math.sqrt(ratio.mean()))


def fit(flights: list) -> dict[str, tuple[float, str]]:
    """model.rotor_turbulence and model.rotor_turbulence_tau_s fitted to imported real flights
    (the module docstring); {} when no flight has MIN_S of airborne data."""
    if not flights:
        raise LogError("turbulence.fit", "no flights given", "pass drone.log.read(path) results")
    model = _model()
    res = [r for r in (residual(f, model) for f in flights) if r is not None]
    if not res:
        return {}
    ref = reference()
    share = float(np.median([np.mean(r["low_share"]) for r in res]))
    tau = _tau_for_share(ref, share)
    sig = [flight_sigma(r, ref, tau) for r in res]
    roll = ", ".join(f"{r['std'][0]:.2f}" for r in res)
    pitch = ", ".join(f"{r['std'][1]:.2f}" for r in res)
    n = len(res)
    how_tau = (f"residual angular acceleration's share below {LOW_BAND_HZ:g} Hz, median "
               f"{share:.2f} over {n} flight(s), against the simulator's ({REF_CONTROLLER}'s "
               f"hovers, drone.calibration.turbulence)")
    how_sig = (f"residual angular acceleration roll {roll}, pitch {pitch} rad/s^2 in {n} "
               f"flight(s), against the simulator's at {REF_SIGMA:g} (floor "
               f"{ref['floor'][0]:.2f}, {ref['floor'][1]:.2f}): per flight "
               f"{min(sig):.4f}-{max(sig):.4f}, the median")
    return {PREFIX + "rotor_turbulence": (round(float(np.median(sig)), 5), how_sig),
            PREFIX + "rotor_turbulence_tau_s": (round(tau, 4), how_tau)}
