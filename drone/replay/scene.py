"""The 3D part of a replay: the drone's parts moving with the logged pose, propellers spinning at
the logged rotor speed, the trail and the setpoint. Everything time-varying goes in bulk through
`rr.send_columns`; meshes and fixed poses are static."""

from __future__ import annotations

import numpy as np
import rerun as rr

from drone.frames import euler_frd_to_quat, vec_from_frd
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


POSE_TOPICS = ("/truth/pose", "/estimate")  # the drone's pose: truth, else (a real flight) the
# estimate


def pose_track(log: FlightLog) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """(topic, t_s, xyz, quaternion x y z w) of the drone in the MuJoCo world (z up).

    From /truth/pose when the log has it; otherwise (a real flight) from /estimate: its attitude
    and altitude, and x, y dead-reckoned from its heading-frame velocity (trapezoid rule, from
    the origin), turned into MuJoCo axes by `drone.frames`."""
    pose = log.topics.get("/truth/pose")
    if pose is not None and len(pose["t_s"]):
        return ("/truth/pose", pose["t_s"], np.column_stack([pose["x_m"], pose["y_m"],
                                                              pose["z_m"]]),
                np.column_stack([pose["qx"], pose["qy"], pose["qz"], pose["qw"]]))
    est = log.topics["/estimate"]
    t, yaw = est["t_s"], est["yaw_rad"]
    c, s = np.cos(yaw), np.sin(yaw)
    v_north = c * est["vx_m_s"] - s * est["vy_m_s"]  # heading frame -> world (x fwd, y right)
    v_east = s * est["vx_m_s"] + c * est["vy_m_s"]
    dt = np.diff(t)

    def integrate(v: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])

    north, east = integrate(v_north), integrate(v_east)
    xyz = np.array([vec_from_frd(x, y, -a) for x, y, a in zip(north, east, est["alt_m"])])
    wxyz = np.array([euler_frd_to_quat(r, p, y) for r, p, y in
                     zip(est["roll_rad"], est["pitch_rad"], yaw)])
    return "/estimate", t, xyz.reshape(-1, 3), _xyzw(wxyz.reshape(-1, 4))


def log_scene(rec: rr.RecordingStream, log: FlightLog, geometry: DroneGeometry | None
              ) -> tuple[str, int]:
    """Send the 3D scene; returns the topic the drone's pose came from and the number of
    propellers spun (those with a finite logged rotor speed)."""
    spun = 0
    rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # MuJoCo world: z up
    source, t, xyz, quat = pose_track(log)
    time = [rr.TimeColumn(TIMELINE, duration=t)]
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
            if omega is not None and len(omega) and np.all(np.isfinite(omega)):  # real: NaN
                spun += 1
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
    est = log.topics.get("/estimate")
    if source != "/estimate" and est is not None and "x_m" in est and len(est["t_s"]) and len(t):
        # the estimated path beside the true one, both from the takeoff point
        e = np.array([vec_from_frd(a, b, 0.0) for a, b in zip(est["x_m"], est["y_m"])])
        e = e.reshape(-1, 3) + np.array([xyz[0, 0], xyz[0, 1], 0.0])
        e[:, 2] = xyz[0, 2] + est["alt_m"] - est["alt_m"][0]
        rec.send_columns(f"{WORLD}/estimate_trail",
                         indexes=[rr.TimeColumn(TIMELINE, duration=est["t_s"])],
                         columns=rr.Points3D.columns(positions=e))
        rec.log(f"{WORLD}/estimate_trail", rr.Points3D.from_fields(radii=[0.002],
                                                                   colors=[[255, 200, 40]]),
                static=True)
    sp = log.topics.get("/setpoint")
    if sp is not None and len(sp["t_s"]) and len(t):
        # The mission asks for an altitude above the takeoff point and, in position mode, an x,
        # y from it (firmware axes: x forward, y right); drawn there.
        n = len(sp["t_s"])
        dx, dy = np.zeros(n), np.zeros(n)
        modes = log.topics.get("/setpoint/modes")
        if modes is not None and len(modes["t_s"]) == n and "x_m" in modes:
            dx = np.where(modes["mode_x"] < 0.5, modes["x_m"], 0.0)
            dy = np.where(modes["mode_y"] < 0.5, modes["y_m"], 0.0)
        off = np.array([vec_from_frd(a, b, 0.0) for a, b in zip(dx, dy)]).reshape(-1, 3)
        target = np.column_stack([xyz[0, 0] + off[:, 0], xyz[0, 1] + off[:, 1],
                                  xyz[0, 2] + sp["alt_m"]])
        # A marker moved by a transform: transforms are latest-at, so only the current setpoint
        # shows even though the view keeps the trail's past points visible.
        rec.send_columns(f"{WORLD}/setpoint", indexes=[rr.TimeColumn(TIMELINE,
                                                                      duration=sp["t_s"])],
                         columns=rr.Transform3D.columns(translation=target))
        rec.log(f"{WORLD}/setpoint", rr.Points3D([[0.0, 0.0, 0.0]], radii=[0.01],
                                                 colors=[[255, 80, 40]], labels=["setpoint"]),
                static=True)
    return source, spun
