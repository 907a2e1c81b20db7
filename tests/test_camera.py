"""The downward camera: its declaration (RSE's calibrated field of view), the fast floor
renderer's geometry, the 60 Hz schedule in both engines, the hook, MathWorks' YUV layout, the
course file, the baseline line follower, and the frames in the MCAP, read() and the replay."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from drone import camera, course as course_mod
from drone.cli import main
from drone.errors import ConfigError, LogError
from drone.flight import MODEL_DIR, fly
from drone.log import read_log
from drone.log.images import decode_png, encode_png
from drone.model import DroneModel


@pytest.fixture(scope="module")
def model():
    return DroneModel.load(MODEL_DIR)


def _yaw_quat(yaw: float, roll: float = 0.0):
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]),
                       np.array([math.cos(roll / 2), math.sin(roll / 2), 0, 0]))
    return q


def test_the_model_camera_is_the_declared_one_with_rses_field_of_view(model):
    assert camera.FOCAL_PX == pytest.approx(152.7, abs=0.1)  # rsedu_vis_helpers.c intrMatrx_inv
    assert camera.FOVY_DEG == pytest.approx(42.9, abs=0.05)
    m = model.compile()
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera.CAMERA_NAME)
    assert cam >= 0
    assert tuple(m.cam_resolution[cam]) == (160, 120)
    assert m.cam_fovy[cam] == pytest.approx(camera.FOVY_DEG)
    # looks down, image top towards the nose: camera -z is world -z, camera +y is body +x
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, m.cam_quat[cam])
    r = r.reshape(3, 3)
    assert np.allclose(r[:, 2], [0, 0, 1]) and np.allclose(r[:, 1], [1, 0, 0])


def test_frames_come_at_60_hz_every_3_or_4_control_cycles():
    k = camera.frame_cycles(200 * 10, 0.005)
    assert len(k) == 600
    assert set(np.diff(k)) == {3, 4}
    assert all(camera.is_frame_cycle(int(j), 0.005) for j in k)
    assert sum(camera.is_frame_cycle(j, 0.005) for j in range(2000)) == 600


def _dot_floor(x: float, y: float, size_px: int = 3) -> camera.Floor:
    """A grey floor with one red dot centred on MuJoCo world (x, y) (texel centres: x, y on
    a 1 cm grid offset by half a texel)."""
    tex = np.full((400, 400, 3), 200, np.uint8)
    s = 0.01  # 4 m x 4 m; texel (row, col) centred on x = col s - 2, y = 2 - row s
    col, row = int(round((x + 2) / s)), int(round((2 - y) / s))
    tex[row - size_px:row + size_px + 1, col - size_px:col + size_px + 1] = (255, 0, 0)
    return camera.Floor(tex, -2.005, -1.995, s, (200, 200, 200))  # row r centred on y = 2 - r s


def _red_centre(img):
    m = course_mod.red_mask(img)
    rows, cols = np.nonzero(m)
    return rows.mean() + 0.5, cols.mean() + 0.5


def test_fast_renderer_projects_the_floor_as_the_pinhole_camera_sees_it():
    # a dot 0.2 m ahead and 0.1 m to the right (MuJoCo y = -0.1) of a level camera 1 m up
    fl = _dot_floor(0.2, -0.1)
    cam = camera.FloorCamera(fl)
    img = cam.render((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0))
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    row, col = _red_centre(img)
    f = camera.FOCAL_PX
    assert row == pytest.approx(60 - 0.2 * f, abs=0.6)  # ahead: above the centre
    assert col == pytest.approx(80 + 0.1 * f, abs=0.6)  # right: right of the centre
    # turned 90 deg left (yaw +pi/2 in MuJoCo's z-up world): the dot is now 0.1 m behind and
    # 0.2 m to the right: the image turns with the body
    row2, col2 = _red_centre(cam.render((0.0, 0.0, 1.0), _yaw_quat(math.pi / 2)))
    assert row2 == pytest.approx(60 + 0.1 * f, abs=0.6) and col2 == pytest.approx(80 + 0.2 * f, abs=0.6)
    # twice as high: half the offset
    row3, _ = _red_centre(cam.render((0.0, 0.0, 2.0), (1.0, 0.0, 0.0, 0.0)))
    assert row3 == pytest.approx(60 - 0.1 * f, abs=0.6)
    # off the texture: the plain floor colour
    far = cam.render((50.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0))
    assert (far == 200).all()


def test_fast_renderer_places_the_camera_from_the_model_offset(model):
    off = camera.camera_offset(model.compile())
    assert off[2] < 0 and abs(off[0]) < 1e-9  # under the CoG
    fl = _dot_floor(0.0, 0.0)
    a = camera.FloorCamera(fl, off).render((0.0, 0.0, 1.0), _yaw_quat(0.0, roll=0.3))
    b = camera.FloorCamera(fl).render((0.0, 0.0, 1.0), _yaw_quat(0.0, roll=0.3))
    assert _red_centre(a) != _red_centre(b)  # tilted, the lever arm moves the view


def test_mathworks_yuv_layout_is_4_by_9600_y1uy2v():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    yuv = camera.to_mathworks_yuv(img)
    assert yuv.shape == (4, 9600) and yuv.dtype == np.uint8
    y = camera.rgb_to_yuv(img)
    # column 80 i + j: row i, pixels 2j (Y1) and 2j + 1 (Y2)
    i, j = 37, 11
    assert yuv[0, 80 * i + j] == round(float(y[i, 2 * j, 0]))
    assert yuv[2, 80 * i + j] == round(float(y[i, 2 * j + 1, 0]))
    grey = np.full((120, 160, 3), 90, np.uint8)
    g = camera.to_mathworks_yuv(grey)
    assert (g[[0, 2]] == 90).all() and (np.abs(g[[1, 3]].astype(int) - 128) <= 1).all()
    # a smooth image survives the round trip (4:2:2 keeps half the chroma)
    smooth = np.repeat(np.repeat(img[::8, ::8], 8, 0), 8, 1)
    back = camera.from_mathworks_yuv(camera.to_mathworks_yuv(smooth))
    assert np.abs(back.astype(int) - smooth.astype(int)).max() <= 3
    with pytest.raises(ConfigError):
        camera.to_mathworks_yuv(img[..., :2])


def test_png_frames_round_trip():
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    data = encode_png(img)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert (decode_png(data) == img).all()
    with pytest.raises(LogError):
        decode_png(b"not a png")


def test_course_file_is_checked_with_the_key_named(tmp_path):
    c = course_mod.load_course()
    assert c.points_m[0] == (0.0, 0.0) and len(c.points_m) >= 3 and c.circle_radius_m > 0
    bad = tmp_path / "c.toml"
    for text, key in (('points_m = [[0, 0]]', "points_m"),
                      ('points_m = [[0, 0], [1, 0]]\nline_rgb = [300, 0, 0]', "line_rgb"),
                      ('points_m = [[0, 0], [1, 0]]\nline_width_m = -1', "line_width_m"),
                      ('points_m = [[0, 0], [20, 0]]', "points_m"),
                      ('points_m = [[0, 0], [1, 0]]\ncolour = 1', "colour")):
        bad.write_text(text)
        with pytest.raises(ConfigError, match=key):
            course_mod.load_course(bad)
    with pytest.raises(ConfigError, match="not found"):
        course_mod.load_course(tmp_path / "missing.toml")


def test_floor_image_holds_the_line_the_circle_and_the_platform(model):
    c = course_mod.load_course()
    fl = course_mod.floor_of(c, model.params.platform_half_m)

    def texel(x_frd, y_frd):
        x, y = x_frd, -y_frd
        col = int((x - fl.x0_m) / fl.texel_m)
        row = int((fl.y0_m + fl.texture.shape[0] * fl.texel_m - y) / fl.texel_m)
        return tuple(fl.texture[row, col])

    (x1, y1), (x2, y2) = c.points_m[1], c.points_m[2]
    assert texel((x1 + x2) / 2, (y1 + y2) / 2) == tuple(c.line_rgb)  # mid-segment
    assert texel(*c.circle_m) == tuple(c.line_rgb)
    assert texel(c.circle_m[0] + 0.9 * c.circle_radius_m, c.circle_m[1]) == tuple(c.line_rgb)
    assert texel(c.circle_m[0] + 1.2 * c.circle_radius_m, c.circle_m[1]) == tuple(c.floor_rgb)
    assert texel(-0.08, 0.05) == course_mod.PLATFORM_RGB


def test_detect_line_finds_direction_offset_and_the_circle(model):
    c = course_mod.load_course()
    fl = course_mod.floor_of(c, model.params.platform_half_m)
    cam = camera.FloorCamera(fl)
    # over the first leg (x forward along the line), 0.1 m left of it (MuJoCo y = +0.1)
    f = course_mod.detect_line(cam.render((0.8, 0.1, 1.0), (1, 0, 0, 0)))
    assert f.ahead and f.near and not f.circle
    assert f.heading_rad == pytest.approx(0.0, abs=0.05)
    assert f.offset_px == pytest.approx(0.1 * camera.FOCAL_PX, abs=3)  # the line is right
    # turned 0.3 rad right (MuJoCo yaw -0.3): the line runs 0.3 rad to the left
    f = course_mod.detect_line(cam.render((0.8, 0.0, 1.0), _yaw_quat(-0.3)))
    assert f.heading_rad == pytest.approx(-0.3, abs=0.05)
    # over the circle, 0.1 m behind its centre: seen ahead
    cx, cy = c.circle_m
    f = course_mod.detect_line(cam.render((cx - 0.1, -cy, 1.0), (1, 0, 0, 0)))
    assert f.circle and f.circle_y_px == pytest.approx(0.1 * camera.FOCAL_PX, abs=3)
    assert abs(f.circle_x_px) < 3
    blank = course_mod.detect_line(np.full((120, 160, 3), 220, np.uint8))
    assert blank.red_px == 0 and not (blank.ahead or blank.near or blank.circle)


def test_the_hook_gets_every_frame_at_60_hz_in_both_engines():
    for engine in ("kernel", "python"):
        seen = []
        r = fly(mission="hover", duration_s=0.0, engine=engine, camera_hook=lambda t, img:
                seen.append((t, img.shape, img.dtype)))
        n = r.summary["sim_time_s"] * camera.FRAME_RATE_HZ
        assert len(seen) == r.summary["camera_frames"] and abs(len(seen) - n) <= 1
        assert seen[0][1:] == ((120, 160, 3), np.uint8)
        t = np.array([s[0] for s in seen])
        assert np.all(np.diff(t) > 0.014) and np.all(np.diff(t) < 0.021)


def test_a_camera_flight_is_the_same_in_both_engines():
    a = fly(mission="line", duration_s=1.5, engine="kernel")
    b = fly(mission="line", duration_s=1.5, engine="python")
    assert a.summary["camera_frames"] == b.summary["camera_frames"] > 0
    for topic in ("/truth/twist", "/setpoint/modes", "/estimate", "/motors"):
        for k, v in a.arrays[topic].items():
            assert np.array_equal(v, b.arrays[topic][k]), (topic, k)
    assert np.any(a.arrays["/setpoint/modes"]["vx_m_s"] > 0.1)  # the follower flew forward
    # out of time (1.5 s of following) it lands where it is and ends disarmed, on the floor
    assert a.summary["course_completed"] is False
    assert a.summary["sim_time_s"] == pytest.approx(2 + 3 + 1.5 + 3 + 0.5, abs=0.05)
    assert a.arrays["/setpoint"]["armed"][-1] == 0.0 and a.arrays["/truth/twist"]["alt_m"][-1] < 0.1


def test_line_without_a_camera_or_with_a_bad_hook_is_refused():
    with pytest.raises(ConfigError, match="camera"):
        fly(mission="line", camera="off")
    with pytest.raises(ConfigError, match="camera_hook"):
        fly(mission="hover", camera_hook=3)
    env_gl = os.environ.pop("MUJOCO_GL", None)
    try:
        with pytest.raises(ConfigError, match="MUJOCO_GL"):
            fly(mission="line", camera="mujoco")
    finally:
        if env_gl is not None:
            os.environ["MUJOCO_GL"] = env_gl
    assert main(["fly", "--mission", "line", "--camera", "off", "--no-log"]) == 2


RERUN = str(Path(sys.executable).parent / "rerun")


def test_line_flight_completes_on_the_circle_and_logs_its_frames(tmp_path):
    """The baseline follower flies the default course in the default engine and lands in the
    circle; the frames are in the MCAP (foxglove.CompressedImage, 10 Hz), read() and the replay."""
    path = tmp_path / "line.mcap"
    r = fly(mission="line", log_path=path)
    s = r.summary
    assert s["exit_status"] == "completed" and s["engine"] == "kernel"
    assert s["course_completed"] is True
    assert s["landing_distance_m"] < s["circle_radius_m"]
    assert 10.0 < s["course_time_s"] < 100.0
    assert s["sim_time_s"] < course_mod.TIMEOUT_S  # it ended when it landed
    log = read_log(path)
    decl = log.declarations["/camera/image"]
    assert decl.kind == "image" and decl.schema_name == "foxglove.CompressedImage"
    imgs = log.topics["/camera/image"]
    n = len(imgs["t_s"])
    assert abs(n - s["sim_time_s"] * 10) <= 2  # the default 10 Hz
    assert set(imgs["format"]) == {"png"}
    assert decode_png(imgs["data"][n // 2]).shape == (120, 160, 3)
    # as Foxglove reads it: the mcap library, the channel's own schema, protobuf
    from mcap.reader import make_reader

    from drone.log.schemas import message_class

    with open(path, "rb") as fh:
        rd = make_reader(fh)
        summ = rd.get_summary()
        ch = next(c for c in summ.channels.values() if c.topic == "/camera/image")
        sc = summ.schemas[ch.schema_id]
        assert (sc.name, sc.encoding, ch.message_encoding) == (
            "foxglove.CompressedImage", "protobuf", "protobuf")
        cls = message_class(sc.name, sc.data)
        msgs = [m for _, c, m in rd.iter_messages(topics=["/camera/image"])]
    msg = cls.FromString(msgs[3].data)
    assert msg.format == "png" and msg.data[:4] == b"\x89PNG"
    assert msg.timestamp.seconds * 10**9 + msg.timestamp.nanos == msgs[3].log_time
    # the replay: the frames as an image view beside the 3D drone; rerun rrd verify passes
    from drone.replay import replay

    res = replay(path, tmp_path / "line.rrd")
    env = dict(os.environ, RERUN_TELEMETRY_ENABLED="false")
    out = subprocess.run([RERUN, "rrd", "verify", str(res.rrd_path)], capture_output=True,
                         text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    printed = subprocess.run([RERUN, "rrd", "print", str(res.rrd_path)], capture_output=True,
                             text=True, env=env, timeout=120).stdout
    assert any("/camera" in ln and "EncodedImage:blob" in ln for ln in printed.splitlines())


def test_image_shift_measures_the_floors_motion_and_refuses_a_blank_floor(model):
    fl = course_mod.floor_of(course_mod.load_course(), model.params.platform_half_m)
    cam = camera.FloorCamera(fl)
    level = (1.0, 0.0, 0.0, 0.0)
    a = cam.render((1.5, 0.1, 1.0), level)  # near the first corner: texture both ways
    # 2 cm forward and 1 cm right (MuJoCo y -0.01): the floor moves down and left
    dx, dy, peak = camera.image_shift(a, cam.render((1.52, 0.09, 1.0), level))
    f = camera.FOCAL_PX  # camera 1 m up, minus its offset: ~1 m
    assert peak > 0.3
    assert dy == pytest.approx(0.02 * f, abs=0.5) and dx == pytest.approx(-0.01 * f, abs=0.5)
    assert camera.image_shift(a, a)[:2] == (0.0, 0.0)
    blank = np.full((120, 160, 3), 200, np.uint8)
    assert math.isnan(camera.image_shift(blank, blank)[0])
