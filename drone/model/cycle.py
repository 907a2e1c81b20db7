"""The plant's per-cycle computations, written once: plain functions of floats that the Python
engine calls (through `Plant`, `MotorBank`, `Battery`, `ThrustTable`, `drone.wind`,
`drone.sensors`) and that `firmware_gen.pyc` translates into the C flight kernel, so both engines
run the same source (tests/test_kernel.py checks whole flights bit for bit).

The subset (see firmware_gen.pyc): annotated parameters (float, int, Vec: a read-only sequence,
Out: a written one), no objects, no numpy; `bisect.bisect_right(xs, x, 0, n)` and `math.*`.
A function added to `KERNEL_FUNCTIONS` is compiled into the kernel; keep an expression's
operation order when moving one here (it is the rounding order)."""

from __future__ import annotations

import bisect
import math
from typing import Sequence

Vec = Sequence[float]  # annotation: a read-only sequence of floats (C: const double *)
Out = list  # annotation: a written sequence of floats (C: double *)


# --- tables ----------------------------------------------------------------------------------
def table_interp(xs: Vec, ys: Vec, n: int, x: float) -> float:
    """Piecewise-linear y(x) through the first n rows, end segments extended (ops.interp)."""
    i = bisect.bisect_right(xs, x, 0, n)
    i = 1 if i < 1 else (n - 1 if i > n - 1 else i)
    return ys[i - 1] + (ys[i] - ys[i - 1]) * (x - xs[i - 1]) / (xs[i] - xs[i - 1])


def rotor_speed(cmd: Vec, hz: Vec, n: int, command: float) -> float:
    """Steady rotor speed (rad/s) at a command, at the table's voltage; below the first row the
    speed falls linearly to 0 at command 0."""
    if command <= 0.0:
        return 0.0
    if command < cmd[0]:
        f = hz[0] * command / cmd[0]
    else:
        f = table_interp(cmd, hz, n, command)
    return 2.0 * math.pi * f


def thrust_for_rotor_speed(hz: Vec, thrust: Vec, n: int, omega: float) -> float:
    """Thrust (N) of a rotor at |omega| (rad/s), by the table's thrust-speed pairs; below the
    first row thrust ~ speed^2."""
    f = abs(omega) / (2.0 * math.pi)
    if f <= 0.0:
        return 0.0
    if f < hz[0]:
        return thrust[0] * (f / hz[0]) ** 2
    v = table_interp(hz, thrust, n, f)
    return v if v > 0.0 else 0.0


# --- motors ----------------------------------------------------------------------------------
def motor_clamp(command: float, armed: int, lo: float, hi: float) -> float:
    """Firmware rule: [lo, hi] when armed (NaN: lo), 0 when disarmed."""
    if not armed:
        return 0.0
    if command != command:
        return lo
    return lo if command < lo else (hi if command > hi else command)


# --- battery ---------------------------------------------------------------------------------
def battery_ocv(soc: float, curve_soc: Vec, curve_shape: Vec, n: int, v_empty: float,
                v_full: float) -> float:
    """Open-circuit voltage (V) at a state of charge (clamped to [0, 1])."""
    s = 0.0 if soc < 0.0 else (1.0 if soc > 1.0 else soc)
    i = bisect.bisect_right(curve_soc, s, 0, n)
    i = 1 if i < 1 else (n - 1 if i > n - 1 else i)
    f = curve_shape[i - 1] + (curve_shape[i] - curve_shape[i - 1]) * (s - curve_soc[i - 1]) / (
        curve_soc[i] - curve_soc[i - 1])
    return v_empty + (v_full - v_empty) * f


def battery_terminal(ocv: float, current: float, r_ohm: float) -> float:
    """Terminal voltage (V) under a current, never negative."""
    v = ocv - current * r_ohm
    return v if v > 0.0 else 0.0


def battery_current(thrusts: Vec, i_hover: float, i_elec: float, t_hover: float) -> float:
    """Current (A) of four motor thrusts: momentum-theory power ~ T^1.5 per motor plus the
    electronics."""
    per_motor = (i_hover - i_elec) / 4.0
    inv = 1.0 / t_hover
    i = i_elec
    for k in range(4):
        if thrusts[k] > 0.0:
            x = thrusts[k] * inv
            i += per_motor * x * x ** 0.5
    return i


def battery_soc_after(soc: float, current: float, h: float, cap_ah: float) -> float:
    """State of charge after drawing `current` for h seconds."""
    s = soc - current * h / (3600.0 * cap_ah)
    return s if s > 0.0 else 0.0


# --- aerodynamics ----------------------------------------------------------------------------
def ground_effect_gain(height_m: float, radius_m: float, max_gain: float) -> float:
    """T / T_inf for a rotor `height_m` above the surface below it (drone.model.aero)."""
    if not height_m > 0.0:
        return max_gain
    r = radius_m / (4.0 * height_m)
    r2 = r * r
    if r2 >= 1.0:
        return max_gain
    g = 1.0 / (1.0 - r2)
    return max_gain if g > max_gain else g


def ray_gain(h: float, radius_m: float, max_gain: float) -> float:
    """Ground-effect gain of a rotor whose downward ray hit at distance h (< 0: nothing)."""
    return 1.0 if h < 0 else ground_effect_gain(h, radius_m, max_gain)


# --- Dryden gusts ----------------------------------------------------------------------------
def dryden_advance(x: Out, k: Vec, n1: float, n2: float) -> None:
    """One step of a second-order Dryden filter: x+ = Ad x + L n (k: Ad, L, C coefficients)."""
    x0, x1 = x[0], x[1]
    x[0] = k[0] * x0 + k[1] * x1 + k[4] * n1
    x[1] = k[2] * x0 + k[3] * x1 + k[5] * n1 + k[6] * n2


# --- sensors ---------------------------------------------------------------------------------
def quant_sat(x: float, lsb: float, r: float) -> float:
    """Quantized to lsb (> 0), then saturated to [-r, r]."""
    if lsb > 0.0:
        x = math.floor(x / lsb + 0.5) * lsb
    return r if x > r else (-r if x < -r else x)


KERNEL_FUNCTIONS = (table_interp, rotor_speed, thrust_for_rotor_speed, motor_clamp, battery_ocv,
                    battery_terminal, battery_current, battery_soc_after, ground_effect_gain,
                    ray_gain, dryden_advance, quant_sat)
