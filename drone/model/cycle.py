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


def motor_voltage_factor(v: float, table_v: float, exponent: float) -> float:
    """Steady rotor speed at terminal voltage v over the table's at table_v: (v / table_v) **
    exponent (1 for a DC motor driven straight from the battery; drone.model.parameters:
    motor_voltage_exponent, fitted to real hovers); 0 without voltage."""
    if v <= 0.0:
        return 0.0
    return (v / table_v) ** exponent


def motors_advance(cmd: Vec, armed: int, v: float, tab_cmd: Vec, tab_hz: Vec, tab_thrust: Vec,
                   n: int, lo: float, hi: float, table_v: float, v_exp: float, a: float, m: float,
                   omega: Out, thrust: Out) -> None:
    """Hold four commands for one period at terminal voltage v: omega (rad/s, unsigned) to the
    period's end, thrust the mean thrusts (N) over it (drone.model.motors: a = exp(-h/tau),
    m = (tau/h)(1 - a); steady speed ~ (v / table_v) ** v_exp)."""
    f = motor_voltage_factor(v, table_v, v_exp)
    for i in range(4):
        c = motor_clamp(cmd[i], armed, lo, hi)
        w_ss = 0.0 if c <= 0.0 else rotor_speed(tab_cmd, tab_hz, n, c) * f
        d = omega[i] - w_ss
        thrust[i] = thrust_for_rotor_speed(tab_hz, tab_thrust, n, w_ss + d * m)
        omega[i] = w_ss + d * a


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


def battery_terminal(ocv: float, current: float, r_ohm: float, vp: float) -> float:
    """Terminal voltage (V) under a current with the polarization voltage vp, never negative."""
    v = ocv - current * r_ohm - vp
    return v if v > 0.0 else 0.0


def battery_voltage(soc: float, current: float, vp: float, curve_soc: Vec, curve_shape: Vec,
                    n: int, v_empty: float, v_full: float, r_ohm: float) -> float:
    """Terminal voltage (V) at a state of charge under a current and polarization vp."""
    return battery_terminal(battery_ocv(soc, curve_soc, curve_shape, n, v_empty, v_full),
                            current, r_ohm, vp)


def battery_polarization(vp: float, current: float, rp_ohm: float, a: float) -> float:
    """The polarization voltage (V) after a period of constant current: the RC branch of the
    Thevenin model, vp -> I Rp with time constant tau (a = exp(-h / tau)), in closed form."""
    target = current * rp_ohm
    return target + (vp - target) * a


# The battery gauge of the Parrot firmware (HAL_vbat_SI: float V, uint32 %; its formula is in
# Parrot's closed HAL, not in RSE's sources): the voltage in steps of its ADC and the percentage
# linear from 3.0 V (0 %) to 3.8 V (100 %), truncated. Found from every (V, %) pair of the
# provided real flights: of the linear rules (0 % and 100 % voltages on a 0.5 mV grid, truncated
# or rounded) only this one and 3.004 / 3.804 V rounded reproduce all of them; tests/test_power.py
# checks it against every pair.
GAUGE_LSB_V = 0.004678  # V per ADC step: every logged voltage is a whole multiple of it
GAUGE_V_EMPTY = 3.0  # V at 0 %
GAUGE_V_FULL = 3.8  # V at 100 %


def battery_gauge_v(v: float) -> float:
    """The firmware's battery voltage reading (V) of a terminal voltage: whole ADC steps."""
    return math.floor(v / GAUGE_LSB_V + 0.5) * GAUGE_LSB_V


def battery_gauge_pct(v: float) -> float:
    """The firmware's battery percentage of its voltage reading v: linear over
    [GAUGE_V_EMPTY, GAUGE_V_FULL], truncated to a whole percent, 0 .. 100."""
    x = math.floor((v - GAUGE_V_EMPTY) / (GAUGE_V_FULL - GAUGE_V_EMPTY) * 100.0)
    return 0.0 if x < 0.0 else (100.0 if x > 100.0 else x)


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


def ground_effect_on(kin: Vec, enabled: int, ceiling_m: float) -> int:
    """Whether ground effect is evaluated this period (the rays cast): on, and the CoG below
    the height where its gain is < 1e-4."""
    return 1 if (enabled and kin[K_ALT] < ceiling_m) else 0


def controls(thrust: Vec, gain: Vec, ge: Vec, turb: Vec, spin: Vec, omega: Vec, prop_w: Vec,
             prop_izz: float, h: float, ctrl: Out) -> None:
    """MuJoCo's eight controls: thrust_i (mean thrust x motor gain x ground effect x the
    rotor's inflow turbulence factor, rotor_turbulence) and spin_i, the torque
    I_p (w_end - w_now) / h that brings propeller i (now at prop_w[i]) to the motor model's
    end-of-period speed (drone.model.plant's docstring: nothing counted twice)."""
    c = prop_izz / h
    for i in range(4):
        ctrl[i] = thrust[i] * gain[i] * ge[i] * turb[i]
    for i in range(4):
        ctrl[4 + i] = c * (spin[i] * omega[i] - prop_w[i])


def frd_to_world(s: Vec, v: Vec, out: Out) -> None:
    """A firmware-axes vector in MuJoCo's axes (s: drone.frames.FRD_SIGNS; T is its own
    inverse): the gusts' air velocity for the drag."""
    for i in range(3):
        out[i] = s[i] * v[i]


def drag_wrench(kin: Vec, wind: Vec, c_xy: float, c_z: float, f: Out) -> None:
    """Linear drag on the air-relative CoG velocity (wind: the air's velocity, MuJoCo world),
    as the wrench at the body's CoM (with the moment that moves it to the drone's CoG, so drag
    alone never pitches the drone): MuJoCo's xfrc_applied row."""
    fx = -c_xy * (kin[K_VX] - wind[0])
    fy = -c_xy * (kin[K_VY] - wind[1])
    fz = -c_z * (kin[K_VZ] - wind[2])
    rx, ry, rz = kin[K_SUBX], kin[K_SUBY], kin[K_SUBZ]
    f[0] = fx
    f[1] = fy
    f[2] = fz
    f[3] = ry * fz - rz * fy
    f[4] = rz * fx - rx * fz
    f[5] = rx * fy - ry * fx


# --- one control period ----------------------------------------------------------------------
# the motors' constants (MotorBank.engine_state "mot") and the battery's ("bat"), in this order
MOT = ("table_v", "cmd_min", "cmd_max", "mot_a", "mot_m", "v_exp")
(M_TABLE_V, M_CMD_MIN, M_CMD_MAX, M_A, M_M, M_V_EXP) = range(len(MOT))
# bat_a: exp(-h / tau_p) of the polarization over one control period
BAT = ("cap_ah", "v_full", "v_empty", "r_ohm", "i_hover", "i_elec", "t_hover", "rp_ohm", "bat_a")
(B_CAP_AH, B_V_FULL, B_V_EMPTY, B_R_OHM, B_I_HOVER, B_I_ELEC, B_T_HOVER, B_RP_OHM,
 B_A) = range(len(BAT))
# state of charge 0..1, current of the last period A, polarization voltage V
BAT_STATE = ("soc", "current", "vp")
(BS_SOC, BS_CURRENT, BS_VP) = range(len(BAT_STATE))


def pack_voltage(bat_state: Vec, bat: Vec, curve_soc: Vec, curve_shape: Vec, n: int) -> float:
    """The battery's terminal voltage (V) in its present state (BAT_STATE) under its constants."""
    return battery_voltage(bat_state[BS_SOC], bat_state[BS_CURRENT], bat_state[BS_VP],
                           curve_soc, curve_shape, n, bat[B_V_EMPTY], bat[B_V_FULL],
                           bat[B_R_OHM])


def plant_period(cmd: Vec, armed: int, h: float, kin: Vec, ge: Vec, prop_w: Vec, wind: Vec,
                 turb: Vec, mot: Vec, tab_cmd: Vec, tab_hz: Vec, tab_thrust: Vec, n_tab: int,
                 bat: Vec,
                 curve_soc: Vec, curve_shape: Vec, n_curve: int, gain: Vec, spin: Vec,
                 prop_izz: float, drag: int, c_xy: float, c_z: float, omega: Out,
                 bat_state: Out, thrust: Out, ctrl: Out, xfrc: Out) -> None:
    """The plant over one control period of h seconds, in this order: the motors at the
    battery's terminal voltage (before this period's draw), the battery's discharge, MuJoCo's
    controls (with the ground-effect gains ge of the rays cast down from the rotors), the drag
    wrench. kin: kinematics() of the period's start; prop_w: the propellers' hinge speeds;
    wind: the gusts' air velocity (MuJoCo world); turb: the rotors' inflow turbulence factors
    (rotor_turbulence)."""
    v = pack_voltage(bat_state, bat, curve_soc, curve_shape, n_curve)
    motors_advance(cmd, armed, v, tab_cmd, tab_hz, tab_thrust, n_tab, mot[M_CMD_MIN],
                   mot[M_CMD_MAX], mot[M_TABLE_V], mot[M_V_EXP], mot[M_A], mot[M_M], omega,
                   thrust)
    bat_state[BS_CURRENT] = battery_current(thrust, bat[B_I_HOVER], bat[B_I_ELEC],
                                            bat[B_T_HOVER])
    bat_state[BS_SOC] = battery_soc_after(bat_state[BS_SOC], bat_state[BS_CURRENT], h,
                                          bat[B_CAP_AH])
    bat_state[BS_VP] = battery_polarization(bat_state[BS_VP], bat_state[BS_CURRENT],
                                            bat[B_RP_OHM], bat[B_A])
    controls(thrust, gain, ge, turb, spin, omega, prop_w, prop_izz, h, ctrl)
    if drag:
        drag_wrench(kin, wind, c_xy, c_z, xfrc)


# --- Dryden gusts ----------------------------------------------------------------------------
# u: the longitudinal filter (a, l, c); lat, ver: the second-order ones (Ad 2x2 row-major,
# L lower-triangular l00 l10 l11, C c0 c1); x: xu, xv0, xv1, xw0, xw1 (drone.wind)
def dryden_output(u: Vec, lat: Vec, ver: Vec, x: Vec, out: Out) -> None:
    """The gust (m/s, world FRD axes) of the filters' state x."""
    out[0] = u[2] * x[0]
    out[1] = lat[7] * x[1] + lat[8] * x[2]
    out[2] = ver[7] * x[3] + ver[8] * x[4]


def dryden_step(u: Vec, lat: Vec, ver: Vec, x: Out, n: Vec, out: Out) -> None:
    """Advance the three filters by one step on the normals n (5) and give the new gust."""
    x[0] = u[0] * x[0] + u[1] * n[0]
    v0, v1 = x[1], x[2]
    x[1] = lat[0] * v0 + lat[1] * v1 + lat[4] * n[1]
    x[2] = lat[2] * v0 + lat[3] * v1 + lat[5] * n[1] + lat[6] * n[2]
    w0, w1 = x[3], x[4]
    x[3] = ver[0] * w0 + ver[1] * w1 + ver[4] * n[3]
    x[4] = ver[2] * w0 + ver[3] * w1 + ver[5] * n[3] + ver[6] * n[4]
    dryden_output(u, lat, ver, x, out)


# --- sensors ---------------------------------------------------------------------------------
def quant_sat(x: float, lsb: float, r: float) -> float:
    """Quantized to lsb (> 0), then saturated to [-r, r]."""
    if lsb > 0.0:
        x = math.floor(x / lsb + 0.5) * lsb
    return r if x > r else (-r if x < -r else x)


# --- kinematics and truth ----------------------------------------------------------------------
# kinematics() output: CoG offset r and CoG velocity in the world, body rates (FLU), the drag
# moment arm (body CoM -> whole-drone CoM, world), the CoG height
KIN = ("rx", "ry", "rz", "vx", "vy", "vz", "wl0", "wl1", "wl2", "subx", "suby", "subz", "alt")
(K_RX, K_RY, K_RZ, K_VX, K_VY, K_VZ, K_WL0, K_WL1, K_WL2, K_SUBX, K_SUBY, K_SUBZ,
 K_ALT) = range(len(KIN))

# The truth vector (drone.signals.Truth's fields, rotor speeds w1..w4 signed by spin, the
# propellers' hinge angles a1..a4) and the CoG in MuJoCo's world (the log's /truth/pose)
TRUTH = ("t_s", "x_m", "y_m", "alt_m", "vx_m_s", "vy_m_s", "vz_m_s", "roll_rad", "pitch_rad",
         "yaw_rad", "qw", "qx", "qy", "qz", "p_rad_s", "q_rad_s", "r_rad_s", "fx_m_s2",
         "fy_m_s2", "fz_m_s2", "sonar_range_m", "battery_v", "battery_soc", "w1", "w2", "w3",
         "w4", "tilt_rad", "a1", "a2", "a3", "a4", "world_x_m", "world_y_m", "world_z_m")
(T_T_S, T_X_M, T_Y_M, T_ALT_M, T_VX_M_S, T_VY_M_S, T_VZ_M_S, T_ROLL_RAD, T_PITCH_RAD,
 T_YAW_RAD, T_QW, T_QX, T_QY, T_QZ, T_P_RAD_S, T_Q_RAD_S, T_R_RAD_S, T_FX_M_S2, T_FY_M_S2,
 T_FZ_M_S2, T_SONAR_RANGE_M, T_BATTERY_V, T_BATTERY_SOC, T_W1, T_W2, T_W3, T_W4, T_TILT_RAD,
 T_A1, T_A2, T_A3, T_A4, T_WORLD_X_M, T_WORLD_Y_M, T_WORLD_Z_M) = range(len(TRUTH))
assert all(globals()[f"T_{n.upper()}"] == i for i, n in enumerate(TRUTH))


def kinematics(qp: Vec, qv: Vec, com: Vec, sub: Vec, k: Out) -> None:
    """Root pose qp (x y z w x y z) and twist qv (world linear, body angular) -> KIN."""
    w, x, y, z = qp[3], qp[4], qp[5], qp[6]
    r00 = 1 - 2 * (y * y + z * z)  # R(q): body in the world
    r01 = 2 * (x * y - w * z)
    r02 = 2 * (x * z + w * y)
    r10 = 2 * (x * y + w * z)
    r11 = 1 - 2 * (x * x + z * z)
    r12 = 2 * (y * z - w * x)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    cx, cy, cz = com[0], com[1], com[2]  # CoG in the body frame
    rx = r00 * cx + r01 * cy + r02 * cz
    ry = r10 * cx + r11 * cy + r12 * cz
    rz = r20 * cx + r21 * cy + r22 * cz
    sx, sy, sz = sub[0], sub[1], sub[2]  # body CoM -> subtree CoM, body frame
    k[K_SUBX] = r00 * sx + r01 * sy + r02 * sz
    k[K_SUBY] = r10 * sx + r11 * sy + r12 * sz
    k[K_SUBZ] = r20 * sx + r21 * sy + r22 * sz
    wl0, wl1, wl2 = qv[3], qv[4], qv[5]  # body-frame angular velocity
    ox = r00 * wl0 + r01 * wl1 + r02 * wl2  # in the world, for v_cog = v_origin + omega x r
    oy = r10 * wl0 + r11 * wl1 + r12 * wl2
    oz = r20 * wl0 + r21 * wl1 + r22 * wl2
    k[K_RX] = rx
    k[K_RY] = ry
    k[K_RZ] = rz
    k[K_VX] = qv[0] + oy * rz - oz * ry
    k[K_VY] = qv[1] + oz * rx - ox * rz
    k[K_VZ] = qv[2] + ox * ry - oy * rx
    k[K_WL0] = wl0
    k[K_WL1] = wl1
    k[K_WL2] = wl2
    k[K_ALT] = qp[2] + rz


def clamp1(s: float) -> float:
    return 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)


def truth(t: float, qp: Vec, k: Vec, sd: Vec, acc: int, sonar: int, s: Vec, battery_v: float,
          soc: float, spin: Vec, omega: Vec, ang: Vec, T: Out) -> None:
    """The truth vector TRUTH in firmware axes: s = drone.frames.FRD_SIGNS, the sign each MuJoCo
    axis takes (quaternion (w, x, y, z) -> (w, s0 x, s1 y, s2 z)); sd: MuJoCo's sensordata;
    ang: the propellers' hinge angles (rad, MuJoCo's qpos: about body up, FLU)."""
    w, x, y, z = qp[3], qp[4], qp[5], qp[6]
    T[T_T_S] = t
    T[T_X_M] = s[0] * (qp[0] + k[K_RX])
    T[T_Y_M] = s[1] * (qp[1] + k[K_RY])
    T[T_ALT_M] = -(s[2] * (qp[2] + k[K_RZ]))  # altitude: up, the NED z negated
    T[T_VX_M_S] = s[0] * k[K_VX]
    T[T_VY_M_S] = s[1] * k[K_VY]
    T[T_VZ_M_S] = s[2] * k[K_VZ]
    fx, fy, fz = s[0] * x, s[1] * y, s[2] * z  # the FRD quaternion's vector part, ZYX angles
    T[T_ROLL_RAD] = math.atan2(2.0 * (w * fx + fy * fz), 1.0 - 2.0 * (fx * fx + fy * fy))
    T[T_PITCH_RAD] = math.asin(clamp1(2.0 * (w * fy - fz * fx)))
    T[T_YAW_RAD] = math.atan2(2.0 * (w * fz + fx * fy), 1.0 - 2.0 * (fy * fy + fz * fz))
    T[T_QW] = w
    T[T_QX] = x
    T[T_QY] = y
    T[T_QZ] = z
    T[T_P_RAD_S] = s[0] * k[K_WL0]
    T[T_Q_RAD_S] = s[1] * k[K_WL1]
    T[T_R_RAD_S] = s[2] * k[K_WL2]
    T[T_FX_M_S2] = s[0] * sd[acc]
    T[T_FY_M_S2] = s[1] * sd[acc + 1]
    T[T_FZ_M_S2] = s[2] * sd[acc + 2]
    r = sd[sonar]
    T[T_SONAR_RANGE_M] = r if r >= 0.0 else math.inf
    T[T_BATTERY_V] = battery_v
    T[T_BATTERY_SOC] = soc
    for i in range(4):
        T[T_W1 + i] = spin[i] * omega[i]
    T[T_TILT_RAD] = math.acos(clamp1(1.0 - 2.0 * (x * x + y * y)))
    for i in range(4):
        T[T_A1 + i] = ang[i]
    T[T_WORLD_X_M] = qp[0] + k[K_RX]
    T[T_WORLD_Y_M] = qp[1] + k[K_RY]
    T[T_WORLD_Z_M] = qp[2] + k[K_RZ]


# --- the rotors' inflow turbulence ---------------------------------------------------------
# c: sigma (relative thrust std), a = exp(-h / tau), sqrt(1 - a^2); x: the four unit processes.
# One row of the air's normals (drone.wind): the gusts' AIR_GUST_COLS, then the four rotors'
AIR_GUST_COLS = 5  # the Dryden filters': u, lateral (2), vertical (2)
AIR_COLS = AIR_GUST_COLS + 4


def rotor_turbulence(c: Vec, x: Out, n: Vec, out: Out) -> None:
    """Each rotor's thrust factor for this period, out[i] = 1 + sigma x_i, then the unit
    first-order Gauss-Markov processes x_i advance one period on the rotors' normals of the
    air's row n (n[AIR_GUST_COLS + i]): the air a
    hovering rotor draws in is turbulent (indoors, much of it the drone's own recirculating
    wake), and at the induced velocity of a 68 g drone's rotor (~4.5 m/s) a few cm/s of inflow
    change the thrust by a percent; rotor-sized eddies, so the four are independent. Sampled
    exactly at the period (x <- a x + sqrt(1 - a^2) n)."""
    for i in range(4):
        out[i] = 1.0 + c[0] * x[i]
        x[i] = c[1] * x[i] + c[2] * n[AIR_GUST_COLS + i]


# --- sensors ---------------------------------------------------------------------------------
# sensor constants (Sensors.engine_state "sens", in this order) and state
SENS = ("alsb", "glsb", "ar", "gr", "smin", "smax", "junk", "junk_std", "flow_dt", "flow_std",
        "flow_min", "flow_max", "sonar_std", "drop", "p0", "grad", "p_std", "p_dead", "stuck_s",
        "vib_ax", "vib_ay", "vib_az", "vib_gx", "vib_gy", "vib_gz", "dlpf_w", "drift", "drift_tau",
        "ping_dt", "echo_p", "miss_p", "burst_p", "burst_stay", "fault_k",
        "ph_c1", "ph_c2", "ph_c3", "ph_c4", "ph_s1", "ph_s2", "ph_s3", "ph_s4",
        "arm_c1", "arm_c2", "arm_c3", "arm_c4", "arm_s1", "arm_s2", "arm_s3", "arm_s4")
(S_ALSB, S_GLSB, S_AR, S_GR, S_SMIN, S_SMAX, S_JUNK, S_JUNK_STD, S_FLOW_DT, S_FLOW_STD,
 S_FLOW_MIN, S_FLOW_MAX, S_SONAR_STD, S_DROP, S_P0, S_GRAD, S_P_STD, S_P_DEAD,
 S_STUCK_S, S_VIB_AX, S_VIB_AY, S_VIB_AZ, S_VIB_GX, S_VIB_GY, S_VIB_GZ, S_DLPF_W, S_DRIFT,
 S_DRIFT_TAU,
 S_PING_DT, S_ECHO_P, S_MISS_P, S_BURST_P, S_BURST_STAY, S_FAULT_K, S_PH_C1, S_PH_C2, S_PH_C3,
 S_PH_C4,
 S_PH_S1, S_PH_S2, S_PH_S3, S_PH_S4, S_ARM_C1, S_ARM_C2, S_ARM_C3, S_ARM_C4, S_ARM_S1,
 S_ARM_S2, S_ARM_S3, S_ARM_S4) = range(len(SENS))
# ph_c/ph_s: cos, sin of each propeller's axial-imbalance phase (drawn per flight); arm_c/arm_s:
# cos, sin of each rotor arm's direction in the body (FLU, drone.model.drone_model)
SENS_STATE = ("held", "has_held", "flow_next", "drift_z", "drift_t", "ping_next", "ping",
              "burst")
#   sonar's last reading (and whether one was taken), sim time of the next optical-flow frame,
#   the gyro z bias's drift (rad/s, FRD) and the time it was last advanced, sim time of the
#   next sonar ping, the last ping's range, whether the sonar is in a no-echo burst (0/1)
(ST_HELD, ST_HAS_HELD, ST_FLOW_NEXT, ST_DRIFT_Z, ST_DRIFT_T, ST_PING_NEXT, ST_PING,
 ST_BURST) = range(len(SENS_STATE))
# One noise row (drone.sensors draws them, the kernel takes them in chunks): the channels, and
# those drawn uniform in [0, 1) (all others standard normal)
NOISE = ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "sonar", "junk", "pressure",
         "dropout", "flow_x", "flow_y", "drift_z", "echo", "echo_range", "miss", "burst")
(N_ACC_X, N_ACC_Y, N_ACC_Z, N_GYRO_X, N_GYRO_Y, N_GYRO_Z, N_SONAR, N_JUNK, N_PRESSURE,
 N_DROPOUT, N_FLOW_X, N_FLOW_Y, N_DRIFT_Z, N_ECHO, N_ECHO_RANGE, N_MISS,
 N_BURST) = range(len(NOISE))
NOISE_UNIFORM = ("dropout", "echo", "echo_range", "miss", "burst")
# the noise row of ideal sensors: normals 0, uniforms 1 (no event fires)
NOISE_IDEAL = tuple(1.0 if name in NOISE_UNIFORM else 0.0 for name in NOISE)


def sonar_ping(r: float, n: Vec, c: Vec, st: Out) -> float:
    """One ping's reading of the true slant range r (m): junk below the minimum range, 0 beyond
    the maximum (no echo); in range the range plus noise, or, with probability echo_p, a late
    (multipath) echo from anywhere between r and the maximum range. A no-echo burst (reads 0)
    starts with probability burst_p per ping and goes on with probability burst_stay. Both
    fault probabilities are those at 1 m, times (r / 1 m) ** fault_k: the direct echo weakens
    with range (the real flights' faults come above 0.9 m)."""
    g = 1.0
    if c[S_FAULT_K] != 0.0 and r > 0.0 and math.isfinite(r):
        g = r ** c[S_FAULT_K]
    if st[ST_BURST] > 0.5:
        st[ST_BURST] = 1.0 if n[N_BURST] < c[S_BURST_STAY] else 0.0
    elif n[N_BURST] < c[S_BURST_P] * g:
        st[ST_BURST] = 1.0
    if st[ST_BURST] > 0.5:
        return 0.0
    if r < c[S_SMIN]:
        return c[S_JUNK] + c[S_JUNK_STD] * n[N_JUNK]
    if r > c[S_SMAX] or not math.isfinite(r):
        return 0.0
    if n[N_ECHO] < c[S_ECHO_P] * g:
        return r + (c[S_SMAX] - r) * n[N_ECHO_RANGE]
    return r + c[S_SONAR_STD] * n[N_SONAR]


def rotor_vibration(T: Vec, c: Vec, v: Out) -> None:
    """The rotors' synchronous vibration as the IMU reports it (v: acc x y z m/s^2, gyro x y z
    rad/s, FRD), at this instant. Rotor i at hinge angle a (rad, about body up) and speed w
    (rad/s) shakes the airframe once per turn with forces ~ w^2: its mass imbalance turns with
    it (in-plane, FLU (cos a, sin a)), its axial (thrust) imbalance ~ cos(a + ph_i), ph_i the
    propeller's own phase. The torques they exert at the rotor's arm (direction b_i) drive
    rates that lag a quarter turn, amplitude ~ w^2 / w: roll and pitch from the axial force
    (sign of the arm's y, x), yaw from the in-plane one (r x F ~ sin(a - b_i)). Each passes
    the MPU6050's low-pass H(f) = 1 / (1 + j f / f_c) at the rotor's frequency
    (dlpf_w = 2 pi f_c) and is read at this instant: the 200 Hz sampling folds it (a 290 Hz
    rotor shows at 90 Hz). Then scaled by the vib_* coefficients."""
    for j in range(6):
        v[j] = 0.0
    for i in range(4):
        w = abs(T[T_W1 + i])
        if w > 0.0:
            x = w / c[S_DLPF_W]
            k = 1.0 / (1.0 + x * x)
            ca = math.cos(T[T_A1 + i])
            sa = math.sin(T[T_A1 + i])
            cz = ca * c[S_PH_C1 + i] - sa * c[S_PH_S1 + i]  # axial: cos, sin of a + ph_i
            sz = sa * c[S_PH_C1 + i] + ca * c[S_PH_S1 + i]
            cb = ca * c[S_ARM_C1 + i] + sa * c[S_ARM_S1 + i]  # yaw torque: cos, sin of a - b_i
            sb = sa * c[S_ARM_C1 + i] - ca * c[S_ARM_S1 + i]
            f = w * w
            v[0] += f * (k * (ca + x * sa))  # filtered cos a
            v[1] -= f * (k * (sa - x * ca))  # filtered sin a; FRD y = -FLU y
            v[2] += f * (k * (cz + x * sz))
            zs = w * (k * (sz - x * cz))  # the axial torque's rate: filtered sin(a + ph_i)
            v[3] += zs if c[S_ARM_S1 + i] > 0.0 else -zs  # roll ~ arm y
            v[4] += zs if c[S_ARM_C1 + i] > 0.0 else -zs  # FRD pitch ~ arm x
            v[5] += w * (k * (cb + x * sb))  # FRD yaw: -(rate ~ -cos(a - b_i))
    v[0] *= c[S_VIB_AX]
    v[1] *= c[S_VIB_AY]
    v[2] *= c[S_VIB_AZ]
    v[3] *= c[S_VIB_GX]
    v[4] *= c[S_VIB_GY]
    v[5] *= c[S_VIB_GZ]


def gyro_drift(t: float, n: Vec, c: Vec, st: Out) -> None:
    """Advance the gyro z bias's drift to time t: a first-order Gauss-Markov process from 0 at
    power-up, stationary std `drift` (rad/s), correlation time `drift_tau` (s), sampled
    exactly over any step (x <- a x + drift sqrt(1 - a^2) n, a = exp(-dt / drift_tau))."""
    dt = t - st[ST_DRIFT_T]
    if dt > 0.0:
        a = math.exp(-dt / c[S_DRIFT_TAU])
        st[ST_DRIFT_Z] = a * st[ST_DRIFT_Z] + c[S_DRIFT] * math.sqrt(1.0 - a * a) * n[N_DRIFT_Z]
        st[ST_DRIFT_T] = t


def measure(T: Vec, n: Vec, bias: Vec, std: Vec, c: Vec, st: Out, out: Out) -> None:
    """The readings (SensorReadings order) of the truth T at this instant, with noise row n
    (NOISE). The sonar pings every ping_dt seconds and reads its last ping in between."""
    t = T[T_T_S]
    if t + 1e-9 >= st[ST_PING_NEXT]:  # a new ping
        st[ST_PING_NEXT] += c[S_PING_DT]
        if not n[N_MISS] < c[S_MISS_P]:  # (a missed ping leaves the last reading)
            st[ST_PING] = sonar_ping(T[T_SONAR_RANGE_M], n, c, st)
    sonar = st[ST_PING]
    if n[N_DROPOUT] < c[S_DROP]:
        sonar = 0.0
    if 0.0 <= c[S_STUCK_S] <= t and st[ST_HAS_HELD] > 0.5:
        sonar = st[ST_HELD]
    else:
        st[ST_HELD] = sonar
        st[ST_HAS_HELD] = 1.0
    pressure = 0.0 if c[S_P_DEAD] > 0.5 else (
        c[S_P0] - c[S_GRAD] * T[T_ALT_M] + c[S_P_STD] * n[N_PRESSURE])
    fvx = 0.0
    fvy = 0.0
    fvalid = 0.0
    if t + 1e-9 >= st[ST_FLOW_NEXT]:  # a new camera frame
        st[ST_FLOW_NEXT] += c[S_FLOW_DT]
        height = T[T_SONAR_RANGE_M] * math.cos(T[T_TILT_RAD])
        if c[S_FLOW_MIN] <= height <= c[S_FLOW_MAX]:
            cr, sr = math.cos(T[T_ROLL_RAD]), math.sin(T[T_ROLL_RAD])
            cp, sp = math.cos(T[T_PITCH_RAD]), math.sin(T[T_PITCH_RAD])
            cy, sy = math.cos(T[T_YAW_RAD]), math.sin(T[T_YAW_RAD])
            vx, vy, vz = T[T_VX_M_S], T[T_VY_M_S], T[T_VZ_M_S]
            bx = cp * cy * vx + cp * sy * vy - sp * vz  # world velocity in body x, y
            by = (sr * sp * cy - cr * sy) * vx + (sr * sp * sy + cr * cy) * vy + sr * cp * vz
            fvx = bx + c[S_FLOW_STD] * n[N_FLOW_X]
            fvy = by + c[S_FLOW_STD] * n[N_FLOW_Y]
            fvalid = 1.0
    gyro_drift(t, n, c, st)
    rotor_vibration(T, c, out)  # out[0:6] holds the vibration until each reading replaces it
    out[0] = quant_sat(T[T_FX_M_S2] + bias[0] + std[0] * n[N_ACC_X] + out[0], c[S_ALSB], c[S_AR])
    out[1] = quant_sat(T[T_FY_M_S2] + bias[1] + std[1] * n[N_ACC_Y] + out[1], c[S_ALSB], c[S_AR])
    out[2] = quant_sat(T[T_FZ_M_S2] + bias[2] + std[2] * n[N_ACC_Z] + out[2], c[S_ALSB], c[S_AR])
    out[3] = quant_sat(T[T_P_RAD_S] + bias[3] + std[3] * n[N_GYRO_X] + out[3], c[S_GLSB], c[S_GR])
    out[4] = quant_sat(T[T_Q_RAD_S] + bias[4] + std[4] * n[N_GYRO_Y] + out[4], c[S_GLSB], c[S_GR])
    out[5] = quant_sat(T[T_R_RAD_S] + bias[5] + st[ST_DRIFT_Z] + std[5] * n[N_GYRO_Z] + out[5],
                       c[S_GLSB], c[S_GR])
    out[6] = sonar
    out[7] = pressure
    out[8] = battery_gauge_v(T[T_BATTERY_V])
    out[9] = battery_gauge_pct(out[8])
    out[10] = fvx
    out[11] = fvy
    out[12] = fvalid


def state_finite(qpos: Vec, nq: int, qvel: Vec, nv: int) -> int:
    """1 while the sum of MuJoCo's qpos and qvel is finite, else 0: a non-finite state is never
    stepped (MuJoCo 4.1 can crash in its collision code on one) and ends the flight."""
    s = 0.0
    for i in range(nq):
        s += qpos[i]
    for i in range(nv):
        s += qvel[i]
    return 1 if math.isfinite(s) else 0


def contact_free(z_m: float, free_z_m: float) -> int:
    """1 when no contact can occur in the next physics step: the drone's body origin (world z,
    m) is above `free_z_m` (`drone.model.plant.contact_free_height`: above it no collision
    geom of the drone is within MuJoCo's contact margin of any other), so the step may skip
    collision detection and give the same state bit for bit; else 0."""
    return 1 if z_m > free_z_m else 0


def step_flags(i: int, n: int, base: int, sensor_off: int, z_m: float, free_z_m: float,
               free_flags: int) -> int:
    """MuJoCo's disable flags for physics step i of a control period's n: its sensors only in
    the last step (they are read once per period; the state is the same either way), and
    `free_flags` added where no contact can occur (contact_free)."""
    f = base | sensor_off if i < n - 1 else base
    if contact_free(z_m, free_z_m):
        f = f | free_flags
    return f


KERNEL_FUNCTIONS = (state_finite, contact_free, step_flags, table_interp, rotor_speed, thrust_for_rotor_speed,
                    motor_clamp, battery_ocv,
                    motor_voltage_factor, battery_polarization, battery_gauge_v, battery_gauge_pct,
                    battery_terminal, battery_current, battery_soc_after, ground_effect_gain,
                    ray_gain, dryden_output, dryden_step, rotor_turbulence, quant_sat, kinematics,
                    clamp1, truth,
                    sonar_ping, rotor_vibration, gyro_drift, measure,
                    motors_advance, battery_voltage, ground_effect_on, controls, drag_wrench,
                    frd_to_world, pack_voltage, plant_period)
