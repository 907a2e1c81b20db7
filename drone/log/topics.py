"""The single declaration of every flight-log topic: name, fields with units, schema, meaning.

A topic of kind "doubles" is a flat protobuf message `drone.log.<message>` whose fields are all
`double`, numbered 1..n in declaration order (see `drone.log.wire`). Field names follow
`drone.signals`. Two topics use Foxglove's well-known schemas so that Foxglove's 3D panel and
Rerun's MCAP loader understand them: `/truth/pose` (foxglove.PoseInFrame) and `/tf`
(foxglove.FrameTransform, world -> drone), both written by one `write("/truth/pose", ...)`.
`/events` uses foxglove.Log. Log time is simulation time in nanoseconds.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from drone.errors import LogError

LOG_SCHEMA_VERSION = 1  # bump when a topic or field changes meaning; readers refuse newer logs

KINDS = ("doubles", "pose", "tf", "events", "image")


@dataclass(frozen=True)
class Field:
    name: str
    unit: str  # SI unit, "1" for dimensionless, "" for text


@dataclass(frozen=True)
class Topic:
    name: str  # MCAP topic, e.g. "/sensors/imu"
    message: str  # protobuf message name: "Imu" (-> drone.log.Imu) or "foxglove.PoseInFrame"
    fields: tuple[Field, ...]  # values of one write(), in order (not the time)
    description: str  # frames and meaning; stored in the channel's metadata
    kind: str = "doubles"  # one of KINDS

    @property
    def field_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    @property
    def schema_name(self) -> str:
        return self.message if "." in self.message else f"drone.log.{self.message}"

    @property
    def writable(self) -> bool:
        """False for /tf, which the recorder derives from /truth/pose."""
        return self.kind != "tf"


def _f(spec: str) -> tuple[Field, ...]:
    """'acc_x:m/s^2 acc_y:m/s^2' -> Fields."""
    out = []
    for item in spec.split():
        name, _, unit = item.partition(":")
        out.append(Field(name, unit))
    return tuple(out)


_POSE_FIELDS = _f("x_m:m y_m:m z_m:m qw:1 qx:1 qy:1 qz:1")
_WORLD = ("MuJoCo world frame: x forward (initial heading), y left, z up, origin on the floor; "
          "quaternion of the drone body (FLU) in that frame")

_ALL = (
    Topic("/sensors/imu", "Imu", _f("acc_x:m/s^2 acc_y:m/s^2 acc_z:m/s^2 gyro_x:rad/s "
                                    "gyro_y:rad/s gyro_z:rad/s"),
          "IMU as the firmware reads it, body axes FRD (x forward, y right, z down); "
          "level at rest acc_z ~ -g"),
    Topic("/sensors/sonar", "Sonar", _f("sonar_m:m"), "downward ultrasonic range"),
    Topic("/sensors/pressure", "Pressure", _f("pressure_pa:Pa"), "static pressure"),
    Topic("/sensors/battery", "Battery", _f("battery_v:V battery_pct:%"),
          "battery terminal voltage and charge (0..100)"),
    Topic("/sensors/flow", "OpticalFlow", _f("flow_vx_m_s:m/s flow_vy_m_s:m/s flow_valid:1"),
          "downward camera's optical-flow ground velocity, body x/y; flow_valid 1 on a fresh "
          "frame (60 Hz, above ~0.2 m), else 0"),
    Topic("/estimate", "Estimate", _f("roll_rad:rad pitch_rad:rad yaw_rad:rad p_rad_s:rad/s "
                                      "q_rad_s:rad/s r_rad_s:rad/s alt_m:m vz_up_m_s:m/s "
                                      "vx_m_s:m/s vy_m_s:m/s x_m:m y_m:m"),
          "estimator output: ZYX Euler angles and rates of the FRD body, altitude and vertical "
          "speed up positive, horizontal velocity along body x/y, horizontal position from the "
          "takeoff point (x forward, y right in the heading at calibration; compare with "
          "/truth/twist x_m, y_m minus their first values)"),
    Topic("/setpoint", "Setpoint", _f("alt_m:m roll_rad:rad pitch_rad:rad yaw_rad:rad armed:1"),
          "mission setpoint; armed is 0 or 1"),
    Topic("/control", "Control", _f("thrust_n:N tau_x_nm:N*m tau_y_nm:N*m tau_z_nm:N*m"),
          "controller output: collective thrust and body torques, FRD"),
    Topic("/motors", "Motors", _f("cmd1:1 cmd2:1 cmd3:1 cmd4:1 omega1:rad/s omega2:rad/s "
                                  "omega3:rad/s omega4:rad/s"),
          "motor commands (0..500 firmware units; 1 front left, 2 front right, 3 rear right, "
          "4 rear left) and rotor speeds signed by spin direction"),
    Topic("/truth/pose", "foxglove.PoseInFrame", _POSE_FIELDS,
          "ground-truth pose, frame_id 'world'. " + _WORLD, kind="pose"),
    Topic("/tf", "foxglove.FrameTransform", _POSE_FIELDS,
          "ground truth as transform world -> drone, derived from /truth/pose. " + _WORLD,
          kind="tf"),
    Topic("/truth/twist", "TruthTwist",
          _f("x_m:m y_m:m alt_m:m vx_m_s:m/s vy_m_s:m/s vz_m_s:m/s roll_rad:rad pitch_rad:rad "
             "yaw_rad:rad p_rad_s:rad/s q_rad_s:rad/s r_rad_s:rad/s"),
          "ground truth in firmware axes (drone.signals.Truth): world x forward, y right, "
          "altitude up, velocity z down; FRD body rates"),
    Topic("/events", "foxglove.Log", _f("level: text:"),
          "supervisor events (foxglove.Log: level, message)", kind="events"),
)

TOPICS: dict[str, Topic] = {t.name: t for t in _ALL}

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def doubles_topic(name: str, fields, description: str = "", message: str | None = None) -> Topic:
    """Declare an extra flat topic (controller internals, /firmware/pil, ...).

    `fields`: names, or (name, unit) pairs. Raises LogError on a bad name or duplicate field.
    """
    items = []
    for f in fields:
        fname, unit = (f, "") if isinstance(f, str) else (str(f[0]), str(f[1]))
        if not _NAME.match(fname):
            raise LogError(f"topic {name} field {fname!r}", "not a valid field name",
                           "use letters, digits and _ (a protobuf field name)")
        items.append(Field(fname, unit))
    names = [f.name for f in items]
    if len(set(names)) != len(names) or not names:
        raise LogError(f"topic {name}", f"fields must be unique and non-empty, got {names}")
    if not name.startswith("/"):
        raise LogError(f"topic {name!r}", "topic names start with '/'", "e.g. /control/internals")
    if message is None:
        message = "".join(p.capitalize() for p in re.split(r"[^A-Za-z0-9]+", name) if p)
    return Topic(name, message, tuple(items), description or f"{name} (declared at run time)")


def image_topic(name: str, description: str) -> Topic:
    """A topic of camera frames as foxglove.CompressedImage (format "png", the bytes), which
    Foxglove's Image panel shows; `FlightRecorder.image` writes it."""
    if not name.startswith("/"):
        raise LogError(f"topic {name!r}", "topic names start with '/'", "e.g. /camera/image")
    return Topic(name, "foxglove.CompressedImage", _f("format: data:"), description, kind="image")


# --- the frame: the topics logged every cycle, in this order, and where each value comes from --
# One declaration for every engine: the Python loop's values, the C kernel's row layout and the
# flight-software outputs the kernel wires into its rows all derive from FRAME (see
# `frame_sources`). A source is "<kind>:<prefix>" applied to every field of the topic, or a
# per-field {field: "<kind>:<name>"}. Kinds:
#   reading   a SensorReadings field the flight software got this cycle
#   output    a flight-software output (drone.kernel's names: est_*, sp_*, u_*, int_*)
#   command   motor command k (0..3) of this cycle, firmware units
#   truth     a field of the plant's Truth at the cycle's start (w1..w4: rotor speeds, signed)
#   world     the CoG position in MuJoCo's world (x, y, z up): drone.frames.vec_from_frd of Truth
FRAME = (
    ("/sensors/imu", "reading:"),
    ("/sensors/sonar", "reading:"),
    ("/sensors/pressure", "reading:"),
    ("/sensors/battery", "reading:"),
    ("/sensors/flow", "reading:"),
    ("/estimate", "output:est_"),
    ("/setpoint", "output:sp_"),
    ("/control", "output:u_"),
    ("/motors", {**{f"cmd{k + 1}": f"command:{k}" for k in range(4)},
                 **{f"omega{k + 1}": f"truth:w{k + 1}" for k in range(4)}}),
    ("/truth/pose", {"x_m": "world:0", "y_m": "world:1", "z_m": "world:2", "qw": "truth:qw",
                     "qx": "truth:qx", "qy": "truth:qy", "qz": "truth:qz"}),
    ("/truth/twist", "truth:"),
    ("/setpoint/modes", "output:sp_"),  # declared at run time (drone.flight_setup)
    ("/control/internals", "output:int_"),  # declared at run time, when a controller has terms
)
FRAME_TOPICS = tuple(name for name, _ in FRAME)


def setpoint_modes_topic() -> Topic:
    """/setpoint/modes: declared by each flight (not every log has it), fields from
    drone.signals.SETPOINT_EXTRAS."""
    from drone.signals import SETPOINT_EXTRA_UNITS, SETPOINT_EXTRAS

    return doubles_topic("/setpoint/modes", list(zip(SETPOINT_EXTRAS, SETPOINT_EXTRA_UNITS)),
                         "the setpoint's per-axis modes (x, y: 0 position, 1 velocity, "
                         "2 attitude; z: 0 position, 1 velocity; yaw: 0 angle, 1 rate) "
                         "and their references, as the controller got them")


def internals_topic(fields, description: str = "controller terms") -> Topic:
    """/control/internals with a controller's own term names."""
    return doubles_topic("/control/internals", fields, description, message="ControlInternals")


def flight_frame_topics(internal_fields, description: str = "controller terms") -> list[Topic]:
    """The frame's topics for a flight whose controller logs these terms (none: no
    /control/internals)."""
    out = [TOPICS[n] for n in FRAME_TOPICS if n in TOPICS] + [setpoint_modes_topic()]
    if internal_fields:
        out.append(internals_topic(internal_fields, description))
    return out
SOURCE_KINDS = ("reading", "output", "command", "truth", "world")


def frame_sources(topics) -> list[tuple[str, str]]:
    """(kind, name) of every value of a frame of these `Topic`s (FRAME's topics, in its order),
    in the order `Frame.write` takes them."""
    rules = dict(FRAME)
    out = []
    for t in topics:
        if t.name not in rules:
            raise LogError(f"frame topic {t.name}", "has no source in drone.log.topics.FRAME",
                           "declare where its values come from there")
        rule = rules[t.name]
        for f in t.field_names:
            src = rule[f] if isinstance(rule, dict) else rule + f
            kind, _, name = src.partition(":")
            out.append((kind, name))
    return out
