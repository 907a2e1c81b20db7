"""Replay a flight log as a Rerun recording (.rrd): the drone's STL parts moving, propellers
spinning, trail, setpoint, the scopes, laid out by a blueprint. Reads only the log (the model
comes from its attachments); never imports the simulator.

    from drone.replay import replay
    result = replay("logs/hover.mcap", "logs/hover.rrd")
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from drone.errors import LogError
from drone.log.reader import FlightLog, read_log


@dataclass(frozen=True)
class ReplayResult:
    rrd_path: Path
    parts: int  # meshes shown (spinning ones included)
    spinners: int  # propellers spun from /motors omegaN (0 when a real flight has no omegaN)
    samples: int  # scope samples sent
    read_s: float  # wall time reading the MCAP
    convert_s: float  # wall time building and writing the recording
    pose_topic: str = "/truth/pose"  # where the drone's pose came from (/estimate: real flight)


def default_rrd_path(log_path: str | Path) -> Path:
    return Path(log_path).with_suffix(".rrd")


def build(log: FlightLog, rrd_path: str | Path, application_id: str = "drone") -> ReplayResult:
    """Write the recording of an already-read log to `rrd_path`."""
    import rerun as rr

    from drone.replay.mjcf import drone_geometry
    from drone.replay.scene import POSE_TOPICS, log_scene
    from drone.replay.scopes import NEEDED, blueprint, log_camera, log_scopes

    t0 = time.perf_counter()
    log.require(NEEDED, "drone replay")
    if not any(log.count(name) for name in POSE_TOPICS):
        raise LogError(log.path, f"no messages on {' nor '.join(POSE_TOPICS)}, which drone "
                       "replay needs for the drone's pose", "record one of them")
    geometry = drone_geometry(log.attachments, str(log.path))
    rrd_path = Path(rrd_path)
    rrd_path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id, recording_id=log.metadata.get("run_id") or None,
                             send_properties=False)
    rec.save(rrd_path, default_blueprint=blueprint(log))
    pose_topic, n_spun = log_scene(rec, log, geometry)
    samples = log_scopes(rec, log)
    log_camera(rec, log)
    rec.flush()
    rec.disconnect()
    n_spin = sum(len(s.parts) for s in geometry.spinners)
    return ReplayResult(rrd_path, len(geometry.parts) + n_spin, n_spun, samples,
                        0.0, time.perf_counter() - t0, pose_topic)


def replay(log_path: str | Path, rrd: str | Path | None = None) -> ReplayResult:
    """Read `log_path` and write its Rerun recording to `rrd` (default: same name, .rrd),
    which is checked (`drone.outputs`) before the log is read."""
    from drone.outputs import output_file

    rrd = output_file(rrd or default_rrd_path(log_path), "rrd", suffixes=(".rrd",))
    t0 = time.perf_counter()
    log = read_log(log_path)
    read_s = time.perf_counter() - t0
    res = build(log, rrd)
    return ReplayResult(res.rrd_path, res.parts, res.spinners, res.samples, read_s, res.convert_s,
                        res.pose_topic)
