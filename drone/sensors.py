"""Sensors as the Rolling Spider firmware reports them: `Truth` -> `SensorReadings` at 200 Hz.

Simulation side (numpy allowed). One call of `Sensors.step(truth)` per flight-software cycle
returns the readings measured at the *previous* call: one sample of delay, as on the drone. The
first call returns its own measurement (the delay line is primed with it), so the estimator never
sees an all-zero first sample.

Axes are the firmware's body axes FRD (x forward, y right, z down): a level drone at rest reads
acc_z close to -g. `Truth` already carries the specific force and rates in FRD (converted by
`drone.frames` in the plant), so no frame conversion happens here.

Models (numbers declared once in `SENSOR_PARAMS`, with unit, range, kind and source; the
computations are drone.model.cycle's, shared with the C kernel):
  * IMU (MPU6050): white noise per axis with the std of the quiet rows of `imu_at_rest.csv`
    (drone.calibration.sensors.quiet_runs, mean removed per run), a per-flight constant bias
    drawn from the injected generator, saturation at the ranges the recording shows (+-4 g
    accelerometer, +-2000 deg/s gyro, read from its LSB steps) and quantization to those LSBs.
    On top, the rotors' synchronous vibration (cycle.rotor_vibration: each rotor's imbalance
    at its hinge angle, ~ w^2, through the DLPF, read at this instant so the sampling folds
    it; each propeller's axial phase drawn per flight) and a slow gyro z bias drift
    (cycle.gyro_drift, Gauss-Markov from power-up).
  * Sonar: pings every 1 / sonar_ping_hz s and reads its last ping in between; a ping may be
    missed (the reading held), come back late (a multipath echo, anywhere up to the maximum
    range) or fall in a no-echo burst (0); echoes and bursts more often with range (their
    probabilities at 1 m times (range / 1 m) ** sonar_fault_range_exp). Slant range along
    body +z plus noise. Below its
    minimum range the real sensor does not measure: sitting on the ground it reads ~0.438 m of
    junk (the recording's most common values are 0.4356..0.4407 m), so below `sonar_min_m`
    the reading is that junk value plus a little noise. Beyond `sonar_max_m` (no echo) and on
    a dropout it reads 0.
  * Pressure (MS5607): ground pressure minus 12.01725 Pa per metre of altitude, plus white noise
    with the quiet windows' std.
  * Battery: the firmware's gauge of the Truth's terminal voltage (drone.model.cycle:
    battery_gauge_v, battery_gauge_pct): ADC steps, and a percentage computed from the voltage.
Noise is drawn from the injected `numpy.random.Generator` in blocks of `BLOCK` samples.
"""

from __future__ import annotations

import dataclasses
import math
from operator import attrgetter

import numpy as np

from drone.frames import GRAVITY_M_S2
from drone.model import cycle
from drone.model.drone_model import rotor_positions_flu
from drone.model.parameters import MODEL_PARAMS
from drone.model.cycle import quant_sat
from drone.model.engine import INT, REAL
from drone.paramset import Param, ParamSet
from drone.signals import SensorReadings, Truth

G = GRAVITY_M_S2
CSV = "models/rolling_spider/imu_at_rest.csv"
QUIET = ("std over the quiet rows (450-750, 2650-3035: gyro-x std < 0.0015 rad/s and acc-z std "
         "< 0.04 m/s^2 per 50 rows; drone.calibration.sensors.rest_noise) of " + CSV)

# drone.calibration.sensors.fit over the 7 provided real flights (data/rolling_spider/flights/,
# imported with drone log import), to 3 digits
FITTED = ("drone.calibration.sensors.fit over the 7 provided real flights "
          "(data/rolling_spider/flights/*.mat)")
VIB = {"vib_acc_x": 8.63e-7, "vib_acc_y": 6.22e-7, "vib_acc_z": 7.71e-7, "vib_gyro_x": 7.57e-6,
       "vib_gyro_y": 1.70e-5, "vib_gyro_z": 3.91e-5}
DRIFT = 0.00698
PING = {"sonar_ping_hz": 25.0, "sonar_miss_prob": 0.151, "sonar_echo_prob": 0.00209,
        "sonar_burst_prob": 0.000262, "sonar_burst_stay": 0.75, "sonar_fault_range_exp": 3.75}

SENSOR_PARAMS = ParamSet("sensors", flight_field="sensor_options", params=[
    Param("acc_noise_x", "m/s^2", 0.0176, 0.0, 1.0, "measured", QUIET, "accelerometer x noise std"),
    Param("acc_noise_y", "m/s^2", 0.0256, 0.0, 1.0, "measured", QUIET, "accelerometer y noise std"),
    Param("acc_noise_z", "m/s^2", 0.0253, 0.0, 1.0, "measured", QUIET, "accelerometer z noise std"),
    Param("gyro_noise_x", "rad/s", 0.00090, 0.0, 0.1, "measured", QUIET, "gyro x noise std"),
    Param("gyro_noise_y", "rad/s", 0.00723, 0.0, 0.1, "measured", QUIET, "gyro y noise std"),
    Param("gyro_noise_z", "rad/s", 0.00183, 0.0, 0.1, "measured", QUIET, "gyro z noise std"),
    Param("acc_bias_std", "m/s^2", 0.1, 0.0, 0.5, "assumed",
          "order of the at-rest offsets of " + CSV + " on x/y", "per-flight accelerometer bias std"),
    Param("gyro_bias_std", "rad/s", 0.02, 0.0, 0.2, "measured",
          "at-rest gyro means of " + CSV + " (-0.031, 0.009, 0.006 rad/s)",
          "per-flight gyro bias std"),
    Param("acc_range", "m/s^2", 4 * G, 1.0, 16 * G, "measured",
          "LSB 0.0012 m/s^2 in " + CSV + " = MPU6050 +-4 g range", "accelerometer saturation"),
    Param("acc_lsb", "m/s^2", 4 * G / 32768, 0.0, 0.1, "measured",
          "step between readings in " + CSV, "accelerometer quantization step"),
    Param("gyro_range", "rad/s", math.radians(2000.0), 1.0, 100.0, "measured",
          "LSB 0.001065 rad/s in " + CSV + " = MPU6050 +-2000 deg/s", "gyro saturation"),
    Param("gyro_lsb", "rad/s", math.radians(2000.0) / 32768, 0.0, 0.01, "measured",
          "step between readings in " + CSV, "gyro quantization step"),
    Param("sonar_min_m", "m", 0.44, 0.0, 1.0, "published",
          "data README: readings below 0.44 m are not trusted", "sonar minimum range"),
    Param("sonar_max_m", "m", 4.0, 0.5, 10.0, "assumed",
          "typical ultrasonic altimeter of that class", "sonar maximum range (beyond: reads 0)"),
    Param("sonar_junk_m", "m", 0.438, 0.0, 1.0, "measured",
          "most common at-rest values of " + CSV, "what the sonar reads below its minimum range"),
    Param("sonar_junk_std_m", "m", 0.0015, 0.0, 0.1, "measured",
          "spread of the 0.4356..0.4407 m cluster of " + CSV, "noise of the junk reading"),
    Param("sonar_noise_m", "m", 0.005, 0.0, 0.1, "assumed",
          "no in-range rest data; ultrasonic rangers of that class", "sonar noise std in range"),
    Param("sonar_dropout_prob", "1", 0.0, 0.0, 1.0, "assumed", "off by default",
          "probability per sample that the sonar reads 0 (no echo)"),
    Param("sonar_stuck_s", "s", -1.0, -1.0, 1e6, "assumed", "fault injection, off by default",
          "from this time on the sonar repeats its last reading (a hung driver); < 0: never"),
    Param("ground_pressure_pa", "Pa", 101325.0, 50000.0, 110000.0, "published",
          "standard atmosphere at sea level", "static pressure at the floor"),
    Param("pressure_gradient_pa_m", "Pa/m", 12.01725, 10.0, 14.0, "published",
          "data README: g * 1.225 kg/m^3", "pressure drop per metre of altitude"),
    Param("pressure_noise_pa", "Pa", 5.73, 0.0, 50.0, "measured", QUIET, "pressure noise std"),
    Param("flow_rate_hz", "Hz", 60.0, 1.0, 200.0, "published", "data README: optical flow at 60 Hz",
          "update rate of the downward camera's optical-flow velocity"),
    Param("flow_noise_m_s", "m/s", 0.05, 0.0, 1.0, "assumed", "no flow recording in the data",
          "optical-flow velocity noise std per axis"),
    Param("flow_min_m", "m", 0.2, 0.0, 2.0, "assumed", "camera focus / texture at short range",
          "below this height above the surface there is no flow"),
    Param("flow_max_m", "m", 4.0, 0.5, 10.0, "assumed", "the sonar's range: flow is scaled by it",
          "above this height there is no flow"),
    Param("pressure_dead", "1", 0.0, 0.0, 1.0, "assumed", "fault injection, off by default",
          "1: the pressure sensor never reads (reports 0 Pa), as a dead MS5607 would"),
    # rotor-synchronous vibration (cycle.rotor_vibration): amplitude per rotor at the IMU
    # before the low-pass, k w^2 (accelerometer) and k w (gyro), w the rotor speed in rad/s
    *(Param(f"vib_acc_{a}", "m/s^2/(rad/s)^2", VIB[f"vib_acc_{a}"], 0.0, 1e-4, "measured",
            FITTED, f"accelerometer {a} vibration per rotor per (rotor speed)^2") for a in "xyz"),
    *(Param(f"vib_gyro_{a}", "rad/s/(rad/s)", VIB[f"vib_gyro_{a}"], 0.0, 1e-2, "measured",
            FITTED, f"gyro {a} vibration per rotor per rotor speed") for a in "xyz"),
    Param("imu_dlpf_hz", "Hz", 98.0, 5.0, 260.0, "assumed",
          "MPU6050 DLPF_CFG 2 (98 Hz gyro): RSE's HAL reads the FIFO at 1 kHz (5 samples per "
          "5 ms cycle, embcode/HAL.h HAL_fifo_size), so the DLPF is on (CFG 1-6), and the quiet "
          "rest gyro noise against the datasheet's 0.005 deg/s/sqrt(Hz) gives ~90-140 Hz; "
          "first-order response assumed",
          "IMU low-pass corner (a first-order H = 1 / (1 + j f / f_c))"),
    Param("gyro_drift", "rad/s", DRIFT, 0.0, 0.1, "measured", FITTED + " (the yaw: the one "
          "axis whose estimate no accelerometer corrects, so the only one the logs show; x and "
          "y are left without drift, which the logs cannot tell)",
          "gyro z bias drift after power-up, stationary std (the slow yaw drift)"),
    Param("gyro_drift_tau_s", "s", 5.0, 0.1, 1e4, "assumed",
          "the real flights' drift is as large 4 s after calibration as 17 s after (no growth "
          "seen): settled within a few seconds", "correlation time of the gyro bias drift"),
    # sonar pings (cycle.sonar_ping): the reading holds the last ping's range
    Param("sonar_ping_hz", "Hz", PING["sonar_ping_hz"], 1.0, 200.0, "measured", FITTED,
          "sonar ping rate"),
    Param("sonar_miss_prob", "1", PING["sonar_miss_prob"], 0.0, 1.0, "measured", FITTED,
          "probability per ping of no new reading (the last one held)"),
    Param("sonar_echo_prob", "1", PING["sonar_echo_prob"], 0.0, 1.0, "measured", FITTED,
          "probability per ping at 1 m of a late (multipath) echo, uniform between range and "
          "max"),
    Param("sonar_burst_prob", "1", PING["sonar_burst_prob"], 0.0, 1.0, "measured", FITTED,
          "probability per ping at 1 m that a no-echo burst (reads 0) starts"),
    Param("sonar_burst_stay", "1", PING["sonar_burst_stay"], 0.0, 0.999, "measured", FITTED,
          "probability per ping that a no-echo burst goes on"),
    Param("sonar_fault_range_exp", "1", PING["sonar_fault_range_exp"], 0.0, 10.0, "measured",
          FITTED, "the late-echo and no-echo-burst probabilities grow as (range / 1 m) ** this "
          "(sonar_echo_prob and sonar_burst_prob are those at 1 m)"),
])

BLOCK = 1024  # samples of noise drawn at a time
_N = len(cycle.NOISE)  # noise channels (cycle.NOISE)
_UNIFORM = [cycle.NOISE.index(name) for name in cycle.NOISE_UNIFORM]  # drawn uniform [0, 1)
_IDEAL = list(cycle.NOISE_IDEAL)  # the noise row of ideal sensors (no event fires)


# Truth's scalar fields before the rotor speeds, in cycle.TRUTH's order
_TRUTH_HEAD = attrgetter(*cycle.TRUTH[:cycle.T_W1])


class Sensors:
    """Truth -> SensorReadings with one sample of delay. `noise=False` gives ideal sensors
    (no noise, bias, quantization or dropouts; saturation and the sonar range limits stay)."""

    # what the C kernel holds (drone.model.engine; values: engine_state): cycle.measure's
    # constants and state, the IMU's bias and noise std, the reading of the sample before
    ENGINE_FIELDS = (("noise", INT, 1), ("bias", REAL, 6), ("std", REAL, 6),
                     ("sens", REAL, len(cycle.SENS)), ("sens_state", REAL, len(cycle.SENS_STATE)),
                     ("has_prev", INT, 1),
                     ("prev", REAL, len(SensorReadings.__dataclass_fields__)))

    def __init__(self, rng: np.random.Generator, params=None, noise: bool = True,
                 **overrides: float) -> None:
        if params is not None and overrides:
            raise TypeError("give either params or keyword overrides, not both")
        self.p = params if params is not None else SENSOR_PARAMS.resolve(overrides)
        self.rng = rng
        self.noise = bool(noise)
        p = self.p
        self._std = (p.acc_noise_x, p.acc_noise_y, p.acc_noise_z,
                     p.gyro_noise_x, p.gyro_noise_y, p.gyro_noise_z) if self.noise else (0.0,) * 6
        if self.noise:
            ab = rng.normal(0.0, p.acc_bias_std, 3)
            gb = rng.normal(0.0, p.gyro_bias_std, 3)
            self.bias = tuple(float(v) for v in np.concatenate([ab, gb]))  # acc xyz, gyro xyz
            self.vib_phase = tuple(float(v) for v in rng.uniform(0.0, 2.0 * math.pi, 4))
        else:
            self.bias = (0.0,) * 6
            self.vib_phase = (0.0,) * 4  # each propeller's axial-imbalance phase, rad
        self._block = np.zeros((0, _N))
        self._i = 0
        self._prev: SensorReadings | None = None
        self._stuck_s = float(self.p.sonar_stuck_s)  # s; < 0: never
        self._st = [0.0] * len(cycle.SENS_STATE)  # cycle.SENS_STATE, all starting at 0
        self._rows: list[list[float]] = []  # rows taken from noise_rows, not yet drawn
        self._j = 0
        self._cache()

    # --- noise -----------------------------------------------------------------------------
    def _draw(self) -> list[float]:
        """This cycle's noise row, read from `noise_rows` BLOCK rows at a time (as plain floats
        for the 200 Hz path)."""
        if self._j >= len(self._rows):
            self._rows, self._j = self.noise_rows(BLOCK).tolist(), 0
        row = self._rows[self._j]
        self._j += 1
        return row

    def noise_rows(self, n: int) -> np.ndarray:
        """The next n noise rows, one (n, len(cycle.NOISE)) array: the channels of cycle.NOISE
        (standard normal; those of cycle.NOISE_UNIFORM uniform in [0, 1)), drawn from the
        generator BLOCK rows at a time. The only source of sensor noise:
        the C kernel takes it in chunks, the Python loop row by row (`_draw`), so both engines
        see the same numbers."""
        parts = []
        while n > 0:
            if self._i >= len(self._block):
                self._block = self.rng.standard_normal((BLOCK, _N))
                self._block[:, _UNIFORM] = self.rng.random((BLOCK, len(_UNIFORM)))
                self._i = 0
            take = min(n, len(self._block) - self._i)
            parts.append(self._block[self._i:self._i + take])
            self._i += take
            n -= take
        return np.concatenate(parts) if parts else np.zeros((0, _N))

    def _cache(self) -> None:
        """Parameters as plain floats for the 200 Hz path (ParamValues lookups are slow)."""
        p, noisy = self.p, self.noise
        self._k = dict(
            alsb=p.acc_lsb if noisy else 0.0, glsb=p.gyro_lsb if noisy else 0.0,
            ar=p.acc_range, gr=p.gyro_range, smin=p.sonar_min_m, smax=p.sonar_max_m,
            junk=p.sonar_junk_m, junk_std=p.sonar_junk_std_m * noisy,
            flow_dt=1.0 / p.flow_rate_hz, flow_std=p.flow_noise_m_s * noisy,
            flow_min=p.flow_min_m, flow_max=p.flow_max_m,
            sonar_std=p.sonar_noise_m * noisy, drop=p.sonar_dropout_prob,
            p0=p.ground_pressure_pa, grad=p.pressure_gradient_pa_m,
            p_std=p.pressure_noise_pa * noisy, p_dead=p.pressure_dead >= 0.5,
            vib_ax=p.vib_acc_x * noisy, vib_ay=p.vib_acc_y * noisy, vib_az=p.vib_acc_z * noisy,
            vib_gx=p.vib_gyro_x * noisy, vib_gy=p.vib_gyro_y * noisy,
            vib_gz=p.vib_gyro_z * noisy, dlpf_w=2.0 * math.pi * p.imu_dlpf_hz,
            drift=p.gyro_drift * noisy, drift_tau=p.gyro_drift_tau_s, ping_dt=1.0 / p.sonar_ping_hz,
            echo_p=p.sonar_echo_prob * noisy, miss_p=p.sonar_miss_prob * noisy,
            burst_p=p.sonar_burst_prob * noisy, burst_stay=p.sonar_burst_stay,
            fault_k=p.sonar_fault_range_exp)
        for i, ph in enumerate(self.vib_phase):
            self._k[f"ph_c{i + 1}"], self._k[f"ph_s{i + 1}"] = math.cos(ph), math.sin(ph)
        for i, (x, y, _) in enumerate(rotor_positions_flu(MODEL_PARAMS.defaults())):
            b = math.atan2(y, x)  # the arm's direction (only directions matter)
            self._k[f"arm_c{i + 1}"], self._k[f"arm_s{i + 1}"] = math.cos(b), math.sin(b)
        self._c = tuple(float(self._k[name]) if name != "stuck_s" else self._stuck_s
                        for name in cycle.SENS)  # cycle.measure's constants
        self._out = [0.0] * len(SensorReadings.__dataclass_fields__)

    def engine_state(self) -> dict:
        """Parameters and state by the names of `ENGINE_FIELDS`: the one declared structure
        another engine loads. Only before the first noise row is drawn row by row (the kernel
        takes its noise from `noise_rows`)."""
        if self._j < len(self._rows):
            raise RuntimeError("Sensors.engine_state: rows drawn by the Python loop are pending")
        return {"sens": self._c, "sens_state": tuple(self._st), "noise": int(self.noise),
                "bias": tuple(self.bias), "std": tuple(self._std),
                "has_prev": int(self._prev is not None),
                "prev": dataclasses.astuple(self._prev) if self._prev is not None else ()}

    _quant_sat = staticmethod(quant_sat)

    def measure(self, truth: Truth) -> SensorReadings:
        """The readings of this instant (no delay)."""
        n = self._draw() if self.noise else _IDEAL
        T = (_TRUTH_HEAD(truth) + tuple(truth.rotor_speed_rad_s) + (truth.tilt_rad,)
             + tuple(truth.rotor_angle_rad))
        out = self._out
        cycle.measure(T, n, self.bias, self._std, self._c, self._st, out)
        return SensorReadings(*out)

    def step(self, truth: Truth) -> SensorReadings:
        """Measure `truth` and return the previous cycle's readings (one sample of delay)."""
        now = self.measure(truth)
        out = self._prev if self._prev is not None else now
        self._prev = now
        return out
