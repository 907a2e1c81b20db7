"""`Plant`: the simulated Rolling Spider — MuJoCo rigid bodies + motors + battery + aerodynamics.

Per control period (`set_commands`, plain floats): the motor lag is integrated in closed form,
the battery discharges, ground effect and drag are evaluated once, and the actuator controls are
set; `advance(n)` then runs n MuJoCo steps in one call, with no Python per physics step.

Torques on the body, and why nothing is counted twice:
  * `thrust_i` (site actuator, gear (0,0,1, 0,0,+s_i k/b) about body up) applies the rotor's mean thrust along
    its axis and the aerodynamic drag torque (k/b) T of the propeller, which in steady state the
    motor passes to the body as reaction: the only place aerodynamic torque enters.
  * `spin_i` (joint motor on the propeller hinge) applies tau = I_p (w_end - w_now) / h: exactly
    the torque that accelerates the propeller's own inertia to the motor model's speed at the end
    of the period. MuJoCo applies its reaction -tau to the body (a joint torque acts on both
    sides), so spin-up/spin-down yaw torque and the gyroscopic coupling of the spinning rotors
    come from the rigid-body dynamics. The propeller feels no aerodynamic torque in MuJoCo, so
    the motor torque that balances drag, k w^2, is not applied a second time.
Total yaw reaction on the body: -(I_p dw/dt + k w^2) per rotor, as on the real drone.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from drone import frames
from drone.errors import ConfigError
from drone.model.aero import ground_effect_gain, linear_drag
from drone.model.battery import Battery
from drone.model.builder import rest_height_m
from drone.model.drone_model import GRAVITY_M_S2, DroneModel
from drone.model.motors import MotorBank
from drone.signals import Truth

STARTS = ("platform", "floor", "air")
AIR_START_HEIGHT_M = 1.0  # CoG height of start="air"
_NO_GROUND_GROUPS = np.array([1, 1, 0, 0, 0, 0], dtype=np.uint8)  # world geoms; not the drone's


class Plant:
    def __init__(self, model: DroneModel, *, physics_dt_s: float = 0.001, ground_effect: bool = True,
                 drag: bool = True, battery_soc: float = 1.0, thrust_scale: float = 1.0,
                 motor_scale=(1.0, 1.0, 1.0, 1.0), start: str = "platform",
                 mass_scale: float = 1.0, inertia_scale: float = 1.0) -> None:
        if not (isinstance(physics_dt_s, (int, float)) and 1e-5 <= physics_dt_s <= 0.01):
            raise ConfigError("plant.physics_dt_s", f"{physics_dt_s!r} s is outside [1e-5, 0.01]",
                              "use e.g. 0.001")
        if start not in STARTS:
            raise ConfigError("plant.start", f"unknown start {start!r}", f"choose one of {STARTS}")
        if not (math.isfinite(thrust_scale) and thrust_scale > 0):
            raise ConfigError("plant.thrust_scale", f"{thrust_scale!r} must be > 0", "e.g. 1.0")
        if len(motor_scale) != 4 or not all(math.isfinite(s) and s >= 0 for s in motor_scale):
            raise ConfigError("plant.motor_scale", f"{motor_scale!r} must be 4 values >= 0",
                              "e.g. (1, 1, 1, 1)")
        self.model = model
        self.physics_dt_s = float(physics_dt_s)
        self.ground_effect = bool(ground_effect)
        self.drag = bool(drag)
        self.start = start
        self.thrust_scale = float(thrust_scale)
        self.motor_scale = tuple(float(s) for s in motor_scale)
        self.mj_model = model.compile(physics_dt_s=self.physics_dt_s)
        self.mj_data = mujoco.MjData(self.mj_model)
        p = model.params
        self.motors = MotorBank(model.table, p.motor_tau_s, p.table_voltage_v, p.command_min,
                                p.command_max)
        self.battery = Battery(p.battery_capacity_ah, p.battery_v_full, p.battery_v_empty,
                               p.battery_r_ohm, p.hover_current_a, p.electronics_current_a,
                               model.weight_n / 4.0)
        self._resolve_names()
        self._scale_airframe(mass_scale, inertia_scale)
        self.wind_m_s = (0.0, 0.0, 0.0)  # air velocity, MuJoCo world axes (z up), m/s
        self.reset(battery_soc)

    def _scale_airframe(self, mass_scale: float, inertia_scale: float) -> None:
        """The true drone differs from the model the flight software was given (robustness
        campaigns): the total mass times `mass_scale` (mass added or removed at the main body's
        CoM) and the total inertia about the CoG times `inertia_scale` (the difference added to the
        main body's inertia tensor, re-diagonalized). The flight software keeps the nominal."""
        for name, v in (("plant.mass_scale", mass_scale), ("plant.inertia_scale", inertia_scale)):
            if not (math.isfinite(v) and 0.5 <= v <= 2.0):
                raise ConfigError(name, f"{v!r} is outside [0.5, 2]", "e.g. 1.1 for +10 %")
        if mass_scale == 1.0 and inertia_scale == 1.0:
            return
        m, b = self.mj_model, self._body
        m.body_mass[b] += (mass_scale - 1.0) * self.model.mass_kg
        if inertia_scale != 1.0:
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, m.body_iquat[b])
            r = rot.reshape(3, 3)
            full = r @ np.diag(m.body_inertia[b]) @ r.T
            full += (inertia_scale - 1.0) * np.asarray(self.model.total_props.inertia_kgm2)
            vals, vecs = np.linalg.eigh(full)
            if np.linalg.det(vecs) < 0:
                vecs[:, 0] = -vecs[:, 0]
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, vecs.reshape(9))
            m.body_inertia[b] = vals
            m.body_iquat[b] = quat
        mujoco.mj_setConst(m, self.mj_data)

    def set_wind(self, vx: float, vy: float, vz: float) -> None:
        """Air velocity (gusts) in MuJoCo world axes (z up), m/s: the drag model then acts on
        the air-relative velocity from the next `set_commands` on."""
        self.wind_m_s = (float(vx), float(vy), float(vz))

    # --- names resolved once -----------------------------------------------------------------
    def _resolve_names(self) -> None:
        m = self.mj_model
        obj = mujoco.mjtObj

        def oid(kind, name):
            i = mujoco.mj_name2id(m, kind, name)
            if i < 0:
                raise ConfigError(f"model.{name}", "missing from the compiled model",
                                  "rebuild it with `drone model export`")
            return i

        root = oid(obj.mjOBJ_JOINT, "root")
        self._qadr = int(m.jnt_qposadr[root])
        self._dadr = int(m.jnt_dofadr[root])
        self._body = oid(obj.mjOBJ_BODY, "rolling_spider")
        self._thrust = [oid(obj.mjOBJ_ACTUATOR, f"thrust{i}") for i in range(1, 5)]
        self._spin = [oid(obj.mjOBJ_ACTUATOR, f"spin{i}") for i in range(1, 5)]
        self._prop_dof = [int(m.jnt_dofadr[oid(obj.mjOBJ_JOINT, f"prop{i}_spin")]) for i in range(1, 5)]
        self._rotor_site = [oid(obj.mjOBJ_SITE, f"rotor{i}") for i in range(1, 5)]
        sens = lambda n: int(m.sensor_adr[oid(obj.mjOBJ_SENSOR, n)])  # noqa: E731
        self._acc = sens("imu_acc")
        self._sonar = sens("sonar")
        pz = self.model.prop_props.inertia_kgm2
        self._prop_izz = float(pz[2][2])  # about the hinge axis (the prop's CoM is on it)
        self._com_body = self.model.total_props.com_m  # CoG in the body frame (FLU)
        self._ray_pnt = np.zeros(3)
        self._ray_dir = np.array([0.0, 0.0, -1.0])
        self._ray_geom = np.zeros(1, dtype=np.int32)

    # --- episode -----------------------------------------------------------------------------
    def reset(self, battery_soc: float | None = None) -> None:
        """At rest on the takeoff platform (or floor / in the air, per `start`), motors stopped."""
        if battery_soc is not None:
            if not (isinstance(battery_soc, (int, float)) and 0.0 <= battery_soc <= 1.0):
                raise ConfigError("plant.battery_soc", f"{battery_soc!r} is outside [0, 1]",
                                  "give the state of charge as a fraction")
            self._soc0 = float(battery_soc)
        m, d = self.mj_model, self.mj_data
        mujoco.mj_resetData(m, d)
        self.battery.soc = self._soc0
        self.battery.current_a = self.battery.electronics_current_a
        self.motors.omega = [0.0, 0.0, 0.0, 0.0]
        p = self.model.params
        q = self._qadr
        if self.start == "platform":
            # on a sloped platform start high enough to clear its uphill side; it settles in
            # the first calibration cycles
            slope = math.tan(p.platform_tilt_rad) * (p.rotor_y_m + p.prop_radius_m)
            d.qpos[q + 2] = p.platform_height_m + rest_height_m(self.model) + slope
        elif self.start == "floor":
            d.qpos[q] = p.platform_half_m + 0.3  # beside the platform
            d.qpos[q + 2] = rest_height_m(self.model)
        else:
            d.qpos[q + 2] = AIR_START_HEIGHT_M
            self.battery.current_a = self.battery.hover_current_a
            self.motors.settle(self.hover_command, self.battery.voltage_v)
            for i, dof in enumerate(self._prop_dof):
                d.qvel[dof] = self.model.spin_dirs[i] * self.motors.omega[i]
        mujoco.mj_forward(m, d)
        self._warn0 = [d.warning[i].number for i in range(int(mujoco.mjtWarning.mjNWARNING))]
        self.thrust_n = [0.0, 0.0, 0.0, 0.0]  # mean thrust applied over the last period, N

    @property
    def hover_command(self) -> float:
        """Per-motor command holding the drone still at the battery's present state of charge
        (terminal voltage under the hover current), with this plant's thrust_scale."""
        b = self.battery
        v = b.ocv() - b.hover_current_a * b.r_ohm
        return self.model.command_for_thrust_at(self.model.weight_n / 4.0 / self.thrust_scale, v)

    # --- per control period ------------------------------------------------------------------
    def set_commands(self, commands, armed: bool, period_s: float) -> None:
        """Hold four motor commands (firmware units) for the next `period_s` seconds."""
        n = round(period_s / self.physics_dt_s)
        if n < 1 or abs(n * self.physics_dt_s - period_s) > 1e-9:
            raise ConfigError("plant.period_s", f"{period_s!r} s is not a whole multiple of the "
                              f"physics step {self.physics_dt_s} s", "choose matching rates")
        d = self.mj_data
        volts = self.battery.voltage_v
        thrust = self.motors.advance(commands, armed, volts, period_s)
        self.battery.discharge(thrust, period_s)
        p = self.model.params
        gains = self._ground_gains() if self.ground_effect else (1.0, 1.0, 1.0, 1.0)
        spin = self.model.spin_dirs
        applied = []
        for i in range(4):
            t = thrust[i] * self.thrust_scale * self.motor_scale[i] * gains[i]
            applied.append(t)
            d.ctrl[self._thrust[i]] = t
            w_end = spin[i] * self.motors.omega[i]
            d.ctrl[self._spin[i]] = self._prop_izz * (w_end - d.qvel[self._prop_dof[i]]) / period_s
        self.thrust_n = applied
        if self.drag:
            a = self._dadr
            wx, wy, wz = self.wind_m_s
            fx, fy, fz = linear_drag(d.qvel[a] - wx, d.qvel[a + 1] - wy, d.qvel[a + 2] - wz,
                                     p.drag_xy_n_s_m, p.drag_z_n_s_m)
            # xfrc acts at the body's own CoM; add the moment that moves it to the drone's CoG
            # (propellers included), so drag alone never pitches the drone
            b = self._body
            c, xi = d.subtree_com[b], d.xipos[b]
            rx, ry, rz = c[0] - xi[0], c[1] - xi[1], c[2] - xi[2]
            f = d.xfrc_applied[b]
            f[0], f[1], f[2] = fx, fy, fz
            f[3], f[4], f[5] = ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx

    def _ground_gains(self) -> list[float]:
        m, d, p = self.mj_model, self.mj_data, self.model.params
        out = []
        for sid in self._rotor_site:
            self._ray_pnt[:] = d.site_xpos[sid]
            h = mujoco.mj_ray(m, d, self._ray_pnt, self._ray_dir, _NO_GROUND_GROUPS, 1, -1, self._ray_geom)
            out.append(1.0 if h < 0 else ground_effect_gain(h, p.prop_radius_m, p.ground_effect_max_gain))
        return out

    def advance(self, n_substeps: int) -> None:
        """Run n physics steps with the held controls (one MuJoCo call)."""
        mujoco.mj_step(self.mj_model, self.mj_data, nstep=int(n_substeps))

    # --- outputs -----------------------------------------------------------------------------
    def truth(self) -> Truth:
        """Ground truth in firmware axes (via drone.frames). Pose and velocities are exact at
        the present time; the accelerometer and sonar come from MuJoCo's sensors, evaluated at
        the start of the last physics step."""
        d = self.mj_data
        qp, qv, sd = d.qpos, d.qvel, d.sensordata
        q, a = self._qadr, self._dadr
        w, x, y, z = float(qp[q + 3]), float(qp[q + 4]), float(qp[q + 5]), float(qp[q + 6])
        cx, cy, cz = self._com_body
        # rotate the body-frame CoG offset into the world: r = R(q) c
        rx = (1 - 2 * (y * y + z * z)) * cx + 2 * (x * y - w * z) * cy + 2 * (x * z + w * y) * cz
        ry = 2 * (x * y + w * z) * cx + (1 - 2 * (x * x + z * z)) * cy + 2 * (y * z - w * x) * cz
        rz = 2 * (x * z - w * y) * cx + 2 * (y * z + w * x) * cy + (1 - 2 * (x * x + y * y)) * cz
        wl = (float(qv[a + 3]), float(qv[a + 4]), float(qv[a + 5]))  # body-frame angular velocity
        # world angular velocity R wl, for v_cog = v_origin + omega x r
        ox = (1 - 2 * (y * y + z * z)) * wl[0] + 2 * (x * y - w * z) * wl[1] + 2 * (x * z + w * y) * wl[2]
        oy = 2 * (x * y + w * z) * wl[0] + (1 - 2 * (x * x + z * z)) * wl[1] + 2 * (y * z - w * x) * wl[2]
        oz = 2 * (x * z - w * y) * wl[0] + 2 * (y * z + w * x) * wl[1] + (1 - 2 * (x * x + y * y)) * wl[2]
        px, py, pz = frames.vec_to_frd(qp[q] + rx, qp[q + 1] + ry, qp[q + 2] + rz)
        vx, vy, vz = frames.vec_to_frd(qv[a] + oy * rz - oz * ry, qv[a + 1] + oz * rx - ox * rz,
                                       qv[a + 2] + ox * ry - oy * rx)
        roll, pitch, yaw = frames.quat_to_euler_frd(w, x, y, z)
        p_, q_, r_ = frames.vec_to_frd(*wl)
        fx, fy, fz = frames.vec_to_frd(sd[self._acc], sd[self._acc + 1], sd[self._acc + 2])
        sonar = float(sd[self._sonar])
        spin = self.model.spin_dirs
        om = self.motors.omega
        return Truth(
            t_s=float(d.time), x_m=float(px), y_m=float(py), alt_m=float(-pz),
            vx_m_s=float(vx), vy_m_s=float(vy), vz_m_s=float(vz),
            roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, qw=w, qx=x, qy=y, qz=z,
            p_rad_s=p_, q_rad_s=q_, r_rad_s=r_,
            fx_m_s2=float(fx), fy_m_s2=float(fy), fz_m_s2=float(fz),
            sonar_range_m=sonar if sonar >= 0.0 else math.inf,
            battery_v=self.battery.voltage_v, battery_soc=self.battery.soc,
            rotor_speed_rad_s=(spin[0] * om[0], spin[1] * om[1], spin[2] * om[2], spin[3] * om[3]),
            tilt_rad=frames.tilt_from_quat(w, x, y, z),
        )

    def health(self) -> str | None:
        """None while the simulation is sound; otherwise why it diverged."""
        d = self.mj_data
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            return f"non-finite MuJoCo state at t = {d.time:.3f} s"
        for i, n0 in enumerate(self._warn0):
            n = d.warning[i].number
            if n > n0:
                name = mujoco.mjtWarning(i).name
                return f"MuJoCo warning {name} ({n - n0} times) by t = {d.time:.3f} s"
        return None

    @property
    def weight_n(self) -> float:
        return self.model.mass_kg * GRAVITY_M_S2
