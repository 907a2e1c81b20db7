"""The motors' and battery's parameters fitted to real flights (system identification).

    from drone.calibration import power
    fitted = power.fit([drone.log.read("real.mcap"), ...])  # {"model.battery_r_ohm": (v, how)}

Each flight is an imported real log (`drone log import`; topic -> field -> array). Everything is
fitted through the plant's own formulas (drone.model.cycle), so a fitted number means in the
simulator what it meant in the fit:

  * motors, from the steady-hover window of each flight (drone.fidelity): in hover the four
    rotors carry the weight equally (CoG on the rotors' centre), so motor i's thrust efficiency is
    (weight / 4) / table thrust at its mean command and the window's mean battery voltage.
    The rotor speed scales as (V / table_voltage_v) ** motor_voltage_exponent; the exponent is the
    one under which the flights' overall efficiencies agree best (least coefficient of variation,
    needs flights at two voltages or more), and each motor's efficiency is the mean over the
    flights. What varies from flight to flight around that mean (the std of each flight's
    normalised efficiencies about the mean pattern) is `fit_motors`'s "flight.motor_spread"
    (FlightConfig.motor_spread, not a ParamSet: `fit` leaves it out).
  * battery: the Thevenin model of drone.model.battery, with the current I the plant's
    (cycle.battery_current of the table thrusts at the logged commands and voltage). The series
    R is the sag at spin-up (the resting voltage, the log's first readings, minus the mean from
    0.3 s to 1 s after spin-up: the spin-up inrush current is not modelled; less the
    polarization built up by then, from the previous pass) against the current step, least
    squares over the flights. Then, over every sample with all four motors spinning
    (> 100) from 0.3 s after spin-up, V + R I = OCV_f - dOCV/dSoC * Q / C - v_p, with v_p the
    current through a first-order lag of gain R_p and time constant tau_p and Q the charge drawn:
    linear least squares in R_p, 1/C and one open-circuit voltage OCV_f per flight, for each
    tau_p of a grid, the best tau_p kept. dOCV/dSoC is the typical curve's slope at the state of
    charge of the flight's resting voltage. The fitted OCV_f lie above or below the resting
    voltage by a few tens of mV (a battery's R differs from flight to flight: the RSE example's
    sags 0.44 V, the TFG's 0.19-0.26 V), which is why they are free.
  * the motors' lag: `fit_motor_tau` (its docstring), model.motor_tau_s.

`soc_at_rest(model, v)` gives the typical curve's state of charge of a resting voltage (a twin's
battery at start). Needs SciPy (pip install 'drone[mat]'), as `drone log import` does.
"""

from __future__ import annotations

import math

import numpy as np

from drone import fidelity
from drone.errors import DroneError, LogError
from drone.model import cycle
from drone.model.battery import CURVE_SHAPE, CURVE_SOC

SPIN_MIN = fidelity.AIRBORNE_MOTOR_MIN  # all four commands above: motors spinning
INRUSH_SKIP_S = 0.3  # s after spin-up left out of the battery fit (rotor spin-up current)
SAG_WINDOW_S = 1.0  # s after spin-up: the sag's window ends (drone.fidelity's first second)
SAG_PASSES = 3  # R from the sag, then R_p and tau_p, then R less their polarization, ...
REST_SAMPLES = 3  # first readings of a real log: still the resting voltage (drone.fidelity)
EXPONENTS = np.round(np.arange(0.0, 1.5001, 0.02), 2)  # motor_voltage_exponent grid
TAU_GRID_S = np.round(np.concatenate([np.arange(0.5, 10.0, 0.5), np.arange(10.0, 61.0, 2.0)]), 2)
PREFIX = "model."


def _model():
    from drone.model import DroneModel

    return DroneModel.load()


def _topic(flight: dict, topic: str, fields, where: str) -> list[np.ndarray] | None:
    cols = flight.get(topic)
    if cols is None or len(cols.get("t_s", ())) == 0:
        return None
    missing = [f for f in fields if f not in cols]
    if missing:
        raise LogError(where, f"{topic} lacks {', '.join(missing)}",
                       "import the flight with drone log import")
    return [np.asarray(cols[f], dtype=np.float64) for f in fields]


def table_thrust(model, command: float, voltage_v: float, exponent: float) -> float:
    """Steady thrust (N) of the thrust table at a command and terminal voltage, as the plant's
    motors_advance computes it (rotor speed x (V / table V) ** exponent)."""
    t, p = model.table, model.params
    w = cycle.rotor_speed(t.command, t.rotor_hz, len(t.command), command)
    w *= cycle.motor_voltage_factor(voltage_v, p.table_voltage_v, exponent)
    return cycle.thrust_for_rotor_speed(t.rotor_hz, t.thrust_n, len(t.command), w)


# --- motors --------------------------------------------------------------------------------
def hover_points(flights: list) -> list[dict]:
    """Per flight with a steady-hover window and a battery signal: its four mean commands, the
    window's mean voltage and its sample count."""
    out = []
    for k, f in enumerate(flights):
        where = f"flight {k + 1}"
        stats = fidelity.hover_stats(f)
        win = stats["window"]
        bat = _topic(f, "/sensors/battery", ("t_s", "battery_v"), where)
        if win is None or bat is None:
            continue
        t, v = bat
        sel = (t >= win["t_start_s"]) & (t <= win["t_end_s"])
        if not sel.any():
            continue
        out.append({"flight": k, "commands": np.asarray(stats["motor_means"]),
                    "voltage_v": float(v[sel].mean()), "samples": win["samples"]})
    return out


def _efficiencies(model, pts: list[dict], exponent: float) -> np.ndarray:
    """(flights, 4) thrust efficiencies: (weight / 4) / table thrust."""
    w4 = model.weight_n / 4.0
    return np.array([[w4 / table_thrust(model, c, p["voltage_v"], exponent)
                      for c in p["commands"]] for p in pts])


def fit_motors(model, pts: list[dict]) -> dict:
    exponent, how_exp = model.params.motor_voltage_exponent, None
    volts = [p["voltage_v"] for p in pts]
    if len(pts) >= 2 and max(volts) - min(volts) > 0.05:
        cv = []
        for g in EXPONENTS:
            tot = 1.0 / (1.0 / _efficiencies(model, pts, g)).mean(axis=1)  # per flight
            cv.append(tot.std() / tot.mean())
        exponent = float(EXPONENTS[int(np.argmin(cv))])
        how_exp = (f"least coefficient of variation ({min(cv) * 100:.2f} %) of the overall "
                   f"hover efficiency across {len(pts)} flights at {min(volts):.2f}-"
                   f"{max(volts):.2f} V, grid step {EXPONENTS[1] - EXPONENTS[0]:g}")
    eff = _efficiencies(model, pts, exponent)
    n = sum(p["samples"] for p in pts)
    out = {}
    if how_exp:
        out["motor_voltage_exponent"] = (exponent, how_exp)
    for i in range(4):
        out[f"motor_eff_{i + 1}"] = (
            float(eff[:, i].mean()),
            f"steady-hover windows of {len(pts)} flights ({n} samples): mean over the flights "
            f"of (weight/4) / table thrust at motor {i + 1}'s mean command and the mean battery "
            f"voltage, rotor speed ~ V^{exponent:g}")
    if len(pts) >= 2:
        norm = eff / eff.mean(axis=1, keepdims=True)
        resid = norm - norm.mean(axis=0)
        out["flight.motor_spread"] = (  # FlightConfig.motor_spread, not a ParamSet: fit() drops it
            float(math.sqrt((resid ** 2).sum() / (resid.size - 4))),
            f"std of the {len(pts)} flights' normalised motor efficiencies about their mean "
            "pattern (per-flight variation)")
    return out


# --- battery -------------------------------------------------------------------------------
def _curve_slope(soc: float) -> float:
    """d OCV / d SoC of the normalised curve (per unit of v_full - v_empty) at soc."""
    i = int(np.clip(np.searchsorted(CURVE_SOC, soc, side="right"), 1, len(CURVE_SOC) - 1))
    return (CURVE_SHAPE[i] - CURVE_SHAPE[i - 1]) / (CURVE_SOC[i] - CURVE_SOC[i - 1])


def soc_at_rest(model, v_rest: float) -> float:
    """The typical curve's state of charge whose open-circuit voltage is v_rest (clamped)."""
    p = model.params
    shape = (v_rest - p.battery_v_empty) / (p.battery_v_full - p.battery_v_empty)
    return float(np.interp(shape, CURVE_SHAPE, CURVE_SOC))


def battery_segments(model, flights: list, motor_fit: dict) -> list[dict]:
    """Per flight with a battery: the spinning samples' time, voltage and the plant's current."""
    p = model.params
    g = motor_fit.get("motor_voltage_exponent", (p.motor_voltage_exponent,))[0]
    t_hover = model.weight_n / 4.0
    segs = []
    for k, f in enumerate(flights):
        where = f"flight {k + 1}"
        bat = _topic(f, "/sensors/battery", ("t_s", "battery_v"), where)
        mot = _topic(f, "/motors", ("t_s", "cmd1", "cmd2", "cmd3", "cmd4"), where)
        if bat is None or mot is None or len(bat[0]) < 10:
            continue
        t, v = bat
        i = np.clip(np.searchsorted(mot[0], t, side="right") - 1, 0, None)
        cmd = np.column_stack([m[i] for m in mot[1:]])
        spin = np.all(cmd > SPIN_MIN, axis=1)
        runs = fidelity._runs(spin)
        if not runs:
            continue
        a = runs[0][0]  # the first spin-up
        b = max(runs, key=lambda r: r[1] - r[0])[1]  # to the end of the longest spinning run
        # the resting voltage: a real log starts at spin-up, its first readings still at rest
        v_rest = float(v[:REST_SAMPLES].mean()) if a < REST_SAMPLES else float(v[:a].mean())
        cur = np.array([cycle.battery_current(
            [table_thrust(model, c, vv, g) for c in row], p.hover_current_a,
            p.electronics_current_a, t_hover) for row, vv in zip(cmd[a:b], v[a:b])])
        tt = t[a:b]
        keep = spin[a:b] & (tt >= tt[0] + INRUSH_SKIP_S)
        if keep.sum() < 100:
            continue
        segs.append({"flight": k, "t": tt, "v": v[a:b], "i": cur, "keep": keep,
                     "v_rest": v_rest, "soc0": soc_at_rest(model, v_rest)})
    return segs


def _lag(i: np.ndarray, t: np.ndarray, tau: float, i0: float) -> np.ndarray:
    """The current through a unit-gain first-order lag (the polarization's v_p / R_p), as
    cycle.battery_polarization steps it at the log's (uniform) sample period; starts at i0."""
    try:
        from scipy.signal import lfilter
    except ImportError:
        raise DroneError("drone.calibration.power", "the battery fit needs SciPy",
                         "pip install 'drone[mat]'") from None

    a = math.exp(-float(np.median(np.diff(t))) / tau)
    out, _ = lfilter([1.0 - a], [1.0, -a], i, zi=[a * i0])
    return out


def _fit_polarization(model, segs: list[dict], r_ohm: float):
    """(rms, tau_p, [R_p, 1/C, OCV_f ...], samples) of the least squares with R fixed, the best
    tau_p of the grid; None if no tau_p gives R_p >= 0 and C > 0."""
    p = model.params
    span = p.battery_v_full - p.battery_v_empty
    i_rest = p.electronics_current_a
    nf = len(segs)
    best = None
    for tau in TAU_GRID_S:
        rows, ys = [], []
        for j, s in enumerate(segs):
            t, i, k = s["t"], s["i"], s["keep"]
            q_ah = np.concatenate([[0.0], np.cumsum(0.5 * (i[1:] + i[:-1]) * np.diff(t))]) / 3600.0
            lag = _lag(i, t, float(tau), i_rest)
            x = np.zeros((int(k.sum()), 2 + nf))
            x[:, 0] = -(lag[k] - i_rest)  # R_p
            x[:, 1] = -span * _curve_slope(s["soc0"]) * q_ah[k]  # 1 / C
            x[:, 2 + j] = 1.0  # this flight's open-circuit voltage at spin-up
            rows.append(x)
            ys.append(s["v"][k] + r_ohm * (i[k] - i_rest))
        x, y = np.vstack(rows), np.concatenate(ys)
        coef, *_ = np.linalg.lstsq(x, y, rcond=None)
        rms = float(np.sqrt(np.mean((x @ coef - y) ** 2)))
        if coef[0] >= 0 and coef[1] > 0 and (best is None or rms < best[0]):
            best = (rms, float(tau), coef, len(y))
    return best


def fit_battery(model, segs: list[dict]) -> dict:
    """R from the sag at spin-up against the current step, then R_p, tau_p and C from the
    traces with R fixed (module docstring)."""
    if not segs:
        return {}
    i_rest = model.params.electronics_current_a
    best, rp, tau_p = None, 0.0, 1.0
    for _ in range(SAG_PASSES):  # R less the polarization of the previous pass's R_p, tau_p
        sags, steps, n_sag = [], [], 0
        for s in segs:
            t = s["t"]
            w = (t >= t[0] + INRUSH_SKIP_S) & (t < t[0] + SAG_WINDOW_S)
            vp = rp * (float(_lag(s["i"], t, tau_p, i_rest)[w].mean()) - i_rest)
            sags.append(s["v_rest"] - float(s["v"][w].mean()) - vp)
            steps.append(float(s["i"][w].mean()) - i_rest)
            n_sag += int(w.sum())
        sags, steps = np.array(sags), np.array(steps)
        r_ohm = float((sags * steps).sum() / (steps * steps).sum())  # least squares through 0
        best = _fit_polarization(model, segs, r_ohm)
        if best is None:
            break
        rp, tau_p = float(best[2][0]), best[1]
    nf = len(segs)
    out = {"battery_r_ohm": (r_ohm, f"sag at spin-up of {nf} flights (resting voltage minus the "
                             f"mean over {INRUSH_SKIP_S:g}-{SAG_WINDOW_S:g} s after spin-up less "
                             f"the polarization by then, {n_sag} samples; "
                             f"{', '.join(f'{v:.3f}' for v in sags)} V) against the plant's "
                             "current step, least squares")}
    if best is None:
        return out
    rms, tau, coef, n = best
    seg = (f"{nf} flights' spinning samples from {INRUSH_SKIP_S:g} s after spin-up ({n} "
           f"samples), least squares with R fixed and one open-circuit voltage per flight "
           f"(rms {rms * 1000:.1f} mV)")
    out.update({
        "battery_rp_ohm": (float(coef[0]), seg + ": polarization R_p"),
        "battery_tau_p_s": (tau, seg + f": polarization time constant, best of a grid "
                            f"{TAU_GRID_S[0]:g}-{TAU_GRID_S[-1]:g} s"),
        "battery_capacity_ah": (float(1.0 / coef[1]), seg + ": capacity from the drain along "
                                "the typical curve's slope at each flight's resting voltage")})
    return out


# --- motor lag -------------------------------------------------------------------------------
LAG_LOWPASS_HZ = 12.0  # both signals low-passed alike (above: the rotors' vibration)
LAG_MAX_DELAY = 3  # samples of pure delay tried
LAG_GRID_S = np.round(np.arange(0.01, 0.3001, 0.005), 3)  # s: the time constants tried


def _lag_fit(u: np.ndarray, y: np.ndarray, sel: np.ndarray, dt: float) -> float:
    """tau of the output-error model y = k lag_tau(u)[k - d] + c on the samples `sel`: for each
    tau of LAG_GRID_S and delay d the first-order lag of u, sampled as the plant steps it,
    k and c by least squares; the tau (and d) with the smallest residual."""
    from scipy.signal import lfilter

    best = None
    for tau in LAG_GRID_S:
        a = dt / (tau + dt)
        lagged = lfilter([a], [1.0, a - 1.0], u - u[0]) + u[0]
        for d in range(LAG_MAX_DELAY):
            ud = np.concatenate([np.full(d, lagged[0]), lagged[:len(lagged) - d]])[sel]
            x = np.column_stack([ud, np.ones(len(ud))])
            coef, *_ = np.linalg.lstsq(x, y[sel], rcond=None)
            e = float(np.mean((y[sel] - x @ coef) ** 2))
            if best is None or e < best[0]:
                best = (e, float(tau))
    return best[1]


def fit_motor_tau(flights: list) -> tuple[float, str] | None:
    """The rotors' first-order time constant as the flights' steady hovers show it: an
    output-error fit (`_lag_fit`) from the commands' roll and pitch differences
    ((1+4)-(2+3), (1+2)-(3+4)) to the gyro's angular acceleration, both low-passed alike
    (2nd-order Butterworth, LAG_LOWPASS_HZ); the median over flights and both axes.
    Output error, not equation error: the rotors' inflow turbulence (model.rotor_turbulence)
    is a coloured disturbance on the angular acceleration, and the first-order ARX fit used
    before read it as lag (on simulated flights with the fitted turbulence it returned 0.081 s
    for 0.03 s and 0.124 s for 0.06 s; the output-error fit 0.03-0.04 and 0.045-0.055 s)."""
    try:
        from scipy.signal import butter, lfilter
    except ImportError:
        raise DroneError("drone.calibration.power", "the motor-lag fit needs SciPy",
                         "pip install 'drone[mat]'") from None
    taus, n = [], 0
    for k, f in enumerate(flights):
        where = f"flight {k + 1}"
        win = fidelity.hover_stats(f)["window"]
        imu = _topic(f, "/sensors/imu", ("t_s", "gyro_x", "gyro_y"), where)
        mot = _topic(f, "/motors", ("t_s", "cmd1", "cmd2", "cmd3", "cmd4"), where)
        if win is None or imu is None or mot is None:
            continue
        t = imu[0]
        dt = float(np.median(np.diff(t)))
        i = np.clip(np.searchsorted(mot[0], t, side="right") - 1, 0, None)
        c1, c2, c3, c4 = (m[i] for m in mot[1:])
        sel = (t >= win["t_start_s"]) & (t <= win["t_end_s"])
        b, a = butter(2, LAG_LOWPASS_HZ / (0.5 / dt), "low")
        for u, gyro in (((c1 + c4) - (c2 + c3), imu[1]), ((c1 + c2) - (c3 + c4), imu[2])):
            taus.append(_lag_fit(lfilter(b, a, u), lfilter(b, a, np.gradient(gyro, dt)), sel,
                                 dt))
        n += int(sel.sum())
    if not taus:
        return None
    return (float(np.median(taus)),
            f"output-error first-order lag, commands' roll/pitch differences to the gyro's "
            f"angular acceleration in the steady hovers of {len(taus) // 2} flights ({n} "
            f"samples), both low-passed at {LAG_LOWPASS_HZ:g} Hz: median of {len(taus)} axes "
            f"({min(taus):.3f}-{max(taus):.3f} s)")


def fit(flights: list, model=None) -> dict[str, tuple[float, str]]:
    """The motors' and battery's parameters fitted to imported real flights: {"SET.name":
    (value, how it was fitted)}. A parameter the flights cannot determine is left out (the
    voltage exponent needs hovers at two voltages or more; the battery, a battery signal).
    `model`: the DroneModel whose table, mass and current model the fit goes through (default:
    the default model)."""
    if not flights:
        raise LogError("power.fit", "no flights given", "pass drone.log.read(path) results")
    model = model or _model()
    pts = hover_points(flights)
    motors = fit_motors(model, pts) if pts else {}
    battery = fit_battery(model, battery_segments(model, flights, motors))
    lag = fit_motor_tau(flights)
    if lag is not None:
        motors["motor_tau_s"] = (round(lag[0], 4), lag[1])
    return {PREFIX + name: val for name, val in {**motors, **battery}.items()
            if "." not in name}
