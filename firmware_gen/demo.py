"""A small controller in the flight software's traceable style, exercising every IR op.

Complementary attitude filter (atan2, sqrt-gated accelerometer trust), yaw integration with
wrap_pi, sonar altitude filter, altitude PID with clamped integrator, attitude PD, X mixer with
thrust-table inversion (interp) and a motor cut (select/logical). It is the generator's
self-test and the `drone firmware` fallback until the real flight software is traced; it is not
tuned to fly well.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from drone.frames import GRAVITY_M_S2
from drone.fsw import ops
from drone.model.thrust_table import ThrustTable
from firmware_gen.capture import OutputDecl

G = GRAVITY_M_S2
DT = 0.005  # s, 200 Hz
TABLE = Path(__file__).resolve().parents[1] / "models" / "rolling_spider" / "thrust_stand.csv"

INPUT_RANGES = {  # declared ranges of the sensor readings the firmware sees (SI, FRD)
    "acc_x": (-40.0, 40.0), "acc_y": (-40.0, 40.0), "acc_z": (-40.0, 40.0),  # m/s^2
    "gyro_x": (-35.0, 35.0), "gyro_y": (-35.0, 35.0), "gyro_z": (-35.0, 35.0),  # rad/s
    "sonar_m": (0.0, 5.0),  # m
    "alt_sp_m": (0.0, 3.0),  # m
    "armed": (0.0, 1.0),  # 0/1
}
OUTPUTS = {f"m{i}": OutputDecl(0.0, 500.0, word=16) for i in range(1, 5)}


@dataclass(frozen=True)
class DemoConfig:
    mass_kg: float = 0.068
    arm_m: float = 0.0442  # rotor arm projected on x and y
    yaw_coef_m: float = 0.0064  # yaw torque per thrust
    filter_alpha: float = 0.98  # complementary filter weight on the gyro
    alt_alpha: float = 0.1  # sonar low-pass weight per step
    kp_alt: float = 0.6  # N/m
    ki_alt: float = 0.3  # N/(m s)
    kd_alt: float = 0.25  # N s/m
    i_lim: float = 0.3  # N
    kp_att: float = 0.01  # N m/rad
    kd_att: float = 0.002  # N m s/rad
    kp_yaw: float = 0.004  # N m/rad
    tilt_cut_rad: float = 1.0
    cmd: tuple[float, ...] = field(default_factory=tuple)  # motor command table
    thrust: tuple[float, ...] = field(default_factory=tuple)  # N per motor, same rows


def default_config() -> DemoConfig:
    t = ThrustTable.load(TABLE)
    return DemoConfig(cmd=(0.0,) + t.command, thrust=(0.0,) + t.thrust_n)


class Attitude:
    STATE_FIELDS = ("roll", "pitch", "yaw")
    STATE_RANGES = {"roll": (-3.2, 3.2), "pitch": (-3.2, 3.2), "yaw": (-3.2, 3.2)}  # rad

    def __init__(self, cfg: DemoConfig) -> None:
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        self.roll = self.pitch = self.yaw = 0.0

    def step(self, ax, ay, az, p, q, r):
        a = self.cfg.filter_alpha
        norm = ops.sqrt(ax * ax + ay * ay + az * az)
        w = ops.select(ops.absolute(norm - G) < 1.5, 1.0 - a, 0.0)
        roll_acc = ops.atan2(-ay, -az)
        pitch_acc = ops.atan2(ax, ops.sqrt(ay * ay + az * az))
        roll_g = ops.wrap_pi(self.roll + p * DT)
        pitch_g = ops.clamp(self.pitch + q * DT, -1.6, 1.6)
        self.roll = ops.wrap_pi(roll_g + w * ops.wrap_pi(roll_acc - roll_g))
        self.pitch = pitch_g + w * (pitch_acc - pitch_g)
        self.yaw = ops.wrap_pi(self.yaw + r * DT)
        return self.roll, self.pitch, self.yaw


class Altitude:
    STATE_FIELDS = ("alt", "alt_prev", "integral")
    STATE_RANGES = {"alt": (-0.5, 5.5), "alt_prev": (-0.5, 5.5), "integral": (-0.5, 0.5)}

    def __init__(self, cfg: DemoConfig) -> None:
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        self.alt = self.alt_prev = self.integral = 0.0

    def step(self, sonar, cos_tilt, alt_sp, armed):
        c = self.cfg
        self.alt_prev = self.alt
        self.alt = self.alt + c.alt_alpha * (sonar * cos_tilt - self.alt)
        err = alt_sp - self.alt
        self.integral = ops.select(armed, ops.clamp(self.integral + c.ki_alt * err * DT,
                                                    -c.i_lim, c.i_lim), 0.0)
        vz = (self.alt - self.alt_prev) / DT
        return c.mass_kg * G + c.kp_alt * err + self.integral - c.kd_alt * vz


class Mixer:
    STATE_FIELDS = ()

    def __init__(self, cfg: DemoConfig) -> None:
        self.cfg = cfg

    def step(self, thrust, tx, ty, tz, cut):
        c = self.cfg
        fx, fy, fz = tx / (4 * c.arm_m), ty / (4 * c.arm_m), tz / (4 * c.yaw_coef_m)
        per = thrust / 4
        mot = (per + fx + fy - fz, per - fx + fy + fz, per - fx - fy - fz, per + fx - fy + fz)
        out = []
        for f in mot:
            f = ops.clamp(f, 0.0, c.thrust[-1])
            cmd = ops.maximum(ops.interp(c.thrust, c.cmd, f), 10.0)
            out.append(ops.select(cut, 0.0, cmd))
        return out


class DemoController:
    """Sensor readings + altitude setpoint -> four motor commands (floats, 0..500)."""

    def __init__(self, cfg: DemoConfig | None = None) -> None:
        self.cfg = cfg or default_config()
        self.att = Attitude(self.cfg)
        self.alt = Altitude(self.cfg)
        self.mix = Mixer(self.cfg)

    def components(self) -> dict:
        return {"att": self.att, "alt": self.alt}

    def reset(self) -> None:
        self.att.reset()
        self.alt.reset()

    def step(self, i: dict) -> dict:
        c = self.cfg
        roll, pitch, yaw = self.att.step(i["acc_x"], i["acc_y"], i["acc_z"], i["gyro_x"],
                                         i["gyro_y"], i["gyro_z"])
        tilt2 = roll * roll + pitch * pitch
        cos_tilt = ops.clamp(1.0 - 0.5 * tilt2, 0.5, 1.0)
        armed = i["armed"] > 0.5
        thrust = self.alt.step(i["sonar_m"], cos_tilt, i["alt_sp_m"], armed)
        tx = -c.kp_att * roll - c.kd_att * i["gyro_x"]
        ty = -c.kp_att * pitch - c.kd_att * i["gyro_y"]
        tz = -c.kp_yaw * ops.wrap_pi(yaw) - c.kd_att * i["gyro_z"]
        cut = ops.logical_or(ops.logical_not(armed), tilt2 > c.tilt_cut_rad**2)
        m = self.mix.step(thrust, tx, ty, tz, cut)
        return {"m1": m[0], "m2": m[1], "m3": m[2], "m4": m[3]}


def trace_demo(name: str = "demo_ctrl"):
    """The demo controller's IR graph."""
    from firmware_gen.capture import trace_controller

    ctl = DemoController()
    return trace_controller(name, ctl.step, INPUT_RANGES, ctl.components(), OUTPUTS,
                            prefixes=("drone.fsw", "firmware_gen.demo"))
