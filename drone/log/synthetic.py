"""A synthetic flight written through FlightRecorder at the real rate, with a tiny generated
model attached: data for log/replay tests and benchmarks that must not need the simulator.

The motion is plausible, not simulated: a climb to 1 m with a gentle circle, IMU consistent
with it, four rotors spinning [+, -, +, -].
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

from drone.frames import GRAVITY_M_S2
from drone.log.writer import FlightRecorder

DT_S = 0.005  # 200 Hz, the flight software's rate
G = GRAVITY_M_S2


def box_stl(sx: float, sy: float, sz: float) -> bytes:
    """Binary STL of an axis-aligned box centred at the origin (metres)."""
    x, y, z = sx / 2, sy / 2, sz / 2
    v = [(-x, -y, -z), (x, -y, -z), (x, y, -z), (-x, y, -z),
         (-x, -y, z), (x, -y, z), (x, y, z), (-x, y, z)]
    faces = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
             (2, 3, 7), (2, 7, 6), (1, 2, 6), (1, 6, 5), (3, 0, 4), (3, 4, 7)]
    out = bytearray(b"synthetic box".ljust(80, b" "))
    out += struct.pack("<I", len(faces))
    for a, b, c in faces:
        out += struct.pack("<3f", 0, 0, 0)
        for i in (a, b, c):
            out += struct.pack("<3f", *v[i])
        out += b"\0\0"
    return bytes(out)


def model_files() -> list[tuple[str, bytes, str]]:
    """A small MJCF (scene including the drone) with STL parts, as log attachments."""
    props = "\n".join(
        f'      <body name="prop{i}" pos="{sx * 0.044} {sy * 0.044} 0.016">\n'
        f'        <joint name="prop{i}_spin" type="hinge" axis="0 0 1"/>\n'
        f'        <geom class="visual" mesh="propeller"/>\n      </body>'
        for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, -1), (-1, 1)], start=1))
    drone = f"""<mujoco model="synthetic">
  <compiler angle="radian" meshdir="assets"/>
  <default><default class="visual"><geom type="mesh" contype="0" conaffinity="0"/></default>
  </default>
  <asset><mesh name="frame" file="frame.stl"/><mesh name="propeller" file="propeller.stl"/>
  </asset>
  <worldbody>
    <body name="drone" pos="0 0 0.05">
      <freejoint/>
      <geom name="frame" class="visual" mesh="frame" rgba="0.2 0.2 0.2 1"/>
      <geom name="battery" class="visual" mesh="frame" pos="0 0 -0.01" euler="0 0 1.5708"/>
{props}
    </body>
  </worldbody>
</mujoco>
"""
    scene = """<mujoco model="scene"><include file="synthetic.xml"/>
  <worldbody><geom name="floor" type="plane" size="5 5 0.1"/></worldbody></mujoco>
"""
    return [("synthetic.xml", drone.encode(), "application/xml"),
            ("scene.xml", scene.encode(), "application/xml"),
            ("assets/frame.stl", box_stl(0.06, 0.06, 0.01), "model/stl"),
            ("assets/propeller.stl", box_stl(0.066, 0.006, 0.001), "model/stl")]


def write_flight(rec: FlightRecorder, duration_s: float, t0_s: float = 0.0) -> int:
    """Write `duration_s` of synthetic flight from t0_s; returns the number of steps."""
    internals = "/control/internals" in rec.topics
    n = int(round(duration_s / DT_S))
    write = rec.write
    for k in range(n):
        t = t0_s + k * DT_S
        alt = 1.0 - math.exp(-t / 2.0)
        vz = math.exp(-t / 2.0) / 2.0
        x, y = 0.2 * math.sin(0.5 * t), 0.2 * (1 - math.cos(0.5 * t))
        roll, pitch, yaw = 0.02 * math.sin(t), 0.03 * math.cos(t), 0.1 * t
        p, q, r = 0.02 * math.cos(t), -0.03 * math.sin(t), 0.1
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        cmd = 300 + 20 * math.sin(3 * t)
        w = 1200.0 + 40 * math.sin(3 * t)
        write("/sensors/imu", t, (0.1 * math.sin(t), 0.05, -G - 0.2 * math.cos(t), p, q, r))
        write("/sensors/sonar", t, (alt + 0.04,))
        write("/sensors/pressure", t, (101325.0 - 12.0 * alt,))
        write("/sensors/battery", t, (4.1 - 0.001 * t, 95.0 - 0.05 * t))
        write("/sensors/flow", t, (0.02 * math.cos(t), 0.02 * math.sin(t), float(k % 3 == 0)))
        write("/estimate", t, (roll, pitch, yaw, p, q, r, alt, vz, 0.02 * math.cos(t),
                               0.02 * math.sin(t), 0.02 * math.sin(t), 0.02 - 0.02 * math.cos(t)))
        write("/setpoint", t, (1.0, 0.0, 0.0, 0.0, 1.0))
        write("/control", t, (0.67, 1e-4 * math.sin(t), 1e-4 * math.cos(t), 2e-5))
        if internals:
            write("/control/internals", t, (1.0 - alt, 0.1 * t, -vz))
        write("/motors", t, (cmd, cmd + 1, cmd + 2, cmd + 3, w, -w, w, -w))
        write("/truth/pose", t, (x, -y, alt + 0.05, cy, 0.0, 0.0, sy))
        write("/truth/twist", t, (x, y, alt + 0.05, 0.1, 0.1, -vz, roll, pitch, yaw, p, q, r))
    return n


def synthetic_flight(path: str | Path | None, duration_s: float = 60.0,
                     flush_interval_s: float = 1.0) -> FlightRecorder:
    """Record a whole synthetic flight to `path` and close it; returns the recorder."""
    rec = FlightRecorder(path, {"controller": "synthetic", "seed": 0,
                                "mission": {"name": "synthetic", "duration_s": duration_s}},
                         model_files(), flush_interval_s=flush_interval_s)
    rec.declare("/control/internals", [("alt_p", "N"), ("alt_i", "N"), ("alt_d", "N")])
    rec.event(0.0, "info", "synthetic flight: takeoff")
    write_flight(rec, duration_s)
    rec.event(duration_s, "info", "synthetic flight: mission completed")
    rec.close()
    return rec
