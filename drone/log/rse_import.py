"""Import a real flight: the `RSdata.mat` that MIT's RollingSpiderEdu (RSE) firmware writes on the
drone becomes an MCAP log with the simulator's own topics and frames, so `drone plot`,
`drone replay`, `drone.log.read`, `drone log stats` and Foxglove treat it like a simulated flight.

    from drone.log.rse_import import import_rse
    result = import_rse("RSdata.mat", "logs/real.mcap")

The file holds Simulink's `rt_yout`: one signal per outport of the `Drone_Compensator` (older:
`DroneRS_Compensator`) block, sampled every 5 ms from the first cycle after RSE's 400 calibration
cycles. Each signal's `blockName` names it, so signals are found by name, never by position
(`SIGNALS` below lists them in the order RSE's `FlightAnalyzer.m` reads them). Known layouts: 27
signals (no battery, no takeoff flag), 28 (with the battery) and 29 (with the takeoff flag); the
older field names (`motorsRS_cmdout`, `poseRS_refout`, `sensordatabiasRS_datout`, ...) are
aliases.

Conversions (everything else is copied unchanged; RSE's firmware axes are the project's):
  - sensors: accelerometer `ddxb ddyb ddzb` and gyro `pa qa ra` are the raw readings in body axes
    FRD, as /sensors/imu; `altitude_sonarb` (m) and `prsb` (Pa) as they are.
  - motors: `motors_refout` is signed by spin direction (+,-,+,-, `drone.fsw.mixer.DEFAULT_SPIN`)
    and is the command before RSE's power gain; the firmware sends `powerGain * |ref|`
    (rsedu_control.c), so /motors cmdN = |ref| (the power gain is not in the log; RSE's
    DroneRun.sh sets it to 100 %). Motor numbering is the project's (1 front left, clockwise seen
    from above). Rotor speeds are not measured: omegaN is NaN.
  - estimate: position X, Y, Z and velocity dz are NED (z down), so alt_m = -Z and
    vz_up_m_s = -dz; dx, dy are velocities along the heading (body x/y, level), as the
    project's vx_m_s, vy_m_s (the data show it: where yaw turns by 3.4 rad, tfg_fsf_altitude,
    dX/dt is R(yaw) (dx, dy)); rates pb qb rb; Euler yaw pitch roll are ZYX of the FRD body.
  - setpoint: `pose_refout` (X Y Z yaw pitch roll) gives alt_m = -Z_ref and the attitude; armed is
    1 (the log covers the flight phase only, motors running).
  - optical flow: RSE's flow times its `opticalFlowToVelocity_gain` 20 (m/s, body x/y); a
    sample is fresh (flow_valid 1) when the held value changes.
  - what has no counterpart in the simulator's topics goes to /rse/position (the estimate's and
    the reference's X, Y, NED), /rse/flags (control mode, vision use, takeoff flag) and
    /rse/vision (marker position fix, NaN when there is none); the constant calibration goes
    to the metadata (`rse_calibration`). There is no ground truth: /truth/* stay empty.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drone.errors import LogError


@dataclass(frozen=True)
class Signal:
    name: str  # the 29-signal layout's outport name
    width: int  # columns
    aliases: tuple[str, ...] = ()  # older names of the same outport


# In the order of RSE's FlightAnalyzer.m (signals(1) .. signals(29)).
SIGNALS = (
    Signal("motors_refout", 4, ("motorsRS_cmdout",)),
    *(Signal(n, 1) for n in ("X", "Y", "Z", "yaw", "pitch", "roll", "dx", "dy", "dz",
                             "pb", "qb", "rb")),
    Signal("controlModePosVSOrient_flagout", 1, ("controlModePosVSAtt_flagout",)),
    Signal("pose_refout", 6, ("poseRS_refout",)),
    *(Signal(n, 1) for n in ("ddxb", "ddyb", "ddzb", "pa", "qa", "ra", "altitude_sonarb",
                             "prsb")),
    Signal("opticalFlow_datout", 3, ("opticalFlowRS_datout",)),
    Signal("sensordataCalib_datout", 7, ("sensordatabiasRS_datout",)),
    Signal("posVIS_datout", 4),
    Signal("usePosVIS_flagout", 1),
    Signal("batteryStatus_datout", 2),
    Signal("takeoff_flagout", 1),
)
LAYOUTS = {n: tuple(s.name for s in SIGNALS[:n]) for n in (27, 28, 29)}  # signal count -> names
_BY_NAME = {a: s for s in SIGNALS for a in (s.name, *s.aliases)}
FLOW_TO_VELOCITY = 20.0  # RSE's estimParams.pos.opticalFlowToVelocity_gain, (m/s) per flow unit
NO_VISION = -99.0  # RSE's NO_VIS_X: posVIS x when there is no marker fix

EXTRA_TOPICS = {  # name -> (fields with units, description)
    "/rse/position": ((("x_m", "m"), ("y_m", "m"), ("ref_x_m", "m"), ("ref_y_m", "m")),
                      "RSE's position estimate and reference, world NED (x along the initial "
                      "heading, y right), m"),
    "/rse/flags": ((("control_mode_position", "1"), ("use_pos_vis", "1"), ("takeoff", "1")),
                   "RSE flags: control_mode_position 1 position reference, 0 attitude "
                   "reference; use_pos_vis 1 when the vision fix feeds the estimate; takeoff 1 "
                   "during RSE's takeoff phase (29-signal layout only)"),
    "/rse/vision": ((("x_m", "m"), ("y_m", "m"), ("z_m", "m"), ("yaw_rad", "rad")),
                    "RSE's marker-based position fix (NED), NaN when there is none"),
}


@dataclass(frozen=True)
class ImportResult:
    path: Path
    source: Path
    sha256: str
    layout: str  # e.g. "29 signals (Drone_Compensator)"
    samples: int
    duration_s: float
    topics: tuple[str, ...]  # topics with messages

    def summary(self) -> str:
        return (f"{self.path}: {self.samples} samples ({self.duration_s:.2f} s) from "
                f"{self.source.name}, layout {self.layout}; topics {', '.join(self.topics)}")


@dataclass
class RseFlight:
    """The signals of one RSE log by their 29-signal names, each (N, width) float64."""

    source: Path
    sha256: str
    block: str  # "Drone_Compensator" or "DroneRS_Compensator"
    t_s: np.ndarray
    signals: dict[str, np.ndarray]
    aliases: dict[str, str]  # alias found -> name

    @property
    def layout(self) -> str:
        return f"{len(self.signals)} signals ({self.block})"


def _sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def load(path: str | Path) -> RseFlight:
    """Read and check an RSE log. LogError naming the file and what is missing or wrong."""
    from drone.extras import require

    path = Path(path)
    if not path.is_file():
        raise LogError(path, "file not found", "give the RSdata.mat the drone wrote")
    sio = require("scipy.io", "drone log import", "reading .mat files")
    try:
        mat = sio.loadmat(str(path), simplify_cells=True)
    except NotImplementedError as exc:  # scipy refuses MATLAB v7.3 (HDF5) files
        raise LogError(path, f"a MATLAB v7.3 (HDF5) file, which scipy cannot read ({exc})",
                       "save it in MATLAB with save(name, '-v7')") from None
    except Exception as exc:  # noqa: BLE001 - scipy raises ValueError, TypeError, OSError ...
        raise LogError(path, f"not a readable MATLAB .mat file ({type(exc).__name__}: {exc})",
                       "give the RSdata.mat the drone wrote") from None
    yout = mat.get("rt_yout")
    if not isinstance(yout, dict) or "signals" not in yout or "time" not in yout:
        found = ", ".join(k for k in mat if not k.startswith("__")) or "nothing"
        raise LogError(path, f"no rt_yout struct with time and signals (found {found}): not an "
                       "RSE flight log", "give the RSdata.mat the drone wrote")
    t = np.asarray(yout["time"], dtype=np.float64).reshape(-1)
    raw = yout["signals"]
    raw = [raw] if isinstance(raw, dict) else list(np.atleast_1d(raw))
    block, signals, aliases = "", {}, {}
    for i, sig in enumerate(raw, 1):
        if not isinstance(sig, dict) or "blockName" not in sig or "values" not in sig:
            raise LogError(path, f"rt_yout.signals({i}) has no blockName and values",
                           "give the RSdata.mat the drone wrote")
        prefix, _, name = str(sig["blockName"]).rpartition("/")
        spec = _BY_NAME.get(name)
        if spec is None:
            raise LogError(path, f"rt_yout.signals({i}) is {sig['blockName']!r}, not an outport "
                           "of RSE's Drone_Compensator", "give the RSdata.mat the drone wrote")
        if spec.name in signals:
            raise LogError(path, f"signal {spec.name} appears twice")
        try:
            v = np.asarray(sig["values"], dtype=np.float64)
        except (TypeError, ValueError):
            raise LogError(path, f"signal {name} holds values that are not numbers") from None
        v = v.reshape(len(v), -1) if v.ndim else v.reshape(1, 1)
        if v.shape != (len(t), spec.width):
            raise LogError(path, f"signal {name} has shape {v.shape}, expected "
                           f"({len(t)}, {spec.width}) for {len(t)} time samples")
        block = block or prefix
        signals[spec.name] = v
        if name != spec.name:
            aliases[name] = spec.name
    layout = LAYOUTS.get(len(signals))
    if layout is None or set(layout) != set(signals):
        known = min(LAYOUTS.values(), key=lambda names: len(set(names) ^ set(signals)))
        missing = [n for n in known if n not in signals]
        raise LogError(path, f"{len(signals)} signals, not one of RSE's layouts of "
                       f"{', '.join(map(str, LAYOUTS))}" +
                       (f"; missing {', '.join(missing)}" if missing else ""),
                       "give the RSdata.mat the drone wrote")
    if len(t) < 2 or not np.all(np.isfinite(t)) or t[0] < 0 or not np.all(np.diff(t) > 0):
        raise LogError(path, "rt_yout.time is not a finite, increasing time from >= 0 s "
                       f"({len(t)} samples)")
    return RseFlight(path, _sha256(path), block or "?", t, signals, aliases)


def _fresh(xy: np.ndarray) -> np.ndarray:
    """1 where the held optical flow changes (a new frame), else 0."""
    changed = np.ones(len(xy), dtype=bool)
    changed[1:] = np.any(xy[1:] != xy[:-1], axis=1)
    return (changed & np.any(xy != 0.0, axis=1)).astype(np.float64)


def topic_rows(flight: RseFlight) -> dict[str, np.ndarray]:
    """Topic -> (N, fields) values in the topic's declared field order (see module docstring)."""
    s = flight.signals
    n = len(flight.t_s)
    col = {k: v[:, 0] for k, v in s.items() if v.shape[1] == 1}
    ref = s["pose_refout"]  # X Y Z yaw pitch roll
    flow = s["opticalFlow_datout"][:, :2]
    vis = s["posVIS_datout"].copy()
    vis[vis[:, 0] == NO_VISION] = np.nan
    rows = {
        "/sensors/imu": np.column_stack([col[k] for k in ("ddxb", "ddyb", "ddzb",
                                                          "pa", "qa", "ra")]),
        "/sensors/sonar": col["altitude_sonarb"][:, None],
        "/sensors/pressure": col["prsb"][:, None],
        "/sensors/flow": np.column_stack([FLOW_TO_VELOCITY * flow, _fresh(flow)]),
        "/estimate": np.column_stack([col["roll"], col["pitch"], col["yaw"], col["pb"],
                                      col["qb"], col["rb"], -col["Z"], -col["dz"], col["dx"],
                                      col["dy"], col["X"], col["Y"]]),
        "/setpoint": np.column_stack([-ref[:, 2], ref[:, 5], ref[:, 4], ref[:, 3], np.ones(n)]),
        "/motors": np.column_stack([np.abs(s["motors_refout"]), np.full((n, 4), np.nan)]),
        "/rse/position": np.column_stack([col["X"], col["Y"], ref[:, 0], ref[:, 1]]),
        "/rse/flags": np.column_stack([col["controlModePosVSOrient_flagout"],
                                       col["usePosVIS_flagout"]]
                                      + ([col["takeoff_flagout"]] if "takeoff_flagout" in col
                                         else [])),
        "/rse/vision": vis,
    }
    if "batteryStatus_datout" in s:
        rows["/sensors/battery"] = s["batteryStatus_datout"]
    return rows


def _events(flight: RseFlight) -> list[tuple[float, str, str]]:
    out = []
    flag = flight.signals.get("takeoff_flagout")
    if flag is not None:
        f = flag[:, 0] != 0
        for i in np.flatnonzero(f[1:] != f[:-1]) + 1:
            out.append((float(flight.t_s[i]), "info", "RSE takeoff phase "
                        + ("starts" if f[i] else "ends: altitude control on")))
    return out


def metadata(flight: RseFlight) -> dict:
    from drone import __version__

    from drone.fsw.mixer import DEFAULT_SPIN

    calib = flight.signals["sensordataCalib_datout"][0]
    ref = flight.signals["motors_refout"]
    against_spin = int(np.sum(ref * np.asarray(DEFAULT_SPIN, dtype=np.float64) < 0))
    return {
        "package_version": __version__,
        "origin": "real flight",
        "source_file": flight.source.name,
        "source_path": str(flight.source),
        "source_sha256": flight.sha256,
        "rse_layout": flight.layout,
        "rse_block": flight.block,
        "rse_aliases": flight.aliases,
        "rse_calibration": {"acc_m_s2": calib[0:3].tolist(), "gyro_rad_s": calib[3:6].tolist(),
                            "pressure_pa": float(calib[6])},
        "motor_values_against_spin": against_spin,  # signs that contradict (+,-,+,-); RSE: 0
        "conversions": "motors cmdN = |motors_refout| (signed by spin, before the power gain, "
                       "which the log does not record); omegaN not measured (NaN); "
                       "alt_m = -Z, vz_up_m_s = -dz (NED); setpoint alt_m = -Z_ref; flow m/s = "
                       "20 x RSE flow; no ground truth",
    }


def import_rse(mat_path: str | Path, out_path: str | Path) -> ImportResult:
    """Convert `mat_path` into the MCAP `out_path`. On any error nothing is left at out_path."""
    from drone.flight import MODEL_DIR
    from drone.log.meta import model_attachments
    from drone.log.topics import TOPICS, doubles_topic
    from drone.log.writer import FlightRecorder

    out = Path(out_path)
    mat = Path(mat_path)
    if out.suffix.lower() != ".mcap":
        raise LogError(out, "the output must be an .mcap file", "name it e.g. real.mcap")
    if out.exists() and mat.exists() and out.resolve() == mat.resolve():
        raise LogError(out, "is the input file", "give another output path")
    if not out.parent.is_dir():
        raise LogError(out, f"folder {out.parent} does not exist", "create it first")
    flight = load(mat)
    rows = topic_rows(flight)
    extra = [doubles_topic(name, fields[:rows[name].shape[1]], desc)  # takeoff only if logged
             for name, (fields, desc) in EXTRA_TOPICS.items()]
    declared = {**TOPICS, **{t.name: t for t in extra}}
    for name, v in rows.items():  # one mismatch here is a bug in this module, not in the input
        assert v.shape == (len(flight.t_s), len(declared[name].fields)), name
    tmp = out.with_name(f".{out.name}.partial")
    try:
        rec = FlightRecorder(tmp, metadata(flight), model_attachments(MODEL_DIR), topics=extra)
        with rec:
            names = list(rows)
            frame = rec.frame(names)
            frame.write_block(np.column_stack([flight.t_s] + [rows[k] for k in names]))
            for t_s, level, text in _events(flight):
                rec.event(t_s, level, text)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return ImportResult(out, flight.source, flight.sha256, flight.layout, len(flight.t_s),
                        float(flight.t_s[-1] - flight.t_s[0]), tuple(sorted(rows)))
