"""Rerun replay: the recording passes `rerun rrd verify`, the model comes from the log's MJCF,
propellers spin at the logged speed; Rerun's own MCAP loader understands our poses."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drone.cli import main
from drone.errors import LogError
from drone.log.synthetic import box_stl, model_files, synthetic_flight
from drone.replay import replay
from drone.replay.mjcf import drone_geometry, qrot
from drone.replay.scene import spin_angles
from drone.replay.scopes import SCOPES

RERUN = str(Path(sys.executable).parent / "rerun")
ENV = dict(os.environ, RERUN_TELEMETRY_ENABLED="false")


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "synthetic.mcap"
    synthetic_flight(path, duration_s=4.0)
    return path


def _rerun(*args):
    return subprocess.run([RERUN, *args], capture_output=True, text=True, env=ENV, timeout=120)


def test_replay_recording_passes_rerun_rrd_verify(flight_log, tmp_path):
    res = replay(flight_log, tmp_path / "out.rrd")
    assert res.rrd_path.stat().st_size > 0
    assert (res.parts, res.spinners) == (6, 4)  # frame, battery, 4 propellers
    out = _rerun("rrd", "verify", str(res.rrd_path))
    assert out.returncode == 0, out.stderr


def test_recording_holds_moving_drone_spinning_props_and_scopes(flight_log, tmp_path):
    res = replay(flight_log, tmp_path / "out.rrd")
    printed = _rerun("rrd", "print", str(res.rrd_path))
    assert printed.returncode == 0, printed.stderr
    text = printed.stdout
    for entity, column in [("/world/drone ", "Transform3D:translation"),
                           ("/world/drone/prop1/spin ", "Transform3D:quaternion"),
                           ("/world/drone/frame ", "Asset3D:blob"),
                           ("/world/trail ", "Points3D:positions"),
                           ("/world/setpoint ", "Transform3D:translation"),
                           ("/world/estimate_trail ", "Points3D:positions"),
                           ("/scopes/xy/estimate_x ", "Scalars:scalars"),
                           ("/scopes/xy/truth_from_start_y ", "Scalars:scalars"),
                           ("/scopes/acceleration/acc_z ", "Scalars:scalars"),
                           ("/scopes/gyro/gyro_x ", "Scalars:scalars"),
                           ("/scopes/height/sonar ", "Scalars:scalars"),
                           ("/scopes/motor_commands/cmd4 ", "Scalars:scalars"),
                           ("/scopes/attitude/truth_roll ", "Scalars:scalars"),
                           ("/events ", "TextLog:text")]:
        lines = [ln for ln in text.splitlines() if entity in ln]
        assert any(column in ln for ln in lines), (entity, column)
    views = [ln for ln in text.splitlines() if "ViewBlueprint:class_identifier" in ln]
    assert len(views) == 1 + len(SCOPES) + 1  # 3D view, one per scope, the event log


def test_cli_replay_writes_the_rrd_next_to_the_log_by_default(flight_log, tmp_path, capsys):
    log = tmp_path / "copy.mcap"
    log.write_bytes(flight_log.read_bytes())
    assert main(["replay", str(log)]) == 0
    assert (tmp_path / "copy.rrd").stat().st_size > 0
    assert "propellers spinning" in capsys.readouterr().out


def test_rerun_mcap_loader_reads_our_poses_as_transforms(flight_log, tmp_path):
    rrd = tmp_path / "converted.rrd"
    out = _rerun("mcap", "convert", "--timeline-type", "duration", str(flight_log), "-o", str(rrd))
    assert out.returncode == 0, out.stderr
    text = _rerun("rrd", "print", str(rrd)).stdout
    assert any("/tf " in ln and "Transform3D:translation" in ln for ln in text.splitlines())
    assert any("/truth/pose " in ln and "InstancePoses3D:translations" in ln
               for ln in text.splitlines())
    check = _rerun("mcap", "check", str(flight_log))
    assert check.returncode == 0 and "ok" in check.stdout


def test_spin_angle_integrates_the_logged_rotor_speed():
    t = np.arange(0, 1.0, 0.005)
    ang = spin_angles(t, np.full(len(t), 3.0))
    np.testing.assert_allclose(ang, np.mod(3.0 * t, 2 * np.pi), atol=1e-12)
    neg = spin_angles(t, np.full(len(t), -3.0))
    np.testing.assert_allclose(np.cos(neg), np.cos(-3.0 * t), atol=1e-12)


def test_mjcf_geometry_follows_includes_defaults_and_body_poses():
    geo = drone_geometry(model_files(), "test")
    assert geo.body == "drone"
    parts = {p.name: p for p in geo.parts}
    assert set(parts) == {"frame", "battery"}
    np.testing.assert_allclose(parts["battery"].pos, [0, 0, -0.01])
    # euler="0 0 1.5708" with compiler angle="radian": x axis turns onto y
    np.testing.assert_allclose(qrot(parts["battery"].quat, np.array([1.0, 0, 0])), [0, 1, 0],
                               atol=1e-4)
    assert parts["frame"].rgba == (0.2, 0.2, 0.2, 1.0)
    spins = {s.rotor: s for s in geo.spinners}
    assert sorted(spins) == [1, 2, 3, 4]
    np.testing.assert_allclose(spins[2].pos, [0.044, -0.044, 0.016])
    np.testing.assert_allclose(spins[2].axis, [0, 0, 1])
    assert spins[2].parts[0].mesh == box_stl(0.066, 0.006, 0.001)


def test_mjcf_in_degrees_with_nested_bodies_composes_poses():
    xml = b"""<mujoco><asset><mesh name="m" file="m.stl" scale="2 2 2"/></asset><worldbody>
      <body name="d"><freejoint/>
        <body name="arm" pos="1 0 0" euler="0 0 90">
          <geom type="mesh" mesh="m" pos="1 0 0"/>
        </body></body></worldbody></mujoco>"""
    geo = drone_geometry([("d.xml", xml, "application/xml"), ("m.stl", box_stl(1, 1, 1), "")], "t")
    (part,) = geo.parts
    np.testing.assert_allclose(part.pos, [1, 1, 0], atol=1e-12)  # arm turned 90 deg about z
    np.testing.assert_allclose(part.scale, [2, 2, 2])
    assert not geo.spinners


def test_mjcf_referencing_an_unattached_mesh_is_a_log_error():
    xml = b"""<mujoco><asset><mesh name="m" file="gone.stl"/></asset><worldbody>
      <body name="d"><freejoint/><geom type="mesh" mesh="m"/></body></worldbody></mujoco>"""
    with pytest.raises(LogError, match="gone.stl.*not attached"):
        drone_geometry([("d.xml", xml, "application/xml")], "flight.mcap")


def test_quaternion_rotation_helper_matches_axis_angle():
    q = np.array([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    np.testing.assert_allclose(qrot(q, np.array([1.0, 0, 0])), [0, 1, 0], atol=1e-12)


MODEL = Path(__file__).resolve().parents[1] / "models" / "rolling_spider"


@pytest.mark.skipif(not (MODEL / "rolling_spider.xml").exists(), reason="model not built yet")
def test_real_model_attachments_give_every_mesh_and_four_spinning_propellers():
    import xml.etree.ElementTree as ET

    from drone.log import model_attachments

    atts = model_attachments(MODEL)
    names = {n for n, _, _ in atts}
    assert "rolling_spider.xml" in names and "scene.xml" in names
    assert all(m == "model/stl" for n, _, m in atts if n.endswith(".stl"))
    geo = drone_geometry(atts, "real")
    root = ET.fromstring((MODEL / "rolling_spider.xml").read_bytes())
    meshes = [g.get("name") for g in root.iter("geom") if g.get("mesh")]
    shown = [p.name for p in geo.parts] + [p.name for s in geo.spinners for p in s.parts]
    assert sorted(shown) == sorted(meshes)
    assert sorted(s.rotor for s in geo.spinners) == [1, 2, 3, 4]
    for s in geo.spinners:
        np.testing.assert_allclose(np.abs(s.axis), [0, 0, 1])


def test_model_attachments_of_a_folder_without_mjcf_is_refused(tmp_path):
    from drone.log import model_attachments

    (tmp_path / "part.stl").write_bytes(box_stl(1, 1, 1))
    with pytest.raises(LogError, match="no MJCF"):
        model_attachments(tmp_path)
    with pytest.raises(LogError, match="model folder not found"):
        model_attachments(tmp_path / "missing")
