"""Flight quality figures computed from recorded arrays (numpy, after the flight)."""

from __future__ import annotations

import math

import numpy as np


def stepinfo(t: np.ndarray, y: np.ndarray, t_step: float, y_init: float, y_final: float,
             settling_threshold: float = 0.02) -> dict[str, float]:
    """MATLAB `stepinfo(y, t, yfinal, yinit)` definitions for a step applied at `t_step`.

    rise_time_s: from 10 % to 90 % of the step (y_final - y_init);
    overshoot_pct: 100 * (peak beyond y_final) / |step|, 0 if it never passes y_final;
    settling_time_s: from the step until |y - y_final| stays within `settling_threshold` * |step|;
    peak, peak_time_s. NaN where the response never reaches the level.
    """
    sel = t >= t_step
    t, y = t[sel] - t_step, y[sel]
    amp = y_final - y_init
    if len(t) == 0 or amp == 0:
        nan = math.nan
        return dict(rise_time_s=nan, overshoot_pct=nan, settling_time_s=nan, peak=nan,
                    peak_time_s=nan)
    frac = (y - y_init) / amp  # 0 at start, 1 at the target
    i10 = np.flatnonzero(frac >= 0.1)
    i90 = np.flatnonzero(frac >= 0.9)
    rise = float(t[i90[0]] - t[i10[0]]) if len(i10) and len(i90) else math.nan
    ipk = int(np.argmax(frac))
    overshoot = max(0.0, float(frac[ipk] - 1.0) * 100.0)
    outside = np.flatnonzero(np.abs(y - y_final) > settling_threshold * abs(amp))
    if len(outside) == 0:
        settle = 0.0
    elif outside[-1] + 1 < len(t):
        settle = float(t[outside[-1] + 1])
    else:
        settle = math.nan  # never settled within the record
    return dict(rise_time_s=rise, overshoot_pct=overshoot, settling_time_s=settle,
                peak=float(y_init + frac[ipk] * amp), peak_time_s=float(t[ipk]))


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan
