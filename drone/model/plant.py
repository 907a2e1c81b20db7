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

import collections
import ctypes
import math

import mujoco
import numpy as np

from drone import frames
from drone.errors import ConfigError
from drone.model import cycle
from drone.model.battery import CURVE_SHAPE, CURVE_SOC, Battery
from drone.model.builder import rest_height_m
from drone.model.effects import check_effects
from drone.model.engine import INT, MAX_EFFECT_P, REAL
from drone.model.drone_model import GRAVITY_M_S2, DroneModel
from drone.model.motors import MotorBank
from drone.signals import Truth

STARTS = ("platform", "floor", "air")
AIR_START_HEIGHT_M = 1.0  # CoG height of start="air"
GROUND_EFFECT_CEILING_M = 1.0  # CoG height above which ground effect is < 1e-4 and skipped
SETTLE_STEPS = 200  # physics steps a resting start settles for before t = 0 (0.2 s at 1 kHz)
WARNING_CHECK_EVERY = 10  # health() calls between reads of MuJoCo's warning counters
_NO_GROUND_GROUPS = np.array([1, 1, 0, 0, 0, 0], dtype=np.uint8)  # world geoms; not the drone's
_SENSOR_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
_CONTACT_OFF = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
_CONSTRAINT_OFF = int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
CONTACT_SLACK_M = 1e-3  # added to contact_free_height's bound (m): only ever more collision work
# MuJoCo's warning texts, newest last. MuJoCo's own handler prints them and appends them to
# MUJOCO_LOG.TXT in the working directory; the flights report them as events instead
# (Plant.warnings), in either engine (the C kernel calls the same libmujoco).
MUJOCO_WARNINGS: collections.deque = collections.deque(maxlen=16)


def _collect_warning(text: str) -> None:
    MUJOCO_WARNINGS.append(text)


N_WARNING = int(mujoco.mjtWarning.mjNWARNING)  # MuJoCo's warning kinds (as in mujoco.h)
class mujoco_timers_off:
    """MuJoCo's profiling timers (`mjData.timer`) off within the block: the mujoco Python
    package installs a clock as `mjcb_time`, which MuJoCo calls twice for each of a step's
    dozen timed stages, a quarter of a step of this small model; timing never changes the
    state. The C kernel does
    the same around its cycles. Restored on exit (a user's timer callback included)."""

    _var = None

    def __enter__(self):
        cls = type(self)
        if cls._var is None:
            from drone.kernel import _libmujoco

            cls._var = ctypes.c_void_p.in_dll(_libmujoco(), "mjcb_time")
        self._saved = cls._var.value
        cls._var.value = None
        return self

    def __exit__(self, *exc) -> None:
        type(self)._var.value = self._saved


def contact_free_height(m: mujoco.MjModel, body: int) -> tuple[float, int]:
    """Collision work only where a contact can occur: (z, flags). While the origin of `body`
    (the drone's root body) is higher than z (world, m), none of the collision geoms of its
    subtree is within MuJoCo's contact margin of any other collision geom, so collision
    detection finds nothing and a physics step with `flags` added to the disable flags
    (mjDSBL_CONTACT; and mjDSBL_CONSTRAINT when contacts are the model's only constraints)
    computes the same state bit for bit (tests/test_contact_gate.py flies whole flights both
    ways and compares every logged value).

    The bound: every drone collision geom lies within `reach` of the body origin (its offset
    plus bounding radius, plus each child body's offset and twice its hinge or ball joint's
    offset along the chain); every other collision geom lies below `top` (the top of a static
    geom's bounding box; an upward-facing plane's height); the contact margin is at
    most the largest geom or pair margin (or the override's). z = top + reach + margin +
    CONTACT_SLACK_M; +inf
    (never skipped) when a bound does not exist: a drone plane or slide joint, a tilted plane,
    a moving or mocap obstacle."""
    inf = (math.inf, 0)
    if m.body_rootid[body] != body:
        return inf
    collide = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
    if m.npair:  # explicit pairs collide whatever their geoms' contype and conaffinity
        collide[m.pair_geom1] = True
        collide[m.pair_geom2] = True
    sub = m.body_rootid == body  # the drone's bodies
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # the static geoms' poses (the model's, not the state's)
    reach, top = 0.0, -math.inf
    for g in np.flatnonzero(collide):
        b = int(m.geom_bodyid[g])
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            if sub[b] or m.body_weldid[b] != 0 or m.body_mocapid[b] >= 0 or d.geom_xmat[g][8] != 1.0:
                return inf
            top = max(top, float(d.geom_xpos[g][2]))
        elif sub[b]:
            r = float(np.linalg.norm(m.geom_pos[g])) + float(m.geom_rbound[g])
            while b != body:
                for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                    if m.jnt_type[j] not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_BALL):
                        return inf
                    r += 2.0 * float(np.linalg.norm(m.jnt_pos[j]))
                r += float(np.linalg.norm(m.body_pos[b]))
                b = int(m.body_parentid[b])
            reach = max(reach, r)
        elif m.body_weldid[b] != 0 or m.body_mocapid[b] >= 0:
            return inf
        else:  # the top of its bounding box (MuJoCo's geom_aabb, in the geom's frame) in the world
            rz = d.geom_xmat[g][6:9]
            c, h = m.geom_aabb[g][:3], m.geom_aabb[g][3:]
            top = max(top, float(d.geom_xpos[g][2] + rz @ c + np.abs(rz) @ h))
    if top == -math.inf:
        top = -1e9  # nothing to touch
    margin = max([0.0, *m.geom_margin[collide], *(m.pair_margin if m.npair else [])])
    if m.opt.enableflags & mujoco.mjtEnableBit.mjENBL_OVERRIDE:
        margin = max(margin, float(m.opt.o_margin))
    only_contacts = (m.neq == 0 and m.nflex == 0 and not m.jnt_limited.any()
                     and not (m.ntendon and (m.tendon_limited.any()
                                             or (m.tendon_frictionloss > 0).any()))
                     and not (m.dof_frictionloss > 0).any())
    flags = _CONTACT_OFF | (_CONSTRAINT_OFF if only_contacts else 0)
    return top + reach + float(margin) + CONTACT_SLACK_M, flags


class Plant:
    # what the C kernel holds of the plant itself (drone.model.engine; values: engine_state)
    ENGINE_FIELDS = (
        # MuJoCo addresses (ids, adr), resolved here
        ("qadr", INT, 1), ("dadr", INT, 1), ("body", INT, 1), ("acc_adr", INT, 1),
        ("sonar_adr", INT, 1), ("prop_dof", INT, 4), ("prop_qadr", INT, 4), ("rotor_site", INT, 4),
        ("n_sub", INT, 1),
        # collision only where a contact can occur (contact_free_height): above free_z (m, the
        # body origin's world z) the physics steps add free_flags (mjDSBL_*)
        ("free_flags", INT, 1), ("free_z", REAL, 1),
        # options and MuJoCo's health check
        ("ground_effect", INT, 1), ("drag", INT, 1), ("effects", INT, 1), ("warn_every", INT, 1),
        ("health_calls", INT, 1), ("warn0", INT, N_WARNING),
        # parameters
        ("frd_sign", REAL, 3),  # drone.frames.FRD_SIGNS
        ("dt", REAL, 1), ("prop_izz", REAL, 1), ("com_body", REAL, 3), ("sub_off", REAL, 3),
        ("spin", REAL, 4), ("motor_gain", REAL, 4), ("prop_radius", REAL, 1), ("ge_max", REAL, 1),
        ("ge_ceiling", REAL, 1), ("drag_xy", REAL, 1), ("drag_z", REAL, 1), ("wind", REAL, 3),
        ("turb", REAL, 4),  # the rotors' inflow turbulence factors (cycle.rotor_turbulence)
        ("effect_p", REAL, MAX_EFFECT_P))  # the plant effects' parameters (drone.model.effects)

    def __init__(self, model: DroneModel, *, physics_dt_s: float = 0.001, ground_effect: bool = True,
                 drag: bool = True, battery_soc: float = 1.0, thrust_scale: float = 1.0,
                 motor_scale=(1.0, 1.0, 1.0, 1.0), start: str = "platform",
                 mass_scale: float = 1.0, inertia_scale: float = 1.0, effects=(),
                 contact_gate: bool = True, motor_tau_scale: float = 1.0) -> None:
        """`contact_gate`: skip collision detection in the physics steps where no contact can
        occur (`contact_free_height`; the flight is the same bit for bit either way).
        `motor_tau_scale` scales the model's motor time constant in this plant alone (the flight
        software, designed from the model, does not know: `drone sweep`'s motor_tau variation)."""
        if not (isinstance(physics_dt_s, (int, float)) and 1e-5 <= physics_dt_s <= 0.01):
            raise ConfigError("plant.physics_dt_s", f"{physics_dt_s!r} s is outside [1e-5, 0.01]",
                              "use e.g. 0.001")
        if start not in STARTS:
            raise ConfigError("plant.start", f"unknown start {start!r}", f"choose one of {STARTS}")
        if not (math.isfinite(thrust_scale) and thrust_scale > 0):
            raise ConfigError("plant.thrust_scale", f"{thrust_scale!r} must be > 0", "e.g. 1.0")
        if not (isinstance(motor_tau_scale, (int, float)) and math.isfinite(motor_tau_scale)
                and motor_tau_scale > 0):
            raise ConfigError("plant.motor_tau_scale", f"{motor_tau_scale!r} must be > 0", "e.g. 1.0")
        if len(motor_scale) != 4 or not all(math.isfinite(s) and s >= 0 for s in motor_scale):
            raise ConfigError("plant.motor_scale", f"{motor_scale!r} must be 4 values >= 0",
                              "e.g. (1, 1, 1, 1)")
        self.effects = check_effects(effects)  # user plant effects (drone.model.effects)
        self._effect_p = tuple(v for e in self.effects for v in e.vector())
        mujoco.set_mju_user_warning(_collect_warning)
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
        self.motors = MotorBank(model.table, p.motor_tau_s * float(motor_tau_scale), p.table_voltage_v,
                                *model.command_range, p.motor_voltage_exponent)
        self.battery = Battery(p.battery_capacity_ah, p.battery_v_full, p.battery_v_empty,
                               p.battery_r_ohm, p.hover_current_a, p.electronics_current_a,
                               model.weight_n / 4.0, p.battery_rp_ohm, p.battery_tau_p_s)
        self._resolve_names()
        self._scale_airframe(mass_scale, inertia_scale)
        self.contact_gate = bool(contact_gate)
        self._free_z, self._free_flags = (contact_free_height(self.mj_model, self._body)
                                          if self.contact_gate else (math.inf, 0))
        self.wind_m_s = (0.0, 0.0, 0.0)  # air velocity, MuJoCo world axes (z up), m/s
        self.turbulence = (1.0, 1.0, 1.0, 1.0)  # each rotor's thrust factor (its inflow), 1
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

    def set_turbulence(self, factors) -> None:
        """Each rotor's thrust factor from its inflow's turbulence (cycle.rotor_turbulence;
        drone.wind.Air makes them) from the next `set_commands` on."""
        self.turbulence = tuple(float(f) for f in factors)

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
        if self._thrust != [0, 1, 2, 3] or self._spin != [4, 5, 6, 7]:  # ctrl is set as one row
            raise ConfigError("model actuators", "expected thrust1..4 then spin1..4",
                              "rebuild the model with `drone model export`")
        props = [oid(obj.mjOBJ_JOINT, f"prop{i}_spin") for i in range(1, 5)]
        self._prop_dof = [int(m.jnt_dofadr[j]) for j in props]
        self._prop_qadr = [int(m.jnt_qposadr[j]) for j in props]
        self._rotor_site = [oid(obj.mjOBJ_SITE, f"rotor{i}") for i in range(1, 5)]
        sens = lambda n: int(m.sensor_adr[oid(obj.mjOBJ_SENSOR, n)])  # noqa: E731
        self._acc = sens("imu_acc")
        self._sonar = sens("sonar")
        pz = self.model.prop_props.inertia_kgm2
        self._prop_izz = float(pz[2][2])  # about the hinge axis (the prop's CoM is on it)
        self._com_body = self.model.total_props.com_m  # CoG in the body frame (FLU)
        self._kin = [0.0] * len(cycle.KIN)
        self._ctrl = [0.0] * 8
        self._wrench = [0.0] * 6
        self._truth = [0.0] * len(cycle.TRUTH)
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
        # thrust per table thrust: the airframe's motor efficiencies, this flight's spread
        self._motor_gain = tuple(self.thrust_scale * k * e
                                 for k, e in zip(self.motor_scale, self.model.motor_eff))
        self.battery.soc = self._soc0
        self.battery.rest(self.battery.electronics_current_a)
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
            self.battery.rest(self.battery.hover_current_a)
            self.motors.settle(self.hover_command, self.battery.voltage_v)
            for i, dof in enumerate(self._prop_dof):
                d.qvel[dof] = self.model.spin_dirs[i] * self.motors.omega[i]
        mujoco.mj_forward(m, d)
        if self.start != "air":  # let it settle onto its contacts, so t = 0 is truly at rest
            for _ in range(SETTLE_STEPS):
                mujoco.mj_step(m, d)
            d.time = 0.0
            d.qvel[:] = 0.0
            mujoco.mj_forward(m, d)
        self._warn0 = [d.warning[i].number for i in range(N_WARNING)]
        self.thrust_n = [0.0, 0.0, 0.0, 0.0]  # mean thrust applied over the last period, N
        self._period = None  # control period last checked by set_commands, s
        self._health_calls = 0
        # body CoM -> whole-drone (subtree) CoM, in the body frame: constant, since each
        # propeller's CoM lies on its hinge axis
        b = self._body
        off = d.subtree_com[b] - d.xipos[b]
        self._sub_off = tuple(float(v) for v in d.xmat[b].reshape(3, 3).T @ off)

    @property
    def hover_command(self) -> float:
        """Per-motor command holding the drone still at the battery's present state of charge
        (terminal voltage under the settled hover current), with this plant's motor gains."""
        b = self.battery
        v = b.ocv() - b.hover_current_a * (b.r_ohm + b.rp_ohm)
        gain = sum(self._motor_gain) / 4.0
        return self.model.command_for_thrust_at(self.model.weight_n / 4.0 / gain, v)

    # --- per control period ------------------------------------------------------------------
    def set_commands(self, commands, armed: bool, period_s: float) -> None:
        """Hold four motor commands (firmware units) for the next `period_s` seconds."""
        if period_s != self._period:
            n = round(period_s / self.physics_dt_s)
            if n < 1 or abs(n * self.physics_dt_s - period_s) > 1e-9:
                raise ConfigError("plant.period_s", f"{period_s!r} s is not a whole multiple of "
                                  f"the physics step {self.physics_dt_s} s", "choose matching rates")
            self._period = period_s
            self._mot = self.motors.constants(period_s)
            self._bat = self.battery.constants(period_s)
        d = self.mj_data
        kin = self._kinematics()  # fresh CoG height, velocity and drag arm
        if cycle.ground_effect_on(kin, 1 if self.ground_effect else 0, GROUND_EFFECT_CEILING_M):
            gains = self._ground_gains()  # (the state's: the same before or after the motors)
        else:
            gains = (1.0, 1.0, 1.0, 1.0)
        qv, t, p, bat = d.qvel, self.model.table, self.model.params, self.battery
        ctrl, f, thrust = self._ctrl, self._wrench, [0.0] * 4
        bs = [bat.soc, bat.current_a, bat.vp_v]
        cycle.plant_period([float(c) for c in commands], 1 if armed else 0, period_s, kin, gains,
                           [qv[i] for i in self._prop_dof], self.wind_m_s, self.turbulence,
                           self._mot, t.command, t.rotor_hz, t.thrust_n, len(t.command),
                           self._bat, CURVE_SOC, CURVE_SHAPE, len(CURVE_SOC), self._motor_gain, self.model.spin_dirs,
                           self._prop_izz, 1 if self.drag else 0, p.drag_xy_n_s_m, p.drag_z_n_s_m,
                           self.motors.omega, bs, thrust, ctrl, f)
        bat.soc, bat.current_a, bat.vp_v = bs
        if self.effects:  # the user's plant effects, after the nominal plant
            if not self.drag:
                f[:] = [0.0] * 6
            pv, off = self._effect_p, 0
            for e in self.effects:
                n = len(e.params.params)
                e.apply(kin, d.time, pv[off:off + n], ctrl, f)
                off += n
        self.thrust_n = ctrl[:4]  # thrust applied over the period, N
        d.ctrl[:] = ctrl
        if self.drag or self.effects:
            d.xfrc_applied[self._body] = f

    def _ground_gains(self) -> list[float]:
        m, d, p = self.mj_model, self.mj_data, self.model.params
        out = []
        for sid in self._rotor_site:
            self._ray_pnt[:] = d.site_xpos[sid]
            h = mujoco.mj_ray(m, d, self._ray_pnt, self._ray_dir, _NO_GROUND_GROUPS, 1, -1, self._ray_geom)
            out.append(cycle.ray_gain(h, p.prop_radius_m, p.ground_effect_max_gain))
        return out

    def advance(self, n_substeps: int) -> None:
        """Run n physics steps with the held controls. Sensors are read once per control
        period, so MuJoCo evaluates them in the last step only (the state is the same either
        way; `sensordata` is as if they ran every step)."""
        m, d, n = self.mj_model, self.mj_data, int(n_substeps)
        base = m.opt.disableflags
        qpos, zi, free_z, free = d.qpos, self._qadr + 2, self._free_z, self._free_flags
        # A non-finite state is never stepped (MuJoCo 4.1 can crash in collision on one):
        # the steps stop and health() reports it, in the same cycle as the C kernel.
        # Collision detection runs only where a contact can occur (contact_free_height).
        with mujoco_timers_off():
            for i in range(n):
                if not self.state_finite():
                    break
                m.opt.disableflags = cycle.step_flags(i, n, base, _SENSOR_OFF, float(qpos[zi]),
                                                      free_z, free)
                mujoco.mj_step(m, d)
        m.opt.disableflags = base

    def state_finite(self) -> bool:
        """The MuJoCo state is finite (`cycle.state_finite`, which the kernel runs too)."""
        d, m = self.mj_data, self.mj_model
        return bool(cycle.state_finite(d.qpos.tolist(), m.nq, d.qvel.tolist(), m.nv))

    def engine_state(self, control_dt_s: float) -> dict:
        """Everything another engine (the C kernel) needs of this plant, parameters and state,
        by the names of `ENGINE_FIELDS` (and the motors' and battery's): the one declared
        structure it loads, so no engine reads the plant's private attributes."""
        p = self.model.params
        return {
            "frd_sign": frames.FRD_SIGNS, "qadr": self._qadr, "dadr": self._dadr,
            "body": self._body, "acc_adr": self._acc, "sonar_adr": self._sonar,
            "prop_dof": tuple(self._prop_dof), "prop_qadr": tuple(self._prop_qadr),
            "rotor_site": tuple(self._rotor_site),
            "spin": tuple(float(s) for s in self.model.spin_dirs),
            "motor_gain": tuple(self._motor_gain),
            "n_sub": int(round(control_dt_s / self.physics_dt_s)), "dt": control_dt_s,
            "ground_effect": int(self.ground_effect), "drag": int(self.drag),
            "free_z": self._free_z, "free_flags": self._free_flags,
            "prop_izz": self._prop_izz, "com_body": tuple(self._com_body),
            "sub_off": tuple(self._sub_off), "prop_radius": p.prop_radius_m,
            "ge_max": p.ground_effect_max_gain, "ge_ceiling": GROUND_EFFECT_CEILING_M,
            "drag_xy": p.drag_xy_n_s_m, "drag_z": p.drag_z_n_s_m, "wind": tuple(self.wind_m_s),
            "turb": tuple(self.turbulence), "warn_every": WARNING_CHECK_EVERY, "health_calls": self._health_calls,
            "warn0": tuple(self._warn0), "effects": int(bool(self.effects)),
            "effect_p": self._effect_p,
            **self.motors.engine_state(control_dt_s), **self.battery.engine_state(control_dt_s)}

    # --- outputs -----------------------------------------------------------------------------
    def _kinematics(self) -> list[float]:
        """drone.model.cycle.kinematics of the present state (cycle.KIN: CoG offset and
        velocity in the world, body rates, drag moment arm, CoG height); also keeps qpos."""
        d = self.mj_data
        q, a = self._qadr, self._dadr
        self._qp = qp = d.qpos[q:q + 7].tolist()
        cycle.kinematics(qp, d.qvel[a:a + 6].tolist(), self._com_body, self._sub_off, self._kin)
        return self._kin

    def truth(self) -> Truth:
        """Ground truth in firmware axes (drone.model.cycle.truth, with drone.frames' signs).
        Pose and velocities are exact at the present time; the accelerometer and sonar come
        from MuJoCo's sensors, evaluated at the start of the last physics step."""
        d = self.mj_data
        k = self._kinematics()
        bat = self.battery
        T = self._truth
        cycle.truth(d.time, self._qp, k, d.sensordata.tolist(), self._acc, self._sonar,
                    frames.FRD_SIGNS, bat.voltage_v, bat.soc, self.model.spin_dirs,
                    self.motors.omega, [d.qpos[i] for i in self._prop_qadr], T)
        return Truth(*T[:cycle.T_W1], rotor_speed_rad_s=tuple(T[cycle.T_W1:cycle.T_W4 + 1]),
                     tilt_rad=T[cycle.T_TILT_RAD],
                     rotor_angle_rad=tuple(T[cycle.T_A1:cycle.T_A4 + 1]))

    def health(self) -> str | None:
        """None while the simulation is sound; otherwise why it diverged. The state is checked
        on every call, MuJoCo's warning counters every
        `WARNING_CHECK_EVERY` calls (a warning without a non-finite state is rare and not urgent)."""
        d = self.mj_data
        if not self.state_finite():
            return f"non-finite MuJoCo state at t = {d.time:.3f} s"
        self._health_calls += 1
        if self._health_calls >= WARNING_CHECK_EVERY:
            self._health_calls = 0
            return self.warnings()
        return None

    def warnings(self) -> str | None:
        """The first MuJoCo warning raised since `reset()`, or None."""
        d = self.mj_data
        for i, n0 in enumerate(self._warn0):
            n = d.warning[i].number
            if n > n0:
                name = mujoco.mjtWarning(i).name
                text = f": {MUJOCO_WARNINGS[-1]}" if MUJOCO_WARNINGS else ""
                return f"MuJoCo warning {name} ({n - n0} times) by t = {d.time:.3f} s{text}"
        return None

    @property
    def weight_n(self) -> float:
        return self.model.mass_kg * GRAVITY_M_S2
