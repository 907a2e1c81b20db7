"""STL parts: the committed parts are the generator's, and every bad file raises ModelError."""

import runpy
import struct

import pytest
import trimesh

from drone.errors import ModelError
from drone.model.drone_model import DEFAULT_FOLDER
from drone.model.stl import load_part

ASSETS = DEFAULT_FOLDER / "assets"
MAKE_PARTS = DEFAULT_FOLDER / "make_parts.py"


def _box_bytes() -> bytes:
    return trimesh.creation.box(extents=(0.01, 0.02, 0.03)).export(file_type="stl")


def test_committed_parts_equal_a_fresh_run_of_the_parametric_script():
    ns = runpy.run_path(str(MAKE_PARTS))
    assert ns["main"](["--check"]) == 0, "run python models/rolling_spider/make_parts.py"


def test_the_check_flags_a_part_that_is_another_solid(tmp_path, capsys):
    """Triangulation may differ between manifold3d releases; a different solid may not."""
    import shutil

    ns = runpy.run_path(str(MAKE_PARTS))
    for p in ASSETS.glob("*.stl"):
        shutil.copy(p, tmp_path / p.name)
    assert ns["main"](["--check", "--out", str(tmp_path)]) == 0
    motor = trimesh.load(tmp_path / "motor.stl", file_type="stl")
    motor.apply_translation((0.0, 0.0, 1e-4))  # 0.1 mm off: another part
    (tmp_path / "motor.stl").write_bytes(motor.export(file_type="stl"))
    (tmp_path / "wheel.stl").unlink()
    assert ns["main"](["--check", "--out", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "motor.stl" in out and "wheel.stl" in out and "frame.stl" not in out


@pytest.mark.parametrize("name", ["frame", "battery", "motor", "propeller", "wheel"])
def test_every_committed_part_loads_watertight_with_positive_volume(name):
    mesh = load_part(ASSETS / f"{name}.stl")
    assert mesh.is_watertight and mesh.volume > 0


def test_parts_are_sized_like_the_real_drone():
    frame = load_part(ASSETS / "frame.stl")
    prop = load_part(ASSETS / "propeller.stl")
    x, y, z = frame.extents
    assert 0.090 < x < 0.101 and 0.090 < y < 0.101  # about 95 x 96 mm
    assert 0.025 < z < 0.036  # about 34 mm with motors and hubs
    assert prop.extents[0] == pytest.approx(0.066, abs=1e-4)  # 66 mm propeller


def test_missing_stl_raises_model_error_naming_the_file(tmp_path):
    path = tmp_path / "nope.stl"
    with pytest.raises(ModelError, match="nope.stl.*not found"):
        load_part(path)


def test_empty_stl_raises_model_error(tmp_path):
    path = tmp_path / "empty.stl"
    path.write_bytes(b"")
    with pytest.raises(ModelError, match="empty"):
        load_part(path)


def test_truncated_binary_stl_raises_model_error(tmp_path):
    path = tmp_path / "cut.stl"
    path.write_bytes(_box_bytes()[:-30])
    with pytest.raises(ModelError, match="truncated"):
        load_part(path)


def test_shorter_than_a_header_is_truncated(tmp_path):
    path = tmp_path / "tiny.stl"
    path.write_bytes(b"\x00" * 40)
    with pytest.raises(ModelError, match="truncated"):
        load_part(path)


def test_ascii_garbage_raises_model_error(tmp_path):
    path = tmp_path / "garbage.stl"
    path.write_bytes(b"this is not a mesh at all, just some words\n" * 20)
    with pytest.raises(ModelError, match="not an STL"):
        load_part(path)


def test_ascii_stl_is_refused_with_the_conversion_command(tmp_path):
    path = tmp_path / "ascii.stl"
    path.write_bytes(trimesh.creation.box().export(file_type="stl_ascii").encode())
    with pytest.raises(ModelError, match="ASCII STL.*convert"):
        load_part(path)


def test_binary_stl_with_no_triangles_raises_model_error(tmp_path):
    path = tmp_path / "none.stl"
    path.write_bytes(b"\x00" * 80 + struct.pack("<I", 0))
    with pytest.raises(ModelError, match="no triangles"):
        load_part(path)


def test_non_watertight_stl_raises_model_error(tmp_path):
    box = trimesh.creation.box(extents=(0.01, 0.02, 0.03))
    box.update_faces(list(range(len(box.faces) - 2)))  # remove one side
    path = tmp_path / "open.stl"
    path.write_bytes(box.export(file_type="stl"))
    with pytest.raises(ModelError, match="not watertight"):
        load_part(path)


def test_inside_out_stl_raises_model_error(tmp_path):
    box = trimesh.creation.box(extents=(0.01, 0.02, 0.03))
    box.invert()
    path = tmp_path / "inverted.stl"
    path.write_bytes(box.export(file_type="stl"))
    with pytest.raises(ModelError, match="inside-out"):
        load_part(path)


def test_model_load_reports_the_bad_part_file(tmp_path):
    import shutil

    from drone.model import DroneModel

    folder = tmp_path / "rs"
    shutil.copytree(DEFAULT_FOLDER, folder, ignore=shutil.ignore_patterns("*.png", "*.xml"))
    (folder / "assets" / "battery.stl").write_bytes(b"")
    with pytest.raises(ModelError, match=r"battery\.stl.*empty"):
        DroneModel.load(folder)
