"""The model: mass properties from the parts, the MJCF built from them, the committed XML."""

import mujoco
import numpy as np
import pytest

from drone.model import DroneModel
from drone.model.drone_model import DEFAULT_FOLDER
from drone.model.export import fresh_files

PUBLISHED_INERTIA = (0.0686e-3, 0.092e-3, 0.1366e-3)  # kg m^2, body axes


@pytest.fixture(scope="module")
def model():
    return DroneModel.load()


@pytest.fixture(scope="module")
def mj(model):
    return model.compile()


def test_total_mass_is_the_published_68_grams_within_one_percent(model):
    assert model.mass_kg == pytest.approx(0.068, rel=0.01)


def test_inertia_diagonal_is_within_25_percent_of_the_published_one(model):
    diag = np.diag(model.inertia_kgm2)
    for got, want in zip(diag, PUBLISHED_INERTIA):
        assert abs(got / want - 1) < 0.25, (diag, PUBLISHED_INERTIA)


def test_rotor_plane_sits_the_published_height_above_the_mesh_centre_of_gravity(model):
    assert model.info()["rotor_height_above_com_m"] == pytest.approx(0.015876, abs=1e-3)
    assert np.hypot(*model.com_m[:2]) < 1e-6  # CoG on the rotors' centre line: no trim needed


def test_compiled_mass_and_inertia_equal_the_part_computation(model, mj):
    body = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "rolling_spider")
    assert mj.body_subtreemass[body] == pytest.approx(model.mass_kg, rel=1e-9)
    got = np.sort(mj.body_inertia[body])
    assert got == pytest.approx(np.sort(model.body_props.principal()), rel=1e-6)


def test_wheels_add_their_mass_and_inertia(model):
    wheeled = DroneModel.load(wheels=True)
    assert wheeled.mass_kg == pytest.approx(model.mass_kg + 2 * 0.00465)
    assert all(w > b for w, b in zip(np.diag(wheeled.inertia_kgm2), np.diag(model.inertia_kgm2)))
    assert wheeled.hover_command > model.hover_command


def test_inertia_is_reported_in_frd_axes(model):
    i = np.array(model.inertia_kgm2)
    flu = np.array(model.total_props.inertia_kgm2)
    t = np.diag([1, -1, -1])
    assert i == pytest.approx(t @ flu @ t)
    assert model.rotor_xy_frd_m[0][0] > 0 and model.rotor_xy_frd_m[0][1] < 0  # 1 = front left


def test_named_sites_sensors_and_hover_keyframe_exist(mj):
    names = {(o, n) for o in (mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_SENSOR,
                              mujoco.mjtObj.mjOBJ_KEY, mujoco.mjtObj.mjOBJ_JOINT)
             for n in ["imu", "sonar", "rotor1", "rotor4", "imu_acc", "imu_gyro", "hover",
                       "prop1_spin", "prop4_spin"]
             if mujoco.mj_name2id(mj, o, n) >= 0}
    for n in ["imu", "sonar", "rotor1", "rotor4"]:
        assert (mujoco.mjtObj.mjOBJ_SITE, n) in names
    assert (mujoco.mjtObj.mjOBJ_KEY, "hover") in names
    assert (mujoco.mjtObj.mjOBJ_SENSOR, "sonar") in names
    assert (mujoco.mjtObj.mjOBJ_JOINT, "prop4_spin") in names


def test_sonar_site_points_down(mj):
    d = mujoco.MjData(mj)
    mujoco.mj_forward(mj, d)
    sid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, "sonar")
    z_axis = d.site_xmat[sid].reshape(3, 3)[:, 2]
    assert z_axis == pytest.approx([0, 0, -1])


def test_propellers_and_visual_meshes_never_collide(mj):
    for g in range(mj.ngeom):
        body = mj.body(mj.geom_bodyid[g]).name
        if body.startswith("prop") or mj.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            assert mj.geom_contype[g] == 0 and mj.geom_conaffinity[g] == 0, mj.geom(g).name


def test_collision_geometry_is_primitives_only(mj):
    G = mujoco.mjtGeom
    prims = {int(t) for t in (G.mjGEOM_BOX, G.mjGEOM_CAPSULE, G.mjGEOM_SPHERE, G.mjGEOM_CYLINDER,
                              G.mjGEOM_PLANE)}
    for g in range(mj.ngeom):
        if mj.geom_contype[g] or mj.geom_conaffinity[g]:
            assert int(mj.geom_type[g]) in prims, mj.geom(g).name


def test_autoreset_on_nan_is_disabled(mj):
    assert mj.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET


def test_timestep_follows_the_argument(model):
    assert model.compile(physics_dt_s=0.0005).opt.timestep == 0.0005


def test_yaw_gear_opposes_each_propellers_spin(mj, model):
    for i, s in enumerate(model.spin_dirs, start=1):
        a = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, f"thrust{i}")
        gear = mj.actuator_gear[a]
        assert gear[2] == 1.0 and np.sign(gear[5]) == s  # = -s about FRD z
        assert abs(gear[5]) == pytest.approx(0.0024137)


def test_committed_xml_equals_a_fresh_build(model):
    for name, text in fresh_files(model).items():
        path = DEFAULT_FOLDER / name
        assert path.is_file() and path.read_text() == text, f"{name} is stale: run `drone model export`"


def test_committed_scene_xml_loads_and_matches_the_python_scene(mj):
    disk = mujoco.MjModel.from_xml_path(str(DEFAULT_FOLDER / "scene.xml"))
    for attr in ("nbody", "ngeom", "nsite", "nu", "nsensor", "nkey", "nq"):
        assert getattr(disk, attr) == getattr(mj, attr), attr
    assert disk.body_mass == pytest.approx(mj.body_mass, rel=1e-5)
    assert disk.geom_size == pytest.approx(mj.geom_size, rel=1e-5, abs=1e-9)
    assert disk.opt.disableflags == mj.opt.disableflags


def test_drone_xml_alone_compiles(model):
    m = mujoco.MjModel.from_xml_path(str(DEFAULT_FOLDER / "rolling_spider.xml"))
    assert m.nu == 8 and m.nkey == 1


def test_readme_generated_block_equals_a_fresh_build(model):
    from drone.model.export import readme_block

    text = (DEFAULT_FOLDER / "README.md").read_text()
    assert readme_block(model) in text, "README is stale: run `drone model export`"


def test_hover_keyframe_holds_the_drone_in_the_air(mj):
    d = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, d, mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_KEY, "hover"))
    mujoco.mj_step(mj, d, nstep=300)  # 0.3 s with the keyframe's controls
    assert abs(d.qpos[2] - 1.0) < 1e-3 and abs(d.qvel[2]) < 5e-3
    assert np.sign(d.qvel[6:10]).tolist() == [1, -1, 1, -1]  # propellers keep spinning
