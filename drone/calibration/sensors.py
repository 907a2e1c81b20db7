"""The sensor side of a real drone from its flight logs: the parameters of `drone.sensors`
(SENSOR_PARAMS, "sensors.NAME") fitted from imported real flights (`drone log import`, read with
`drone.log.read`), each with how it was fitted.

    from drone.calibration.sensors import fit
    fit([drone.log.read("real1.mcap"), drone.log.read("real2.mcap")])
    # {"sensors.vib_acc_z": (2.1e-06, "median over 2 flights of ..."), ...}

What is fitted, and from what (every statistic of a flight comes from the same signals as
`drone.fidelity`; its steady-hover window is `drone.fidelity.hover_stats`'s):
  * rotor vibration (vib_acc_x/y/z, vib_gyro_x/y/z): in each flight's steady-hover window the
    variance of each IMU channel in the 60-100 Hz band (where the rotors' once-per-turn lines
    fold: `drone.fidelity.band_share` x the variance) against the forcing the model gives the
    logged motor commands: each rotor at the motor model's steady speed w for its command at
    the logged battery voltage (the table's voltage when the log has none), through the
    low-pass |H|^2 = 1 / (1 + (f / f_c)^2); a sampled sinusoid of amplitude A has variance
    A^2 / 2, so var = k^2 sum_i mean(w_i^4 |H_i|^2) / 2 for the accelerometer (~ w^2) and
    k^2 sum_i mean(w_i^2 |H_i|^2) / 2 for the gyro (~ w). k: the median over the flights.
  * gyro z bias drift: the estimator's mean yaw rate in the hover window
    (its gyro z less the bias it calibrated at rest) is the bias's drift since calibration,
    ~ N(0, drift^2) once settled; drift = median |r| / 0.6745 (the median of |N(0, 1)|). The
    logs cannot tell it from a true slow turn, nor give its correlation time. A flight whose yaw
    setpoint moves in the window by over `TURN_RAD` is left out: that turn was commanded (one
    provided flight turns 0.6 rad, read as 0.056 rad/s of drift before).
  * sonar: the reading changes once per ping, so the ping rate is 1 / the median spacing of
    changes; a spacing of m pings (rounded) is m - 1 missed pings (the reading held); a late
    echo is a one-ping run more than 0.3 m above the estimate's altitude; a no-echo burst a run
    of zeros (its length in pings gives the chance it goes on). Over the airborne span of
    `drone.fidelity` (onset + 1 s to the last airborne sample), pooled over the flights.
  * rest noise (acc_noise_*, gyro_noise_*, pressure_noise_pa): a real log starts at spin-up, so
    it has no rest rows; these come from the rest recording (`rest`, default the model's
    imu_at_rest.csv): its quiet rows (`quiet_runs`), mean removed per run.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from drone import fidelity
from drone.errors import LogError
from drone.model import cycle

SET = "sensors"
REST_CSV = Path(__file__).resolve().parents[2] / "models" / "rolling_spider" / "imu_at_rest.csv"
REST_COLUMNS = {"acc_noise_x": "acc_x_mps2", "acc_noise_y": "acc_y_mps2",
                "acc_noise_z": "acc_z_mps2", "gyro_noise_x": "gyro_x_radps",
                "gyro_noise_y": "gyro_y_radps", "gyro_noise_z": "gyro_z_radps",
                "pressure_noise_pa": "pressure_pa"}
QUIET_BLOCK = 50  # rows (0.25 s) per block of the rest recording
QUIET_GYRO_X = 0.0015  # rad/s (1.4 LSB): a block at rest has its gyro-x std below this
QUIET_ACC_Z = 0.04  # m/s^2 (33 LSB) and its acc-z std below this
TURN_RAD = 1e-3  # rad: a yaw setpoint moving more than this in the window is a commanded turn
HALF_NORMAL_MEDIAN = 0.6745  # median of |N(0, 1)|
IMU_CHANNELS = ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z")
VIB_PARAMS = ("vib_acc_x", "vib_acc_y", "vib_acc_z", "vib_gyro_x", "vib_gyro_y", "vib_gyro_z")


def quiet_runs(rec: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) row ranges of the rest recording in which the drone does not move: runs of
    consecutive QUIET_BLOCK-row blocks whose gyro-x std is below QUIET_GYRO_X and acc-z std
    below QUIET_ACC_Z (the recording's other rows show it being handled: gyro std up to
    3 rad/s)."""
    gx, az = rec["gyro_x_radps"], rec["acc_z_mps2"]
    quiet = [gx[i:i + QUIET_BLOCK].std() < QUIET_GYRO_X
             and az[i:i + QUIET_BLOCK].std() < QUIET_ACC_Z
             for i in range(0, len(gx) - QUIET_BLOCK + 1, QUIET_BLOCK)]
    runs, start = [], None
    for k, q in enumerate(quiet + [False]):
        if q and start is None:
            start = k
        elif not q and start is not None:
            runs.append((start * QUIET_BLOCK, k * QUIET_BLOCK))
            start = None
    if runs and runs[-1][1] == len(quiet) * QUIET_BLOCK:  # the last run takes the tail rows
        runs[-1] = (runs[-1][0], len(gx))
    return runs


def rest_noise(path=REST_CSV) -> dict[str, tuple[float, str]]:
    """The rest noise of each channel over the recording's quiet runs (mean removed per run,
    the degrees of freedom counted)."""
    rec = np.genfromtxt(path, delimiter=",", names=True)
    runs = quiet_runs(rec)
    n = sum(b - a for a, b in runs)
    where = (f"std over the quiet rows of {Path(path).name} (rows "
             + ", ".join(f"{a}-{b}" for a, b in runs) + f", {n} samples: gyro-x std < "
             f"{QUIET_GYRO_X} rad/s and acc-z < {QUIET_ACC_Z} m/s^2 per {QUIET_BLOCK} rows; "
             "mean removed per run)")
    out = {}
    for name, col in REST_COLUMNS.items():
        resid = np.concatenate([rec[col][a:b] - rec[col][a:b].mean() for a, b in runs])
        out[f"{SET}.{name}"] = (float(np.sqrt((resid ** 2).sum() / (len(resid) - len(runs)))),
                                where)
    return out


def _motor_model():
    from drone.model.drone_model import DroneModel
    from drone.sensors import SENSOR_PARAMS

    model = DroneModel.load()
    return model.table, model.params.table_voltage_v, SENSOR_PARAMS.defaults().imu_dlpf_hz


def rotor_speeds(cmd: np.ndarray, volts: np.ndarray, table, table_v: float) -> np.ndarray:
    """(n, 4) steady rotor speeds (rad/s) of the motor model for (n, 4) commands at volts (n)."""
    n = len(table.command)
    w = np.array([[cycle.rotor_speed(table.command, table.rotor_hz, n, float(c)) for c in row]
                  for row in cmd])
    return w * (volts / table_v)[:, None]


def _window(flight: dict, k: int) -> dict:
    """The steady-hover samples of one flight: IMU channels, rotor speeds, times."""
    stats = fidelity.hover_stats(flight)
    if stats["window"] is None:
        raise LogError(f"flight {k + 1}", "no steady hover of over 2 s",
                       "give flights with a steady hover (drone log stats shows the window)")
    imu = flight["/sensors/imu"]
    t = np.asarray(imu["t_s"], dtype=np.float64)
    sel = (t >= stats["window"]["t_start_s"]) & (t <= stats["window"]["t_end_s"])
    at = lambda topic, f: np.interp(t[sel], flight[topic]["t_s"], flight[topic][f])  # noqa: E731
    return {"t": t, "sel": sel, "stats": stats, "at": at,
            "imu": {c: np.asarray(imu[c], dtype=np.float64)[sel] for c in IMU_CHANNELS}}


def fit_vibration(wins: list[dict]) -> dict[str, tuple[float, str]]:
    table, table_v, f_c = _motor_model()
    per = {name: [] for name in VIB_PARAMS}
    samples = 0
    for w in wins:
        cmd = np.column_stack([w["at"]("/motors", f"cmd{i}") for i in range(1, 5)])
        bat = w["flight"].get("/sensors/battery")
        volts = (w["at"]("/sensors/battery", "battery_v") if bat is not None and len(bat["t_s"])
                 else np.full(len(cmd), table_v))
        om = rotor_speeds(cmd, volts, table, table_v)
        h2 = 1.0 / (1.0 + (om / (2.0 * math.pi * f_c)) ** 2)
        forcing_acc = float(np.sum(np.mean(om ** 4 * h2, axis=0)) / 2.0)
        forcing_gyro = float(np.sum(np.mean(om ** 2 * h2, axis=0)) / 2.0)
        samples += len(cmd)
        for name, ch in zip(VIB_PARAMS, IMU_CHANNELS):
            x = w["imu"][ch]
            share, _ = fidelity.band_share(x, w["dt"])
            var = share * float(x.var())
            per[name].append(math.sqrt(var / (forcing_acc if ch.startswith("acc") else
                                              forcing_gyro)))
    how = (f"median over {len(wins)} flights of sqrt(60-100 Hz band variance / rotor forcing) in "
           f"their steady-hover windows ({samples} samples; drone.calibration.sensors)")
    return {f"{SET}.{name}": (float(np.median(v)), how) for name, v in per.items()}


def _turn_commanded(w: dict) -> bool:
    """Whether the flight's yaw setpoint moves in the window (a commanded turn: its yaw rate is
    no drift)."""
    sp = w["flight"].get("/setpoint")
    if sp is None or "yaw_rad" not in sp or not len(sp["t_s"]):
        return False
    return float(np.ptp(w["at"]("/setpoint", "yaw_rad"))) > TURN_RAD


def fit_drift(wins: list[dict]) -> dict[str, tuple[float, str]]:
    held = [w for w in wins if not _turn_commanded(w)]
    if not held:
        return {}
    rates = [abs(float(np.mean(w["at"]("/estimate", "r_rad_s")))) for w in held]
    how = (f"median over {len(rates)} flights of |mean estimated yaw rate| in the steady-hover "
           f"window / {HALF_NORMAL_MEDIAN} (the median of |N(0, 1)|)"
           + (f"; {len(wins) - len(held)} flight(s) left out: their yaw setpoint turns in the "
              "window" if len(held) < len(wins) else ""))
    return {f"{SET}.gyro_drift": (float(np.median(rates)) / HALF_NORMAL_MEDIAN, how)}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    return fidelity._runs(mask)


FAULT_K_GRID = np.round(np.arange(0.0, 8.0001, 0.25), 2)  # sonar_fault_range_exp's grid


def _alts(values) -> str:
    """'lo-hi' of altitudes (m), or of a list of arrays of them."""
    v = np.concatenate([np.atleast_1d(np.asarray(x, dtype=np.float64)) for x in values]) \
        if len(values) else np.zeros(0)
    return f"{v.min():.2f}-{v.max():.2f}" if len(v) else "-"


def fault_range_exponent(ping_alt: np.ndarray, event_alts: list[list[float]]
                         ) -> tuple[float, tuple[float, ...] | None]:
    """Maximum likelihood of k in rate_j(r) = a_j r ** k (r the altitude in m, a_j the rate
    at 1 m of each kind of fault j): the faults as Poisson events over the pings, so for each
    k each a_j = n_j / sum_i r_i ** k and the log-likelihood is
    sum_j (sum_e k log r_e + n_j log a_j - n_j); the best k of FAULT_K_GRID and its (a_j).
    No faults: k = 0 and None (the rates are then the plain counts, 0)."""
    r = ping_alt[np.isfinite(ping_alt) & (ping_alt > 0.0)]
    n = [len(e) for e in event_alts]
    if not sum(n) or not len(r):
        return 0.0, None
    best = None
    for k in FAULT_K_GRID:
        w = float(np.sum(r ** k))
        ll = 0.0
        for e, nj in zip(event_alts, n):
            if nj:
                ll += k * float(np.sum(np.log(np.maximum(e, 1e-3)))) + nj * math.log(nj / w) - nj
        if best is None or ll > best[0] + 1e-12:
            best = (ll, float(k), tuple(nj / w for nj in n))
    return best[1], best[2]


def fit_sonar(flights: list[dict]) -> dict[str, tuple[float, str]]:
    spacings, pings, missed, echoes, bursts, burst_pings, span_n = [], 0, 0, 0, 0, 0, 0
    per_flight, ping_alt, echo_alt, burst_alt = [], [], [], []
    for flight in flights:
        so = np.asarray(flight["/sensors/sonar"]["sonar_m"], dtype=np.float64)
        ch = np.flatnonzero(np.diff(so) != 0.0)
        per_flight.append(np.diff(ch))
    gaps_all = np.concatenate(per_flight) if per_flight else np.zeros(0)
    if len(gaps_all) == 0:
        raise LogError("flights", "no sonar readings change", "give flights with a sonar")
    period = float(np.median(gaps_all))  # samples per ping
    for flight in flights:
        stats = fidelity.hover_stats(flight)
        onset = stats["airborne_onset_s"]
        if onset is None:
            continue
        t = np.asarray(flight["/sensors/sonar"]["t_s"], dtype=np.float64)
        so = np.asarray(flight["/sensors/sonar"]["sonar_m"], dtype=np.float64)
        alt = np.interp(t, flight["/estimate"]["t_s"], flight["/estimate"]["alt_m"])
        span = (t >= onset + fidelity.BATTERY_SKIP_S) & (t <= t[0] + stats["duration_s"])
        m = flight["/motors"]
        air = np.all(np.column_stack([np.interp(t, m["t_s"], m[f"cmd{i}"]) for i in range(1, 5)])
                     > fidelity.AIRBORNE_MOTOR_MIN, axis=1)
        last = int(np.flatnonzero(air)[-1]) if air.any() else -1
        span &= np.arange(len(t)) <= last
        idx = np.flatnonzero(span)
        if len(idx) < 2:
            continue
        seg, seg_alt = so[idx], alt[idx]
        span_n += len(idx)
        pings += len(idx) / period
        ping_alt.append(seg_alt[::int(round(period))])
        ch = np.flatnonzero(np.diff(seg) != 0.0)
        missed += int(np.sum(np.maximum(np.rint(np.diff(ch) / period) - 1, 0)))
        for a, b in _runs(seg > seg_alt + fidelity.SONAR_OFF_M):
            if (b - a) <= 1.5 * period:
                echoes += 1
                echo_alt.append(seg_alt[a])
        for a, b in _runs(seg == 0.0):
            bursts += 1
            burst_alt.append(seg_alt[a])
            burst_pings += max(1, int(round((b - a) / period)))
    if pings == 0:
        raise LogError("flights", "no airborne span", "give flights that take off")
    where = f"{len(flights)} flights, {span_n} airborne samples (~{pings:.0f} pings)"
    mean_len = burst_pings / bursts if bursts else 1.0
    k, per_m = fault_range_exponent(np.concatenate(ping_alt) if ping_alt else np.zeros(0),
                                    [echo_alt, burst_alt])
    echo_p, burst_p = (echoes / pings, bursts / pings) if per_m is None else per_m
    at = (f"{len(echo_alt) + len(burst_alt)} faults at {_alts(echo_alt + burst_alt)} m"
          if echo_alt or burst_alt else "no faults")
    return {
        f"{SET}.sonar_ping_hz": (1.0 / (period * fidelity_dt(flights)),
                                 f"1 / median spacing of reading changes ({period:.0f} samples) "
                                 f"over {len(flights)} flights"),
        f"{SET}.sonar_miss_prob": (missed / pings, f"{missed} missed pings (reading held 2+ "
                                   f"ping periods) of {where}"),
        f"{SET}.sonar_echo_prob": (echo_p, f"{echoes} one-ping readings > "
                                   f"{fidelity.SONAR_OFF_M} m above the altitude of {where}, "
                                   f"at 1 m under sonar_fault_range_exp"),
        f"{SET}.sonar_burst_prob": (burst_p, f"{bursts} runs of zero readings of {where}, at "
                                    f"1 m under sonar_fault_range_exp"),
        f"{SET}.sonar_fault_range_exp": (k, f"maximum likelihood (Poisson, per ping, rate "
                                         f"~ altitude ** k, k on a grid {FAULT_K_GRID[0]:g}-"
                                         f"{FAULT_K_GRID[-1]:g}) of the late echoes and "
                                         f"no-echo bursts against each ping's altitude: "
                                         f"{at}, {pings:.0f} pings at {_alts(ping_alt)} m"),
        f"{SET}.sonar_burst_stay": (1.0 - 1.0 / mean_len,
                                    f"1 - 1 / mean zero-run length ({mean_len:.1f} pings) of "
                                    f"{where}"),
    }


def fidelity_dt(flights: list[dict]) -> float:
    t = np.asarray(flights[0]["/sensors/imu"]["t_s"], dtype=np.float64)
    return float(np.median(np.diff(t)))


def fit(flights: list, rest=REST_CSV) -> dict[str, tuple[float, str]]:
    """"sensors.NAME" -> (value, how it was fitted) for imported real flights (each
    `drone.log.read(path)`); see the module docstring."""
    if not flights:
        raise LogError("flights", "no flights given", "give one or more imported real logs")
    wins = []
    for k, flight in enumerate(flights):
        w = _window(flight, k)
        w["flight"] = flight
        w["dt"] = float(np.median(np.diff(w["t"])))
        wins.append(w)
    out = {}
    out.update(rest_noise(rest))
    out.update(fit_vibration(wins))
    out.update(fit_drift(wins))
    out.update(fit_sonar(flights))
    return out
