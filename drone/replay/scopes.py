"""The time-series part of a replay (the thesis's scopes: acceleration, gyro, height; motor
commands; estimate against truth), supervisor events, and the blueprint that lays it out."""

from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from drone.log.reader import FlightLog
from drone.replay.scene import TIMELINE, WORLD

# scope entity -> [(series name, topic, field)]
SCOPES: dict[str, list[tuple[str, str, str]]] = {
    "scopes/acceleration": [(f"acc_{a}", "/sensors/imu", f"acc_{a}") for a in "xyz"],
    "scopes/gyro": [(f"gyro_{a}", "/sensors/imu", f"gyro_{a}") for a in "xyz"],
    "scopes/height": [("estimate", "/estimate", "alt_m"), ("setpoint", "/setpoint", "alt_m"),
                      ("sonar", "/sensors/sonar", "sonar_m"),
                      ("truth_above_start", "/truth/twist", "alt_m")],
    "scopes/motor_commands": [(f"cmd{i}", "/motors", f"cmd{i}") for i in range(1, 5)],
    "scopes/xy": [(f"{w}_{a}", topic, f"{a}_m") for a in "xy"
                  for w, topic in (("estimate", "/estimate"), ("reference", "/setpoint/modes"),
                                   ("truth_from_start", "/truth/twist"))],
    "scopes/rotor_speed": [(f"omega{i}", "/motors", f"omega{i}") for i in range(1, 5)],
    "scopes/attitude": [(f"{w}_{a}", topic, f"{a}_rad") for a in ("roll", "pitch", "yaw")
                        for w, topic in (("estimate", "/estimate"), ("truth", "/truth/twist"))],
    "scopes/rates": [(f"{w}_{a}", topic, f"{a}_rad_s") for a in "pqr"
                     for w, topic in (("estimate", "/estimate"), ("truth", "/truth/twist"))],
}
TITLES = {"scopes/acceleration": "acceleration (m/s², FRD)", "scopes/gyro": "gyro (rad/s, FRD)",
          "scopes/height": "height (m)",
          "scopes/xy": "horizontal position from takeoff: estimate, reference, truth (m)", "scopes/motor_commands": "motor commands (0..500)",
          "scopes/rotor_speed": "rotor speed (rad/s)",
          "scopes/attitude": "attitude: estimate vs truth (rad)",
          "scopes/rates": "body rates: estimate vs truth (rad/s)"}
NEEDED = ("/sensors/imu", "/motors")  # without these a replay shows nothing useful; the pose comes
# from /truth/pose or, without it, /estimate (see scene.POSE_TOPICS)


def log_scopes(rec: rr.RecordingStream, log: FlightLog) -> int:
    """Send every series in bulk; returns the number of samples sent."""
    sent = 0
    for scope, series in SCOPES.items():
        for name, topic, fieldname in series:
            cols = log.topics.get(topic)
            if cols is None or fieldname not in cols or len(cols["t_s"]) == 0:
                continue
            y = cols[fieldname]
            if not np.any(np.isfinite(y)):  # not measured (a real flight's rotor speeds)
                continue
            if name in ("truth_above_start", "truth_from_start_x", "truth_from_start_y"):
                y = y - y[0]
            rec.send_columns(f"{scope}/{name}",
                             indexes=[rr.TimeColumn(TIMELINE, duration=cols["t_s"])],
                             columns=rr.Scalars.columns(scalars=np.asarray(y, dtype=float)))
            rec.log(f"{scope}/{name}", rr.SeriesLines(names=[name]), static=True)
            sent += len(y)
    ev = log.topics.get("/events")
    if ev is not None and len(ev["t_s"]):
        levels = [{"warning": "WARN", "fatal": "CRITICAL"}.get(lv, lv.upper())
                  for lv in ev["level"]]
        rec.send_columns("events", indexes=[rr.TimeColumn(TIMELINE, duration=ev["t_s"])],
                         columns=rr.TextLog.columns(text=list(ev["text"]), level=levels))
    return sent


CAMERA = "camera"  # entity of the downward camera's frames


def image_topics(log: FlightLog) -> list[str]:
    """The log's camera topics (foxglove.CompressedImage) that hold frames."""
    return [name for name, decl in log.declarations.items()
            if decl.kind == "image" and log.count(name)]


def log_camera(rec: rr.RecordingStream, log: FlightLog) -> int:
    """The camera frames as encoded images (the PNG bytes as logged), in bulk; their count."""
    sent = 0
    for name in image_topics(log):
        cols = log.topics[name]
        entity = CAMERA if name == "/camera/image" else f"{CAMERA}{name}"
        media = ["image/png" if f == "png" else f"image/{f}" for f in cols["format"]]
        rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=cols["t_s"])],
                         columns=rr.EncodedImage.columns(blob=list(cols["data"]),
                                                         media_type=media))
        sent += len(cols["t_s"])
    return sent


def blueprint(log: FlightLog) -> rrb.Blueprint:
    trail_range = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                       end=rrb.TimeRangeBoundary.cursor_relative())
    scopes = [rrb.TimeSeriesView(origin=s, name=TITLES[s]) for s in SCOPES]
    left = [rrb.Spatial3DView(origin=WORLD, name="drone (MuJoCo world, z up)",
                              time_ranges=[trail_range])]
    shares = [4]
    if image_topics(log):  # beside the 3D drone: what its camera saw
        left = [rrb.Horizontal(left[0], rrb.Spatial2DView(origin=CAMERA, name="downward camera"),
                               column_shares=[3, 2])]
    if log.count("/events"):
        left.append(rrb.TextLogView(origin="events", name="supervisor events"))
        shares.append(1)
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*left, row_shares=shares),
                       rrb.Grid(*scopes, grid_columns=2), column_shares=[2, 3]))


__all__ = ["log_scopes", "log_camera", "blueprint", "SCOPES", "NEEDED"]
