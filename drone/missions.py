"""Missions: setpoint sources, `make_mission(spec, duration_s) -> Mission`.

Every mission starts with `calibrate` (2 s disarmed at rest: the estimator's 400 cycles) and
ends disarmed (`idle`). Altitudes are CoG heights above the floor (m); angles rad (FRD Euler).
  * `hover`: calibrate 2 s, `takeoff` 3 s (smooth cosine ramp of the altitude setpoint from the
    floor to 1.1 m), `hover` at 1.1 m for `duration_s` (default 30 s), `land` 3 s (ramp down to
    the floor), then `idle` 0.5 s. Total 38.5 s by default.
  * `step`: calibrate, takeoff to 1.1 m, hover 5 s, `step` to 1.6 m at `ALT_STEP_T_S` held
    5 s, back to 1.1 m for 3 s, then attitude steps: roll and pitch doublets (+0.1 rad for 1 s,
    -0.1 rad for 1 s, so the drone, which has no position loop, does not drift away; 2 s level
    after each) and a 0.5 rad yaw step held 2 s (2 s back at zero), then land. `duration_s` stretches the final
    hover. `Mission.steps` lists (t_s, field, before, after) for `stepinfo`; field is the
    `Setpoint` attribute (alt_m, roll_rad, pitch_rad, yaw_rad).
  * a CSV path: header `time,z,roll,pitch,yaw` (s, m, rad), times strictly increasing from >= 0;
    the setpoint holds each row until the next (zero-order hold). The rows are flown after the
    2 s calibration and a 3 s takeoff to the first row's z (row times count from the end of
    the takeoff); the mission lands 1 s after the last row's time, or at row time `duration_s`
    when given. Optional further columns, named as the `Setpoint` fields in
    `drone.signals.SETPOINT_EXTRAS`, give the per-axis modes and their references (e.g.
    `mode_x,x_m,mode_y,y_m` with modes 0 = position: fly to x, y metres from the takeoff
    point; 1 = velocity with `vx_m_s`; `mode_z` 1 climbs at `vz_up_m_s`; `mode_yaw` 1 turns
    at `yaw_rate_rad_s`); a column left out keeps the default (altitude hold, attitude x/y,
    yaw angle). The takeoff and landing fly the first row's modes and the defaults.
"""

from __future__ import annotations

import bisect
import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from drone.errors import ConfigError
from drone.signals import SETPOINT_EXTRAS, Setpoint

_DEFAULT = Setpoint()
DEFAULT_EXTRAS = tuple(getattr(_DEFAULT, f) for f in SETPOINT_EXTRAS)  # modes, references

CALIBRATE_S = 2.0  # s, 400 cycles at 200 Hz
TAKEOFF_S = 3.0  # s
LAND_S = 3.0  # s
IDLE_S = 0.5  # s
HOVER_ALT_M = 1.1  # m
STEP_ALT_M = 1.6  # m
GROUND_ALT_M = 0.0  # m: the takeoff ramp starts and the landing ramp ends at the floor
NAMES = ("hover", "step")
CSV_COLUMNS = ("time", "z", "roll", "pitch", "yaw")
# The flight envelope of a setpoint, per CSV column: (lo, hi, unit). The firmware's setpoint
# inputs are declared over the same ranges (firmware_gen.fsw_spec), so every mission inside it
# flies the same in every implementation.
ENVELOPE = {"z": (GROUND_ALT_M, 10.0, "m"), "roll": (-1.0, 1.0, "rad"),
            "pitch": (-1.0, 1.0, "rad"), "yaw": (-math.pi, math.pi, "rad")}


def _smooth(a: float, b: float, s: float) -> float:
    """Cosine ramp from a (s <= 0) to b (s >= 1): zero slope at both ends."""
    s = 0.0 if s < 0.0 else 1.0 if s > 1.0 else s
    return a + (b - a) * 0.5 * (1.0 - math.cos(math.pi * s))


@dataclass
class Mission:
    """Timed setpoints: a list of segments (t_start, phase, alt, roll, pitch, yaw) held until
    the next, with the takeoff and land phases ramping the altitude."""

    name: str
    times: list[float]  # segment start times, s, increasing
    phases: list[str]
    values: list[tuple[float, ...]]  # alt m, roll, pitch, yaw rad, then SETPOINT_EXTRAS
    duration_s: float  # s
    steps: list[tuple[float, str, float, float]] = field(default_factory=list)

    def phase_at(self, t_s: float) -> int:
        return max(0, bisect.bisect_right(self.times, t_s) - 1)

    def _row(self, t_s: float) -> tuple:
        """(phase, alt, roll, pitch, yaw, *SETPOINT_EXTRAS) at t_s: the one definition of the
        mission's setpoint (`setpoint` and `setpoint_block` are views of it)."""
        i = self.phase_at(t_s)
        phase = self.phases[i] if t_s < self.duration_s else "idle"
        v = self.values[i]
        if phase in ("takeoff", "land"):
            t0 = self.times[i]
            t1 = self.times[i + 1] if i + 1 < len(self.times) else self.duration_s
            prev = self.values[i - 1][0] if phase == "land" else GROUND_ALT_M
            return (phase, _smooth(prev, v[0], (t_s - t0) / (t1 - t0)), *v[1:])
        return (phase, *v)

    def setpoint(self, t_s: float) -> Setpoint:
        phase, alt, roll, pitch, yaw, *ext = self._row(t_s)
        return Setpoint(alt, roll, pitch, yaw, phase not in ("calibrate", "idle"), phase, *ext)

    def setpoint_block(self, k0: int, n: int, dt_s: float):
        """`setpoint((k0 + j) * dt_s)` for j < n in one go (the C kernel's input): an
        (n, 6 + len(SETPOINT_EXTRAS)) array of alt, roll, pitch, yaw, armed (0/1), near ground
        (0/1, takeoff or land), the modes and references, and the phase changes [(j, t_s,
        phase)] against the phase before cycle k0. The same `_row` as `setpoint`, per cycle."""
        import numpy as np

        rows, changes = [], []
        prev = self._row((k0 - 1) * dt_s)[0] if k0 > 0 else None
        row = self._row
        for j in range(n):
            t = (k0 + j) * dt_s
            phase, *v = row(t)
            rows.append((*v[:4], 0.0 if phase in ("calibrate", "idle") else 1.0,
                         1.0 if phase in ("takeoff", "land") else 0.0, *v[4:]))
            if phase != prev:
                changes.append((j, t, phase))
                prev = phase
        out = np.array(rows, dtype=np.float64).reshape(n, 6 + len(SETPOINT_EXTRAS))
        return out, changes


class _Builder:
    def __init__(self, name: str):
        self.name, self.t, self.times, self.phases, self.values = name, 0.0, [], [], []
        self.steps: list[tuple[float, str, float, float]] = []
        self.add("calibrate", CALIBRATE_S, GROUND_ALT_M)

    def add(self, phase, dur, alt, roll=0.0, pitch=0.0, yaw=0.0, extras=DEFAULT_EXTRAS):
        if self.values:
            prev = self.values[-1]
            for k, (fname, v) in enumerate(zip(("alt_m", "roll_rad", "pitch_rad", "yaw_rad"),
                                               (alt, roll, pitch, yaw))):
                if phase == "step" or (self.phases[-1] == "step" and phase == "hover"):
                    if v != prev[k]:
                        self.steps.append((self.t, fname, prev[k], v))
        self.times.append(self.t)
        self.phases.append(phase)
        self.values.append((alt, roll, pitch, yaw, *extras))
        self.t += dur
        return self

    def finish(self) -> Mission:
        self.add("land", LAND_S, GROUND_ALT_M)
        self.add("idle", IDLE_S, GROUND_ALT_M)
        return Mission(self.name, self.times, self.phases, self.values, self.t, self.steps)


ATT_STEP_RAD = 0.1  # roll and pitch doublet amplitude, rad
YAW_STEP_RAD = 0.5  # rad
ALT_STEP_T_S = CALIBRATE_S + TAKEOFF_S + 5.0  # when the step mission's altitude step starts, s


def _hover(duration_s: float | None) -> Mission:
    b = _Builder("hover").add("takeoff", TAKEOFF_S, HOVER_ALT_M)
    b.add("hover", 30.0 if duration_s is None else duration_s, HOVER_ALT_M)
    return b.finish()


def _step(duration_s: float | None) -> Mission:
    b = _Builder("step").add("takeoff", TAKEOFF_S, HOVER_ALT_M).add("hover", 5.0, HOVER_ALT_M)
    b.add("step", 5.0, STEP_ALT_M).add("hover", 3.0, HOVER_ALT_M)
    for roll, pitch in ((ATT_STEP_RAD, 0.0), (0.0, ATT_STEP_RAD)):  # doublets: no net drift
        b.add("step", 1.0, HOVER_ALT_M, roll, pitch).add("step", 1.0, HOVER_ALT_M, -roll, -pitch)
        b.add("hover", 2.0, HOVER_ALT_M)
    b.add("step", 2.0, HOVER_ALT_M, yaw=YAW_STEP_RAD).add("hover", 2.0, HOVER_ALT_M)
    if duration_s is not None:
        b.add("hover", duration_s, HOVER_ALT_M)
    return b.finish()


def _csv(path: Path, duration_s: float | None) -> Mission:
    if not path.is_file():
        raise ConfigError(path, "setpoint file not found",
                          f"give a CSV path or one of {', '.join(NAMES)}")
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:  # -sig: a BOM is not a column
            reader = csv.reader(f)
            header = next(reader, None)
            rows = list(enumerate(reader, start=2))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ConfigError(path, f"not a readable CSV file ({exc})", "save it as UTF-8 CSV") from None
    columns = ",".join(CSV_COLUMNS)
    if header is None:
        raise ConfigError(path, "empty file", f"the header must be {columns}")
    header = [h.strip() for h in header]
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise ConfigError(f"{path}:1", f"missing column(s) {', '.join(missing)}",
                          f"the header must name {columns} (s, m, rad)")
    unknown = [h for h in header if h not in CSV_COLUMNS and h not in SETPOINT_EXTRAS]
    if unknown:
        raise ConfigError(f"{path}:1", f"unknown column(s) {', '.join(unknown)}",
                          f"the columns are {columns} (s, m, rad) and optionally "
                          f"{','.join(SETPOINT_EXTRAS)}")
    if len(set(header)) != len(header):
        twice = sorted({h for h in header if header.count(h) > 1})
        raise ConfigError(f"{path}:1", f"column(s) named twice: {', '.join(twice)}",
                          "name each column once")
    idx = [header.index(c) for c in CSV_COLUMNS]
    extra = [(j, SETPOINT_EXTRAS.index(h)) for j, h in enumerate(header) if h in SETPOINT_EXTRAS]
    data, extras = [], []
    for line, row in rows:
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise ConfigError(f"{path}:{line}", f"{len(row)} values, the header has "
                              f"{len(header)}", f"give one value per column: {columns}")
        vals = []
        for c, j in zip(CSV_COLUMNS, idx):
            cell = row[j]
            try:
                v = float(cell)
            except ValueError:
                raise ConfigError(f"{path}:{line}", f"column {c!r} is not a number: {cell!r}",
                                  "fix that row") from None
            if not math.isfinite(v):
                raise ConfigError(f"{path}:{line}", f"column {c!r} is {cell!r}", "give a finite number")
            if c in ENVELOPE:
                lo, hi, unit = ENVELOPE[c]
                if not lo <= v <= hi:
                    raise ConfigError(f"{path}:{line}", f"column {c!r} is {v:g} {unit}, outside "
                                      f"the flight envelope [{lo:g}, {hi:g}] {unit}",
                                      "give a setpoint within it")
            vals.append(v)
        if data and not vals[0] > data[-1][0]:
            raise ConfigError(f"{path}:{line}", f"time {vals[0]} s is not after {data[-1][0]} s",
                              "times must be strictly increasing")
        if not data and vals[0] < 0:
            raise ConfigError(f"{path}:{line}", f"time {vals[0]} s is negative", "start at >= 0")
        data.append(vals)
        ext = list(DEFAULT_EXTRAS)
        for j, k in extra:
            cell = row[j] if j < len(row) else ""
            try:
                v = float(cell)
            except ValueError:
                raise ConfigError(f"{path}:{line}", f"column {header[j]!r} is not a number: "
                                  f"{cell!r}", "fix that row") from None
            if not math.isfinite(v):
                raise ConfigError(f"{path}:{line}", f"column {header[j]!r} is {cell!r}",
                                  "give a finite number")
            ext[k] = v
        extras.append(tuple(ext))
    if not data:
        raise ConfigError(path, "no setpoint rows", "add rows after the header")
    b = _Builder(path.stem).add("takeoff", TAKEOFF_S, data[0][1], *data[0][2:],
                                extras=extras[0])
    if data[0][0] > 0.0:  # hold the first row's z until its time
        b.add("hover", data[0][0], data[0][1], *data[0][2:], extras=extras[0])
    t0 = b.t - data[0][0]
    end = data[-1][0] + 1.0 if duration_s is None else duration_s
    for k, (t, z, roll, pitch, yaw) in enumerate(data):
        if t >= end:
            break
        nxt = data[k + 1][0] if k + 1 < len(data) else end
        b.add("hover", min(nxt, end) - t, z, roll, pitch, yaw, extras=extras[k])
        b.times[-1] = t0 + t
        b.t = t0 + min(nxt, end)
    return b.finish()


def make_mission(spec, duration_s: float | None = None, *, where: str = "mission") -> Mission:
    """`hover`, `step` or a CSV path (str or os.PathLike; see the module docstring).
    `duration_s`: hover time (hover), extra final hover (step), flown time of the CSV rows
    (CSV); None: defaults. `Mission.duration_s` is the whole mission, calibration and landing
    included. `where`: how the user named `spec`, for the error of an unknown mission."""
    if duration_s is not None and not (0.0 <= duration_s < math.inf):
        what = "negative" if duration_s < 0.0 else "not a finite duration"
        raise ConfigError("duration_s", f"{duration_s} s is {what}",
                          "give a finite duration >= 0 s")
    spec = os.fspath(spec)
    if spec == "hover":
        return _hover(duration_s)
    if spec == "step":
        return _step(duration_s)
    if spec.lower().endswith(".csv") or Path(spec).suffix:
        return _csv(Path(spec), duration_s)
    raise ConfigError(where, f"unknown mission {spec!r}",
                      f"choose one of {', '.join(NAMES)} or give a setpoint CSV path")
