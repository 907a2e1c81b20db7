"""MJCF of the Rolling Spider from its parts, parameters and table, with `mujoco.MjSpec`.

The drone body carries one explicit inertial (the parts combined by `drone.model.mass`), the
parts' meshes as `visual` geoms (never colliding), and simple `collision` primitives: a box for
the hull and battery, one capsule per motor arm tip from the feet up to the hub, and a disc per
wheel. Each propeller is a body on a hinge joint about its rotor axis with its own inertial.

Actuators: `thrust1..4` act at the rotor sites with gear (0, 0, 1, 0, 0, +s_i k/b), so ctrl =
thrust (N) gives the thrust along the rotor axis and the yaw drag reaction on the body; `spin1..4`
are joint motors on the propeller hinges that spin the propellers (see `drone.model.plant` for
why this counts nothing twice).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from drone import camera
from drone.model.drone_model import GRAVITY_M_S2, DroneModel, hover_speed_rad_s, rotor_positions_flu

G = mujoco.mjtGeom
DOWN_QUAT = (0.0, 1.0, 0.0, 0.0)  # site z axis pointing down (180 deg about x)
AXLE_Y_QUAT = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)  # cylinder axis along y
FOOT_R = 0.0045  # m, radius of the foot/arm capsules
THRUST_CTRL_MAX_N = 2.0  # ctrlrange of thrust actuators (well above any motor's thrust)
START_HEIGHT_AIR_M = 1.0  # hover keyframe height of the CoG


def _clean(x: float, quantum: float) -> float:
    """Round away floating-point noise so the exported XML is stable (quantum far below the
    model's precision: 1e-9 m, 1e-13 kg m^2)."""
    return round(x / quantum) * quantum + 0.0


def _fullinertia(i) -> list[float]:
    return [_clean(v, 1e-13) for v in (i[0][0], i[1][1], i[2][2], i[0][1], i[0][2], i[1][2])]


def _pos(c) -> list[float]:
    return [_clean(v, 1e-9) for v in c]


def lowest_frame_z(model: DroneModel) -> float:
    """Lowest point of the frame and battery meshes (FLU body z, m): the drone stands on it."""
    return float(min(model.meshes["frame"].bounds[0][2], model.meshes["battery"].bounds[0][2]))


def rest_height_m(model: DroneModel) -> float:
    """Body-origin height above a surface the drone stands on level (on its legs, or on its
    wheels when they are fitted)."""
    low = lowest_frame_z(model)
    if model.wheels:
        low = min(low, float(model.meshes["wheel"].bounds[0][2]))
    return -low


def _hull_box(model: DroneModel) -> tuple[list[float], list[float]]:
    """Axis-aligned box around the central hull and battery (frame vertices inside the arms'
    inner half, plus the battery): (centre, half sizes)."""
    v = model.meshes["frame"].vertices
    p = model.params
    inner = v[(np.abs(v[:, 0]) < 0.5 * p.rotor_x_m + 0.02) & (np.abs(v[:, 1]) < 0.5 * p.rotor_y_m)]
    pts = np.vstack([inner, model.meshes["battery"].vertices])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return ((lo + hi) / 2).tolist(), ((hi - lo) / 2).tolist()


def _add_defaults(spec: mujoco.MjSpec) -> None:
    vis = spec.add_default("visual", spec.default)
    vis.geom.contype = 0
    vis.geom.conaffinity = 0
    vis.geom.group = 2
    vis.geom.density = 0.0
    col = spec.add_default("collision", spec.default)
    col.geom.group = 3
    col.geom.contype = 1
    col.geom.conaffinity = 1
    col.geom.condim = 3
    col.geom.friction = [0.8, 0.005, 0.0001]
    col.geom.density = 0.0
    col.geom.rgba = [0.8, 0.3, 0.3, 0.4]


def build_spec(model: DroneModel, *, physics_dt_s: float = 0.001, ground: bool = True) -> mujoco.MjSpec:
    p = model.params
    spec = mujoco.MjSpec()
    spec.modelname = "rolling_spider"
    spec.compiler.meshdir = "assets"
    spec.compiler.autolimits = True
    spec.option.timestep = physics_dt_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -GRAVITY_M_S2]  # drone.frames: the project's one g
    # Divergence must be reported (Plant.health), never silently reset.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    _add_defaults(spec)
    spec.assets = {f"{n}.stl": path.read_bytes() for n, path in model.stl_files.items()}
    for name in model.meshes:
        mesh = spec.add_mesh(name=name, file=f"{name}.stl")
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_EXACT
    grey = spec.add_material(name="shell", rgba=[0.85, 0.85, 0.88, 1.0])
    dark = spec.add_material(name="dark", rgba=[0.15, 0.15, 0.18, 1.0])
    prop_mat = spec.add_material(name="prop", rgba=[0.1, 0.1, 0.1, 1.0])
    wheel_mat = spec.add_material(name="wheel", rgba=[0.2, 0.5, 0.9, 1.0])
    mats = {"frame": grey.name, "battery": dark.name, "motor": dark.name, "wheel": wheel_mat.name}

    # default pose: standing on the scene's takeoff platform
    body = spec.worldbody.add_body(name="rolling_spider",
                                   pos=[0.0, 0.0, p.platform_height_m + rest_height_m(model)])
    body.add_freejoint(name="root")
    b = model.body_props
    body.explicitinertial = True
    body.mass = b.mass_kg
    body.ipos = _pos(b.com_m)
    body.fullinertia = _fullinertia(b.inertia_kgm2)

    vis, col = spec.find_default("visual"), spec.find_default("collision")
    for pl in model.placements:
        body.add_geom(name=pl.name, default=vis, type=G.mjGEOM_MESH, meshname=pl.part,
                      pos=list(pl.pos), material=mats[pl.part])
    centre, half = _hull_box(model)
    body.add_geom(name="hull", default=col, type=G.mjGEOM_BOX, pos=centre, size=half)
    z_low = lowest_frame_z(model)
    rotors = rotor_positions_flu(p)
    for i, (x, y, z) in enumerate(rotors, start=1):
        body.add_geom(name=f"arm{i}", default=col, type=G.mjGEOM_CAPSULE, size=[FOOT_R, 0, 0],
                      fromto=[x, y, z_low + FOOT_R, x, y, z])
    if model.wheels:
        r_out = float(model.meshes["wheel"].extents[0]) / 2
        w = float(model.meshes["wheel"].extents[1]) / 2
        for side, y in (("left", p.wheel_y_m), ("right", -p.wheel_y_m)):
            body.add_geom(name=f"wheel_{side}_disc", default=col, type=G.mjGEOM_CYLINDER,
                          pos=[0.0, y, 0.0], quat=list(AXLE_Y_QUAT), size=[r_out, w, 0])

    body.add_site(name="imu", pos=[0.0, 0.0, p.imu_z_m], size=[0.002, 0, 0])
    sonar_z = centre[2] - half[2]  # under the hull, looking down
    body.add_site(name="sonar", pos=[0.0, 0.0, sonar_z], quat=list(DOWN_QUAT), size=[0.002, 0, 0])
    # the downward camera (drone.camera: RSE's calibrated field of view), beside the sonar
    body.add_camera(name=camera.CAMERA_NAME, pos=[0.0, 0.0, sonar_z], quat=list(camera.MOUNT_QUAT),
                    fovy=camera.FOVY_DEG, resolution=[camera.WIDTH_PX, camera.HEIGHT_PX])
    for i, (x, y, z) in enumerate(rotors, start=1):
        body.add_site(name=f"rotor{i}", pos=[x, y, z], size=[0.003, 0, 0])

    pp = model.prop_props
    for i, (x, y, z) in enumerate(rotors, start=1):
        prop = body.add_body(name=f"prop{i}", pos=[x, y, z])
        prop.explicitinertial = True
        prop.mass = pp.mass_kg
        prop.ipos = _pos(pp.com_m)
        prop.fullinertia = _fullinertia(pp.inertia_kgm2)
        # hinge axis down the rotor axis (FRD +z): joint speed = s_i |w|, the signed rotor speed
        prop.add_joint(name=f"prop{i}_spin", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, -1])
        prop.add_geom(name=f"prop{i}_blades", default=vis, type=G.mjGEOM_MESH,
                      meshname="propeller", material=prop_mat.name)

    k_over_b = p.k_over_b_m
    for i, s in enumerate(model.spin_dirs, start=1):
        act = spec.add_actuator(name=f"thrust{i}", target=f"rotor{i}",
                                trntype=mujoco.mjtTrn.mjTRN_SITE)
        act.gear = [0.0, 0.0, 1.0, 0.0, 0.0, s * k_over_b]  # yaw about body up
        act.ctrlrange = [0.0, THRUST_CTRL_MAX_N]
    for i in range(1, 5):
        act = spec.add_actuator(name=f"spin{i}", target=f"prop{i}_spin",
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gear = [1.0, 0, 0, 0, 0, 0]

    S = mujoco.mjtSensor
    O = mujoco.mjtObj
    spec.add_sensor(name="imu_acc", type=S.mjSENS_ACCELEROMETER, objtype=O.mjOBJ_SITE, objname="imu")
    spec.add_sensor(name="imu_gyro", type=S.mjSENS_GYRO, objtype=O.mjOBJ_SITE, objname="imu")
    sonar = spec.add_sensor(name="sonar", type=S.mjSENS_RANGEFINDER, objtype=O.mjOBJ_SITE,
                            objname="sonar")
    sonar.intprm = [1 << int(mujoco.mjtRayDataField.mjRAYDATA_DIST), 0, 0]  # distance only
    spec.add_sensor(name="body_quat", type=S.mjSENS_FRAMEQUAT, objtype=O.mjOBJ_BODY,
                    objname="rolling_spider")
    spec.add_sensor(name="com_pos", type=S.mjSENS_SUBTREECOM, objtype=O.mjOBJ_BODY,
                    objname="rolling_spider")
    spec.add_sensor(name="com_vel", type=S.mjSENS_SUBTREELINVEL, objtype=O.mjOBJ_BODY,
                    objname="rolling_spider")
    for i in range(1, 5):
        spec.add_sensor(name=f"prop{i}_speed", type=S.mjSENS_JOINTVEL, objtype=O.mjOBJ_JOINT,
                        objname=f"prop{i}_spin")

    _add_hover_key(spec, model)
    if ground:
        add_scene(spec, model)
    return spec


def _add_hover_key(spec: mujoco.MjSpec, model: DroneModel) -> None:
    """`hover`: CoG at 1 m, level, propellers at hover speed, thrust = weight / 4 each."""
    w = hover_speed_rad_s(model)
    qpos = [0.0, 0.0, START_HEIGHT_AIR_M, 1.0, 0.0, 0.0, 0.0] + [0.0] * 4
    qvel = [0.0] * 6 + [s * w for s in model.spin_dirs]
    ctrl = [model.mass_kg * GRAVITY_M_S2 / 4.0] * 4 + [0.0] * 4
    spec.add_key(name="hover", qpos=qpos, qvel=qvel, ctrl=ctrl)


# --- the scene: floor, takeoff platform, light ------------------------------------------------
FLOOR_HALF_M = 15.0  # floor half-size: beyond the supervisor's 10 m limit, so the sonar always sees it


def scene_elements(model: DroneModel) -> dict:
    p = model.params
    h, a = p.platform_height_m, p.platform_tilt_rad
    return {"platform_pos": [0.0, 0.0, h / 2], "platform_size": [p.platform_half_m, p.platform_half_m, h / 2],
            "platform_quat": [math.cos(a / 2), math.sin(a / 2), 0.0, 0.0]}


def add_scene(spec: mujoco.MjSpec, model: DroneModel) -> None:
    """The same elements as `scene_xml`, added in Python (a test checks they agree)."""
    e = scene_elements(model)
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.2, 0.3, 0.4],
                     rgb2=[0.1, 0.2, 0.3], width=512, height=512)
    mat = spec.add_material(name="grid", texrepeat=[24, 24], reflectance=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    spec.worldbody.add_light(name="sun", pos=[0, 0, 3], dir=[0, 0, -1],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.worldbody.add_geom(name="floor", type=G.mjGEOM_PLANE, size=[FLOOR_HALF_M, FLOOR_HALF_M, 0.05],
                            material="grid")
    spec.worldbody.add_geom(name="platform", type=G.mjGEOM_BOX, pos=e["platform_pos"],
                            quat=e["platform_quat"], size=e["platform_size"],
                            rgba=[0.6, 0.55, 0.45, 1.0])


def _quat_attr(q) -> str:
    """` quat="..."` for a rotated geom, nothing for the identity (keeps the default XML plain)."""
    return "" if q[1] == 0.0 else ' quat="' + " ".join(f"{x:.9g}" for x in q) + '"'


def scene_xml(model: DroneModel) -> str:
    e = scene_elements(model)
    f = lambda xs: " ".join(f"{x:g}" for x in xs)  # noqa: E731
    return f"""<!-- Generated by `drone model export`; do not edit (edit drone/model/builder.py). -->
<mujoco model="rolling_spider scene">
  <include file="rolling_spider.xml"/>

  <statistic center="0 0 0.3" extent="1.0"/>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="24 24" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" type="directional"/>
    <geom name="floor" type="plane" size="{FLOOR_HALF_M:g} {FLOOR_HALF_M:g} 0.05" material="grid"/>
    <geom name="platform" type="box" pos="{f(e['platform_pos'])}" size="{f(e['platform_size'])}"{_quat_attr(e['platform_quat'])} rgba="0.6 0.55 0.45 1"/>
  </worldbody>
</mujoco>
"""
