"""Parametric CAD of the Rolling Spider's parts: writes binary STL files into `assets/`.

    python models/rolling_spider/make_parts.py          # (re)write every part
    python models/rolling_spider/make_parts.py --check  # fail if a committed part is another solid

Sized to the real drone: about 95 x 96 x 34 mm without wheels, 66 mm propellers, rotor hubs at
+-44.12 mm in x and y, rotor plane 15.9 mm above the centre of gravity. The shapes are simple
(boxes, cylinders, unions by manifold3d) but watertight with outward normals, so trimesh gives
each part a volume, centre of mass and inertia. Any part can be replaced by a real CAD export in
the same frame and units (metres):

  frame.stl, battery.stl  body frame: origin at the published CoG, x forward, y left, z up (FLU)
  motor.stl               origin at the rotor hub centre (rotor plane), z up the rotor axis
  propeller.stl           origin at the hub centre, z up the rotor axis, blades along x
  wheel.stl               origin at the wheel centre, axle along y
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
ASSETS = HERE / "assets"
sys.path.insert(0, str(HERE.parents[1]))  # the repo root, when run as a script

from drone.model.parameters import MODEL_PARAMS  # noqa: E402

P = MODEL_PARAMS.defaults()
RX, RY, RZ = P.rotor_x_m, P.rotor_y_m, P.rotor_z_m

# Layout in metres (body frame, origin at the CoG). Chosen so the meshes' centre of mass falls
# within a millimetre of the published CoG and the inertia near the published one.
BODY_SIZE = (0.088, 0.030, 0.016)  # central hull: electronics, camera, sonar
BODY_Z = -0.0015  # hull centre height
ARM_W, ARM_H = 0.006, 0.004  # diagonal arms: width, height
ARM_Z = 0.002
MOUNT_R, MOUNT_H = 0.0050, 0.010  # motor mount ring around each motor
MOTOR_R, MOTOR_H = 0.0040, 0.016  # 8 mm coreless motor
MOTOR_TOP = -0.0025  # motor top below the rotor plane (leaves room for the hub)
LEG_R = 0.0025
BOTTOM_Z = -0.0165  # lowest point of the legs: the drone stands on them
BATTERY_SIZE = (0.044, 0.020, 0.008)
BATTERY_POS = (0.0, 0.0, -0.0110)  # slung under the hull, centred on the rotors
HUB_R, HUB_H = 0.0030, 0.0040
BLADE_CHORD, BLADE_T = 0.008, 0.0010
WHEEL_R_OUT, WHEEL_R_IN, WHEEL_W = 0.088, 0.084, 0.004  # outside the propeller discs
WHEEL_HUB_R = 0.006
SECTIONS = 32


def _box(size, center) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=size, transform=trimesh.transformations.translation_matrix(center))


def _cyl(r, z0, z1, x=0.0, y=0.0) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=r, segment=[[x, y, z0], [x, y, z1]], sections=SECTIONS)


def _union(parts) -> trimesh.Trimesh:
    return trimesh.boolean.union(parts, engine="manifold")


def rotor_xy() -> list[tuple[float, float]]:
    """Rotor hubs in the body (FLU) frame: 1 front left, 2 front right, 3 rear right, 4 rear left."""
    return [(RX, RY), (RX, -RY), (-RX, -RY), (-RX, RY)]


def frame() -> trimesh.Trimesh:
    parts = [_box(BODY_SIZE, (0.0, 0.0, BODY_Z))]
    mount_z1 = RZ + MOTOR_TOP + 0.001
    mount_z0 = mount_z1 - MOUNT_H
    for x, y in rotor_xy():
        length = float(np.hypot(x, y))
        arm = _box((length, ARM_W, ARM_H), (0.0, 0.0, 0.0))
        angle = float(np.arctan2(y, x))
        arm.apply_transform(trimesh.transformations.rotation_matrix(angle, [0, 0, 1]))
        arm.apply_translation((x / 2, y / 2, ARM_Z))
        ring = trimesh.boolean.difference(
            [_cyl(MOUNT_R, mount_z0, mount_z1, x, y), _cyl(MOTOR_R, mount_z0 - 1e-3, mount_z1 + 1e-3, x, y)],
            engine="manifold")
        leg = _cyl(LEG_R, BOTTOM_Z, mount_z0 + 1e-3, x * 0.93, y * 0.93)
        parts += [arm, ring, leg]
    return _union(parts)


def battery() -> trimesh.Trimesh:
    return _box(BATTERY_SIZE, BATTERY_POS)


def motor() -> trimesh.Trimesh:
    can = _cyl(MOTOR_R, MOTOR_TOP - MOTOR_H, MOTOR_TOP)
    shaft = _cyl(0.0008, MOTOR_TOP - 1e-4, -HUB_H / 2 + 1e-4)
    return _union([can, shaft])


def propeller() -> trimesh.Trimesh:
    hub = _cyl(HUB_R, -HUB_H / 2, HUB_H / 2)
    blade = _box((2 * P.prop_radius_m, BLADE_CHORD, BLADE_T), (0.0, 0.0, 0.0))
    # round the blade tips so the disc radius is exactly prop_radius_m
    tip = trimesh.creation.cylinder(radius=P.prop_radius_m, height=BLADE_T * 2, sections=96)
    blade = trimesh.boolean.intersection([blade, tip], engine="manifold")
    return _union([hub, blade])


def wheel() -> trimesh.Trimesh:
    axis_y = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    rim = trimesh.creation.annulus(WHEEL_R_IN, WHEEL_R_OUT, WHEEL_W, sections=96, transform=axis_y)
    hub = trimesh.creation.cylinder(radius=WHEEL_HUB_R, height=WHEEL_W, sections=SECTIONS, transform=axis_y)
    spokes = []
    for k in range(6):
        s = _box((WHEEL_R_IN + 1e-3 - WHEEL_HUB_R / 2, 0.002, 0.002), ((WHEEL_R_IN + WHEEL_HUB_R / 2) / 2, 0, 0))
        s.apply_transform(trimesh.transformations.rotation_matrix(k * np.pi / 3, [0, 1, 0]))
        spokes.append(s)
    return _union([rim, hub, *spokes])


PARTS = {"frame": frame, "battery": battery, "motor": motor, "propeller": propeller, "wheel": wheel}


def build_all() -> dict[str, trimesh.Trimesh]:
    meshes = {}
    for name, make in PARTS.items():
        m = make()
        m.fix_normals()
        assert m.is_watertight and m.volume > 0, name
        meshes[name] = m
    return meshes


def stl_bytes(mesh: trimesh.Trimesh) -> bytes:
    return mesh.export(file_type="stl")  # binary STL


def same_solid(a: trimesh.Trimesh, b: trimesh.Trimesh) -> bool:
    """The same solid up to triangulation and STL's float32 vertices: bounds, volume, centre of
    mass and inertia agree. manifold3d's releases triangulate a union differently (4.0 merges
    coplanar faces otherwise than 3.x) while the solid, all the model takes from it, is one."""
    scale = float(np.abs(b.bounds).max())
    return (a.is_watertight and b.is_watertight
            and np.allclose(a.bounds, b.bounds, rtol=0, atol=1e-6 * scale)
            and math.isclose(a.volume, b.volume, rel_tol=1e-5)
            and np.allclose(a.center_mass, b.center_mass, rtol=0, atol=1e-6 * scale)
            and np.allclose(a.moment_inertia, b.moment_inertia, rtol=0,
                            atol=1e-5 * float(np.abs(b.moment_inertia).max())))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the committed parts")
    ap.add_argument("--out", type=Path, default=ASSETS, help="output folder")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    stale = []
    for name, mesh in build_all().items():
        path = args.out / f"{name}.stl"
        data = stl_bytes(mesh)
        if args.check:
            if not path.is_file() or not same_solid(mesh, trimesh.load(path, file_type="stl")):
                stale.append(str(path))
        else:
            path.write_bytes(data)
            print(f"wrote {path} ({len(mesh.faces)} triangles, "
                  f"{mesh.extents[0]*1e3:.1f} x {mesh.extents[1]*1e3:.1f} x {mesh.extents[2]*1e3:.1f} mm)")
    if stale:
        print("stale parts (run make_parts.py):", *stale, sep="\n  ")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
