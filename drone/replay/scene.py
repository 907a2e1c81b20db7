"""The 3D part of a replay: the drone's parts moving with the logged pose, propellers spinning at
the logged rotor speed, the trail and the setpoint. Everything time-varying goes in bulk through
`rr.send_columns`; meshes and fixed poses are static."""

from __future__ import annotations

import numpy as np
import rerun as rr

from drone.log.reader import FlightLog
from drone.replay.mjcf import DroneGeometry, Part

TIMELINE = "sim_time"
WORLD = "world"
DRONE = "world/drone"


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(q_wxyz, dtype=float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _static_pose(rec: rr.RecordingStream, path: str, pos, quat_wxyz, scale=None) -> None:
    kw = {"scale": [float(s) for s in scale]} if scale is not None and np.any(scale != 1) else {}
    rec.log(path, rr.Transform3D(translation=[float(v) for v in pos],
                                 quaternion=rr.Quaternion(xyzw=_xyzw(quat_wxyz).tolist()), **kw),
            static=True)


def _part(rec: rr.RecordingStream, parent: str, part: Part) -> None:
    path = f"{parent}/{part.name}"
    _static_pose(rec, path, part.pos, part.quat, part.scale)
    kw = {}
    if part.rgba is not None:
        kw["albedo_factor"] = [int(round(255 * c)) for c in part.rgba]
    rec.log(path, rr.Asset3D(contents=part.mesh, media_type=part.media_type, **kw), static=True)


def spin_angles(t_s: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Propeller angle (rad, wrapped to [0, 2 pi)) integrating omega by the trapezoid rule."""
    if len(t_s) == 0:
        return np.zeros(0)
    dt = np.diff(t_s)
    steps = 0.5 * (omega[1:] + omega[:-1]) * dt
    return np.mod(np.concatenate([[0.0], np.cumsum(steps)]), 2 * np.pi)


def log_scene(rec: rr.RecordingStream, log: FlightLog, geometry: DroneGeometry | None) -> None:
    rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # MuJoCo world: z up
    pose = log.topics["/truth/pose"]
    t = pose["t_s"]
    time = [rr.TimeColumn(TIMELINE, duration=t)]
    xyz = np.column_stack([pose["x_m"], pose["y_m"], pose["z_m"]])
    quat = np.column_stack([pose["qx"], pose["qy"], pose["qz"], pose["qw"]])
    rec.send_columns(DRONE, indexes=time,
                     columns=rr.Transform3D.columns(translation=xyz, quaternion=quat))
    rec.log(f"{DRONE}/axes", rr.TransformAxes3D(axis_length=0.03), static=True)
    if geometry is not None:
        for part in geometry.parts:
            _part(rec, DRONE, part)
        motors = log.topics.get("/motors", {})
        for sp in geometry.spinners:
            base = f"{DRONE}/{sp.name}"
            _static_pose(rec, base, sp.pos, sp.quat)
            omega = motors.get(f"omega{sp.rotor}")
            if omega is not None and len(omega):
                ang = spin_angles(motors["t_s"], omega)
                q = np.column_stack([np.outer(np.sin(ang / 2), sp.axis), np.cos(ang / 2)])
                rec.send_columns(f"{base}/spin", indexes=[rr.TimeColumn(TIMELINE,
                                                                         duration=motors["t_s"])],
                                 columns=rr.Transform3D.columns(quaternion=q))
            for part in sp.parts:
                _part(rec, f"{base}/spin", part)
    # Trail: one point per sample; the 3D view shows all of them up to the time cursor.
    rec.send_columns(f"{WORLD}/trail", indexes=time,
                     columns=rr.Points3D.columns(positions=xyz))
    rec.log(f"{WORLD}/trail", rr.Points3D.from_fields(radii=[0.002], colors=[[80, 160, 255]]),
            static=True)
    sp = log.topics.get("/setpoint")
    if sp is not None and len(sp["t_s"]) and len(t):
        # The mission asks for an altitude above the takeoff point; drawn above it.
        target = np.column_stack([np.full(len(sp["t_s"]), xyz[0, 0]),
                                  np.full(len(sp["t_s"]), xyz[0, 1]), xyz[0, 2] + sp["alt_m"]])
        # A marker moved by a transform: transforms are latest-at, so only the current setpoint
        # shows even though the view keeps the trail's past points visible.
        rec.send_columns(f"{WORLD}/setpoint", indexes=[rr.TimeColumn(TIMELINE,
                                                                      duration=sp["t_s"])],
                         columns=rr.Transform3D.columns(translation=target))
        rec.log(f"{WORLD}/setpoint", rr.Points3D([[0.0, 0.0, 0.0]], radii=[0.01],
                                                 colors=[[255, 80, 40]], labels=["setpoint"]),
                static=True)
