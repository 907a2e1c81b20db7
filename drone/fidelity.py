"""How a flight compares with the real drone: steady-hover statistics, computed identically for a
real flight (`drone log import`) and a simulated one, from the topics both logs carry.

    from drone.fidelity import hover_stats
    stats = hover_stats(drone.log.read_log("logs/real.mcap"))   # or drone.fly(...).arrays

Every signal is what the flight software saw, never ground truth (a real log has none):
motor commands /motors cmd1..4, accelerometer and gyro /sensors/imu (body axes FRD), sonar
/sensors/sonar, battery /sensors/battery, attitude and vertical speed from the flight software's
own estimate /estimate (roll_rad, pitch_rad, vz_up_m_s: on a real flight RSE's estimator, -dz;
in the simulator the project's estimator). All topics are sampled at the IMU's instants (the
latest sample at or before each; both kinds of log write every topic every 5 ms).

Definitions (the constants below):
  - airborne: all four motor commands > 100 and sonar > 0.6 m.
  - steady hover: airborne, the 1 s rolling (centred) sonar std < 5 cm and |vertical speed|
    < 0.2 m/s; the window is the longest such run if it lasts over 2 s, trimmed by 0.5 s at
    each end. In it: the motor command mean (all four), each motor's mean, the spread across
    motors (population std of the four means / their mean, %), the lowest motor's mean against
    the mean of the other three (%), each motor's std over time; accelerometer and gyro std per
    axis; roll and pitch std; sonar std; the share of acc-z variance at 60-100 Hz and the
    spectrum's peak (Welch's estimate with scipy.signal.welch's defaults: Hann window,
    256-sample segments, half overlap, each segment's mean removed).
  - battery: onset is the first sample of the first airborne run lasting 1 s; the slope is the
    least-squares line through the airborne samples from onset + 1 s on (V/s, and per 10 s).
    The sag at spin-up is the log's first voltage minus the mean over the first second from
    spin-up (the first sample with all four motors > 100). A real RSE log starts at spin-up,
    but its first readings (about 25 ms) still show the resting voltage.
  - sonar faults, over the flight span from onset + 1 s to the last airborne sample: readings of
    exactly 0 and readings more than 0.3 m off the estimate's altitude (zeros included).
"""

from __future__ import annotations

import math

import numpy as np

from drone.errors import LogError

AIRBORNE_MOTOR_MIN = 100.0  # firmware units; all four above
AIRBORNE_SONAR_MIN_M = 0.6
ROLLING_WINDOW_S = 1.0
STEADY_SONAR_STD_M = 0.05
STEADY_VZ_M_S = 0.2
MIN_RUN_S = 2.0
TRIM_S = 0.5
BAND_HZ = (60.0, 100.0)
WELCH_SEGMENT = 256  # samples per segment of the acc-z spectrum (1.28 s at 200 Hz)
BATTERY_SKIP_S = 1.0  # airborne time left out before the slope; also the onset run's length
SONAR_OFF_M = 0.3

SIGNALS = {  # statistic -> the logged signal it uses (the same for real and simulated logs)
    "airborne": "/motors cmd1..cmd4 > 100 and /sensors/sonar sonar_m > 0.6",
    "vertical_speed": "/estimate vz_up_m_s (the flight software's estimate)",
    "motors": "/motors cmd1..cmd4",
    "acc": "/sensors/imu acc_x acc_y acc_z (FRD)",
    "gyro": "/sensors/imu gyro_x gyro_y gyro_z (FRD)",
    "attitude": "/estimate roll_rad pitch_rad",
    "sonar": "/sensors/sonar sonar_m, against /estimate alt_m",
    "battery": "/sensors/battery battery_v",
}


def _topics(log) -> dict:
    if hasattr(log, "topics"):  # FlightLog
        return log.topics
    return log.arrays if hasattr(log, "arrays") else log  # FlightResult, or the topics dict


def _where(log) -> str:
    return str(getattr(log, "path", "flight log"))


def _sampler(topics: dict, where: str, t: np.ndarray):
    def at(topic: str, field: str, required: bool = True) -> np.ndarray | None:
        cols = topics.get(topic)
        if cols is None or field not in cols or len(cols["t_s"]) == 0:
            if required:
                raise LogError(where, f"no messages on {topic} ({field}), which the hover "
                               "statistics need", "record it (drone fly) or import the flight "
                               "with drone log import")
            return None
        i = np.searchsorted(cols["t_s"], t, side="right") - 1
        return np.asarray(cols[field], dtype=np.float64)[np.clip(i, 0, None)]
    return at


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def rolling_std(x: np.ndarray, n: int) -> np.ndarray:
    """Population std over the centred window of n samples (x[i - n//2 : i - n//2 + n]);
    NaN where the window does not fit."""
    out = np.full(len(x), np.nan)
    if n < 1 or len(x) < n:
        return out
    win = np.lib.stride_tricks.sliding_window_view(x, n)
    out[n // 2:n // 2 + len(win)] = win.std(axis=1)
    return out


def band_share(x: np.ndarray, dt_s: float, band_hz=BAND_HZ, segment: int = WELCH_SEGMENT
               ) -> tuple[float, float]:
    """(share of x's variance in band_hz, frequency of the spectrum's peak in Hz) from Welch's
    power spectral density as scipy.signal.welch computes it by default: periodic Hann window,
    `segment` samples, half overlap, each segment's mean removed, one-sided. The share leaves out
    the DC bin (nothing is left there once the means are removed)."""
    x = np.asarray(x, dtype=np.float64)
    n = min(segment, len(x))
    if n < 4:
        return math.nan, math.nan
    win = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)
    starts = range(0, len(x) - n + 1, n // 2)
    seg = np.stack([x[i:i + n] - x[i:i + n].mean() for i in starts])
    p = (np.abs(np.fft.rfft(seg * win, axis=1)) ** 2).mean(axis=0)
    p[1:(n + 1) // 2] *= 2.0  # one-sided: every bin but DC (and Nyquist, n even) counts twice
    f = np.fft.rfftfreq(n, dt_s)
    total = p[1:].sum()
    if total == 0.0:
        return math.nan, math.nan
    # edges inclusive; 1e-9 relative slack so a time base read back from nanoseconds keeps the
    # Nyquist bin (100 Hz) in the 60-100 Hz band
    sel = (f >= band_hz[0] * (1 - 1e-9)) & (f <= band_hz[1] * (1 + 1e-9))
    return float(p[sel].sum() / total), float(f[1:][np.argmax(p[1:])])


def _f(x) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


def hover_stats(log) -> dict:
    """Every statistic of the module docstring for a read log: a `FlightLog`
    (`drone.log.read_log`), a `drone.fly(...)` result, or a topics dict (`drone.log.read`).
    JSON-ready; a statistic that cannot be computed (no steady hover, no battery) is None."""
    topics, where = _topics(log), _where(log)
    imu = topics.get("/sensors/imu")
    if imu is None or len(imu["t_s"]) < 2:
        raise LogError(where, "no messages on /sensors/imu, which the hover statistics need",
                       "record it (drone fly) or import the flight with drone log import")
    t = np.asarray(imu["t_s"], dtype=np.float64)
    dt = float(np.median(np.diff(t)))
    at = _sampler(topics, where, t)
    motors = np.column_stack([at("/motors", f"cmd{i}") for i in range(1, 5)])
    sonar = at("/sensors/sonar", "sonar_m")
    vz = at("/estimate", "vz_up_m_s")
    alt = at("/estimate", "alt_m")
    airborne = np.all(motors > AIRBORNE_MOTOR_MIN, axis=1) & (sonar > AIRBORNE_SONAR_MIN_M)
    sonar_std = rolling_std(sonar, int(round(ROLLING_WINDOW_S / dt)))
    with np.errstate(invalid="ignore"):
        steady = airborne & (sonar_std < STEADY_SONAR_STD_M) & (np.abs(vz) < STEADY_VZ_M_S)
    out: dict = {"signals": dict(SIGNALS), "sample_s": dt, "duration_s": float(t[-1] - t[0]),
                 "airborne_s": float(airborne.sum() * dt)}

    # steady-hover window
    runs = [(a, b) for a, b in _runs(steady) if t[b - 1] - t[a] > MIN_RUN_S]
    win = None
    if runs:
        a, b = max(runs, key=lambda r: t[r[1] - 1] - t[r[0]])
        trim = int(round(TRIM_S / dt))  # samples
        win = slice(a + trim, b - trim)
    out["window"] = None if win is None else {
        "t_start_s": float(t[win][0]), "t_end_s": float(t[win][-1]), "samples": len(t[win])}
    names = ("motor_mean", "motor_means", "motor_spread_pct", "motor_lowest_pct", "motor_std",
             "acc_std_m_s2", "gyro_std_rad_s", "roll_std_rad", "pitch_std_rad", "sonar_std_m",
             "acc_z_share_60_100hz", "acc_z_peak_hz")
    out.update(dict.fromkeys(names))
    if win is not None:
        m = motors[win]
        means = m.mean(axis=0)
        mean = float(means.mean())
        share, peak = band_share(at("/sensors/imu", "acc_z")[win], dt)
        out.update({
            "motor_mean": mean,
            "motor_means": means.tolist(),
            "motor_spread_pct": float(means.std() / mean * 100.0),
            "motor_lowest_pct": float((means.min() / np.delete(means, means.argmin()).mean()
                                       - 1.0) * 100.0),
            "motor_std": m.std(axis=0).tolist(),
            "acc_std_m_s2": [float(at("/sensors/imu", f"acc_{a}")[win].std()) for a in "xyz"],
            "gyro_std_rad_s": [float(at("/sensors/imu", f"gyro_{a}")[win].std()) for a in "xyz"],
            "roll_std_rad": float(at("/estimate", "roll_rad")[win].std()),
            "pitch_std_rad": float(at("/estimate", "pitch_rad")[win].std()),
            "sonar_std_m": float(sonar[win].std()),
            "acc_z_share_60_100hz": _f(share),
            "acc_z_peak_hz": _f(peak),
        })

    # battery and sonar faults, from the airborne onset
    onset = next((a for a, b in _runs(airborne) if t[b - 1] - t[a] >= BATTERY_SKIP_S), None)
    out.update(dict.fromkeys(("airborne_onset_s", "battery_slope_v_s", "battery_drain_v_per_10s",
                              "battery_sag_v", "sonar_span_samples", "sonar_zero_count",
                              "sonar_off_count")))
    volts = at("/sensors/battery", "battery_v", required=False)
    if onset is not None:
        t0 = t[onset]
        last = int(np.flatnonzero(airborne)[-1])
        span = slice(int(np.searchsorted(t, t0 + BATTERY_SKIP_S)), last + 1)
        out["airborne_onset_s"] = float(t0)
        out["sonar_span_samples"] = len(t[span])
        out["sonar_zero_count"] = int(np.sum(sonar[span] == 0.0))
        out["sonar_off_count"] = int(np.sum(np.abs(sonar[span] - alt[span]) > SONAR_OFF_M))
        if volts is not None:
            sel = airborne & (t >= t0 + BATTERY_SKIP_S)
            if sel.sum() >= 2:
                slope = float(np.polyfit(t[sel], volts[sel], 1)[0])
                out["battery_slope_v_s"] = slope
                out["battery_drain_v_per_10s"] = -10.0 * slope
    spinning = np.flatnonzero(np.all(motors > AIRBORNE_MOTOR_MIN, axis=1))
    if volts is not None and len(spinning):
        t1 = t[spinning[0]]
        first_s = (t >= t1) & (t < t1 + BATTERY_SKIP_S)
        out["battery_sag_v"] = float(volts[0] - volts[first_s].mean())
    return out


# (label, key, index or None, format) of the table `format_stats` prints
ROWS = (
    ("steady window (s)", "window", None, "window"),
    ("motor command mean", "motor_mean", None, "{:.1f}"),
    ("motor means 1/2/3/4", "motor_means", "all", "{:.1f}"),
    ("spread across motors (%)", "motor_spread_pct", None, "{:.1f}"),
    ("lowest motor vs the other three (%)", "motor_lowest_pct", None, "{:+.1f}"),
    ("motor std over time 1/2/3/4", "motor_std", "all", "{:.2f}"),
    ("acc std x/y/z (m/s^2)", "acc_std_m_s2", "all", "{:.3f}"),
    ("gyro std x/y/z (rad/s)", "gyro_std_rad_s", "all", "{:.4f}"),
    ("roll std (rad)", "roll_std_rad", None, "{:.4f}"),
    ("pitch std (rad)", "pitch_std_rad", None, "{:.4f}"),
    ("sonar std (m)", "sonar_std_m", None, "{:.4f}"),
    ("acc-z variance at 60-100 Hz", "acc_z_share_60_100hz", None, "{:.3f}"),
    ("acc-z peak (Hz)", "acc_z_peak_hz", None, "{:.1f}"),
    ("battery sag at spin-up (V)", "battery_sag_v", None, "{:.3f}"),
    ("battery drain per 10 s airborne (V)", "battery_drain_v_per_10s", None, "{:.3f}"),
    ("sonar zeros / > 0.3 m off (samples)", "sonar_zero_count", "faults", "{}"),
)


def _cell(stats: dict, key: str, index, fmt: str) -> str:
    v = stats.get(key)
    if fmt == "window":
        return "none" if v is None else f"{v['t_start_s']:.2f}-{v['t_end_s']:.2f}"
    if index == "faults":
        if v is None:
            return "-"
        return f"{v} / {stats['sonar_off_count']} of {stats['sonar_span_samples']}"
    if v is None:
        return "-"
    if index == "all":
        return "/".join(fmt.format(x) for x in v)
    return fmt.format(v)


def format_stats(stats: dict | list[dict], names: list[str] | None = None) -> str:
    """A text table: one row per statistic, one column per log."""
    many = stats if isinstance(stats, list) else [stats]
    names = names or [""] * len(many)
    cols = [[_cell(s, key, index, fmt) for _, key, index, fmt in ROWS] for s in many]
    labels = [r[0] for r in ROWS]
    lw = max(map(len, labels))
    widths = [max([len(n)] + [len(c) for c in col]) for n, col in zip(names, cols)]
    lines = []
    if any(names):
        lines.append(" " * lw + "  " + "  ".join(n.rjust(w) for n, w in zip(names, widths)))
    for i, label in enumerate(labels):
        lines.append(label.ljust(lw) + "  " + "  ".join(col[i].rjust(w)
                                                       for col, w in zip(cols, widths)))
    lines.append("signals: " + "; ".join(f"{k}: {v}" for k, v in many[0]["signals"].items()))
    return "\n".join(lines)
