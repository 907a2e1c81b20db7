"""The downward camera: its declaration, two renderers, the image-processing hook's YUV layout.

The Rolling Spider films the floor with a 160 x 120 camera under its hull at 60 Hz; RSE's
firmware hands each frame to `RSEDU_image_processing` ("Picture is 160x120 pixels in YUYV
format ... Called 60 times per second", RollingSpiderEdu rsedu_vis.c). Its field of view comes
from RSE's own calibration of that camera: the inverse intrinsic matrix in rsedu_vis_helpers.c
(`intrMatrx_inv`, from MATLAB's cameraParams) has 1/fx = 0.006551832 and 1/fy = 0.006546560 per
pixel, i.e. a focal length of 152.6 and 152.8 px: `FOCAL_PX` below, their mean. That is a
vertical field of view of 2 atan(60 / 152.7) = 42.9 deg and a horizontal one of 55.3 deg. (The
calibration's principal point, (84.0, 61.0) px, is within 4 px of the centre; the model centres
it, as MuJoCo's camera does.)

Image axes: row 0 is the drone's front, column 0 its left (a downward camera whose image top
points forward, as one looks at the floor from above with the nose up the page). The camera
sits under the hull, on the sonar's axis (`drone.model.builder` places it from `MOUNT`).

Two renderers, one image:
  * `MujocoCamera`: MuJoCo's own Renderer on the scene (needs OpenGL: EGL, or OSMesa where EGL
    is missing, picked through MUJOCO_GL; `gl_backend()` says which works, or why none does);
  * `FloorCamera`: the common case, pure numpy: every pixel's ray from the camera pose meets
    the floor plane z = 0 and reads the floor's texture there (bilinear). No GL, no display;
    what campaigns and CI use. tests/test_camera_mujoco.py measures its agreement with MuJoCo's
    image where GL is available (README: "The downward camera").

The image-processing hook (`drone.course`, `FlightConfig.camera_hook`) receives RGB frames
(H, W, 3) uint8; `to_mathworks_yuv` gives MathWorks' Simulink layout of the same frame
("Y1UY2V", a 4-by-9600 uint8 matrix) for code written against it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from drone.errors import ConfigError

WIDTH_PX = 160
HEIGHT_PX = 120
FRAME_RATE_HZ = 60.0  # RSEDU_image_processing is called 60 times per second
# RSE's calibration (rsedu_vis_helpers.c intrMatrx_inv): fx = 1/0.006551832, fy = 1/0.006546560
FOCAL_PX = 0.5 * (1.0 / 0.006551832083928 + 1.0 / 0.006546560202763)  # 152.7 px
FOVY_DEG = math.degrees(2.0 * math.atan(0.5 * HEIGHT_PX / FOCAL_PX))  # 42.9 deg (MuJoCo's fovy)
CAMERA_NAME = "downcam"
# MuJoCo camera frame in the FLU body: looks along its -z (down), image up (+y) = body forward,
# image right (+x) = body right (-y): a -90 deg turn about z.
MOUNT_QUAT = (math.sqrt(0.5), 0.0, 0.0, -math.sqrt(0.5))


def frame_cycles(n_cycles: int, control_dt_s: float, rate_hz: float = FRAME_RATE_HZ) -> np.ndarray:
    """Indices of the control cycles that take a frame: the first cycle at or after each
    1/rate tick (at 200 Hz and 60 Hz: every 3, 3, 4 cycles). Cycle 0 takes the first."""
    k = np.arange(n_cycles)
    tick = np.floor(k * control_dt_s * rate_hz + 1e-9)
    prev = np.floor((k - 1) * control_dt_s * rate_hz + 1e-9)
    return k[(k == 0) | (tick != prev)]


def is_frame_cycle(k: int, control_dt_s: float, rate_hz: float = FRAME_RATE_HZ) -> bool:
    return k == 0 or (math.floor(k * control_dt_s * rate_hz + 1e-9)
                      != math.floor((k - 1) * control_dt_s * rate_hz + 1e-9))


def quat_to_mat(qw: float, qx: float, qy: float, qz: float) -> np.ndarray:
    """Rotation matrix of a unit quaternion (MuJoCo's w, x, y, z)."""
    w, x, y, z = qw, qx, qy, qz
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class Floor:
    """A textured floor: an RGB image (rows along -y of MuJoCo's world, i.e. row 0 at the
    largest y; columns along +x) covering [x0, x0 + width] x [y0, y0 + height] m, the plain
    `rgb` colour elsewhere."""

    texture: np.ndarray  # (rows, cols, 3) uint8
    x0_m: float
    y0_m: float
    texel_m: float  # size of one texel, m
    rgb: tuple[int, int, int]  # colour outside the texture, 0..255

    @property
    def size_m(self) -> tuple[float, float]:
        return self.texture.shape[1] * self.texel_m, self.texture.shape[0] * self.texel_m


class FloorCamera:
    """The fast renderer: a plane projection of the floor's texture from the camera pose.

    `render(pos, quat)` takes the drone's CoG position (MuJoCo world, m) and body quaternion,
    as /truth/pose logs them; `cam_offset_m` is the camera's position relative to the CoG in the
    body frame (from the compiled model: `camera_offset(mj_model)`)."""

    def __init__(self, floor: Floor, cam_offset_m=(0.0, 0.0, 0.0), width: int = WIDTH_PX,
                 height: int = HEIGHT_PX, focal_px: float | None = None) -> None:
        self.floor = floor
        self.offset = np.asarray(cam_offset_m, dtype=np.float64)
        f = focal_px if focal_px is not None else 0.5 * height / math.tan(math.radians(FOVY_DEG) / 2)
        j, i = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
        rays = np.stack([(j - width / 2) / f, -(i - height / 2) / f, -np.ones_like(i)], -1)
        r_mount = quat_to_mat(*MOUNT_QUAT)
        # pixel rays in the FLU body, one contiguous array per axis (rotated without BLAS, whose
        # thread pool would wake for each frame)
        self._rays_body = np.ascontiguousarray((rays.reshape(-1, 3) @ r_mount.T).T, np.float32)
        self.shape = (height, width, 3)
        self._texf = floor.texture.reshape(-1, 3).astype(np.float32)  # texels, row-major
        self._plain = np.asarray(floor.rgb, np.float32)

    def camera_pose(self, pos, quat) -> tuple[np.ndarray, np.ndarray]:
        r = quat_to_mat(*quat)
        return np.asarray(pos, dtype=np.float64) + r @ self.offset, r

    def render(self, pos, quat) -> np.ndarray:
        """The (H, W, 3) uint8 image at this pose. Rays that miss the floor (pointing up) see
        the plain floor colour, as does the floor beyond the texture."""
        c, r = self.camera_pose(pos, quat)
        bx, by, bz = self._rays_body
        r = r.astype(np.float32)
        dxw = bx * r[0, 0] + by * r[0, 1] + bz * r[0, 2]  # world rays
        dyw = bx * r[1, 0] + by * r[1, 1] + bz * r[1, 2]
        dz = bx * r[2, 0] + by * r[2, 1] + bz * r[2, 2]
        fl = self.floor
        rows, cols = fl.texture.shape[:2]
        hits = bool(dz.max() < -1e-6)  # every ray reaches the floor (any sane attitude)
        if not hits:
            dz = np.where(dz < -1e-6, dz, np.float32(np.nan))
        inv = np.float32(1.0 / fl.texel_m)
        s = np.float32(-c[2]) * inv / dz  # texels per unit ray, to the floor
        u = np.float32((c[0] - fl.x0_m) * inv - 0.5) + s * dxw  # texel column (centres .5)
        v = np.float32((fl.y0_m - c[1]) * inv + rows - 0.5) - s * dyw  # texel row
        inside = None
        if not (hits and u.min() >= 0.0 and v.min() >= 0.0 and u.max() < cols - 1
                and v.max() < rows - 1):  # part of the view is off the texture (or the sky)
            inside = (u > -0.5) & (u < cols - 0.5) & (v > -0.5) & (v < rows - 0.5)
            u = np.clip(np.where(inside, u, 0.0), 0.0, cols - 1.001).astype(np.float32)
            v = np.clip(np.where(inside, v, 0.0), 0.0, rows - 1.001).astype(np.float32)
        u0 = u.astype(np.intp)
        v0 = v.astype(np.intp)
        fu = (u - u0)[:, None]
        fv = (v - v0)[:, None]
        t = self._texf
        i = v0 * cols + u0
        t00, t01 = np.take(t, i, axis=0), np.take(t, i + 1, axis=0)  # (take: 4x faster than [])
        t10, t11 = np.take(t, i + cols, axis=0), np.take(t, i + cols + 1, axis=0)
        top = t00 + (t01 - t00) * fu
        px = top + (t10 + (t11 - t10) * fu - top) * fv
        if inside is not None:
            px[~inside] = self._plain
        px += 0.5
        return px.astype(np.uint8).reshape(self.shape)


def camera_offset(mj_model) -> np.ndarray:
    """The camera's position relative to the drone's CoG, body frame (m), from the model."""
    import mujoco

    cam = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
    if cam < 0:
        raise ConfigError("model", f"no camera named {CAMERA_NAME!r}",
                          "rebuild the model with drone.model.builder (drone model export)")
    body = mj_model.cam_bodyid[cam]
    return np.asarray(mj_model.cam_pos[cam]) - np.asarray(mj_model.body_ipos[body])


# --- MuJoCo's renderer (OpenGL, headless) ----------------------------------------------------
GL_BACKENDS = ("egl", "osmesa")  # MUJOCO_GL values that render without a display


def gl_backend() -> tuple[str | None, str]:
    """(backend, why): the MUJOCO_GL backend this process can render with, checked by
    creating a context in a child process (a failed GL load can abort the process), or None
    and the reason. MUJOCO_GL set in the environment is the only one tried."""
    import subprocess
    import sys

    tried = [os.environ["MUJOCO_GL"]] if os.environ.get("MUJOCO_GL") else list(GL_BACKENDS)
    reasons = []
    for b in tried:
        code = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); "
                "r = mujoco.Renderer(m, 8, 8); r.close()")
        try:
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 timeout=60, env={**os.environ, "MUJOCO_GL": b})
        except (OSError, subprocess.SubprocessError) as exc:
            reasons.append(f"{b}: {exc}")
            continue
        if out.returncode == 0:
            return b, ""
        last = (out.stderr.strip().splitlines() or ["failed"])[-1]
        reasons.append(f"{b}: {last[:160]}")
    return None, "; ".join(reasons) + " (install libegl1 or libosmesa6)"


class MujocoCamera:
    """MuJoCo's Renderer at the model's `downcam`, posed from a logged pose (a private MjData:
    the flight's plant is not touched). Set MUJOCO_GL (egl | osmesa) before mujoco first
    renders; `gl_backend()` finds one."""

    def __init__(self, mj_model, width: int = WIDTH_PX, height: int = HEIGHT_PX) -> None:
        import mujoco

        self._mj = mujoco
        self.model = mj_model
        self.data = mujoco.MjData(mj_model)
        self.cam = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
        if self.cam < 0:
            raise ConfigError("model", f"no camera named {CAMERA_NAME!r}",
                              "rebuild the model with drone.model.builder")
        body = mj_model.cam_bodyid[self.cam]
        self._ipos = np.asarray(mj_model.body_ipos[body])
        self._qadr = mj_model.jnt_qposadr[mj_model.body_jntadr[body]]
        self.renderer = mujoco.Renderer(mj_model, height, width)

    def render(self, pos, quat) -> np.ndarray:
        """The image with the drone's CoG at `pos` and its body at `quat` (MuJoCo world)."""
        r = quat_to_mat(*quat)
        body_pos = np.asarray(pos, dtype=np.float64) - r @ self._ipos
        a = self._qadr
        self.data.qpos[a:a + 3] = body_pos
        self.data.qpos[a + 3:a + 7] = quat
        self._mj.mj_kinematics(self.model, self.data)
        self._mj.mj_camlight(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.cam)
        return self.renderer.render().copy()

    def close(self) -> None:
        self.renderer.close()


# --- MathWorks' YUV layout -------------------------------------------------------------------
def rgb_to_yuv(rgb: np.ndarray) -> np.ndarray:
    """Full-range BT.601 YUV (float, Y 0..255, U and V centred on 128) of an RGB image."""
    f = rgb.astype(np.float32)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    y = 0.299 * r + 0.587 * g + 0.114 * b
    u = 128.0 + 0.564 * (b - y)
    v = 128.0 + 0.713 * (r - y)
    return np.stack([y, u, v], -1)


def to_mathworks_yuv(rgb: np.ndarray) -> np.ndarray:
    """The frame as MathWorks' Parrot minidrone support package hands it to Simulink's image
    processing: "Y1UY2V", a 4-by-9600 uint8 matrix. Each column is one pair of horizontally
    adjacent pixels (YUYV 4:2:2, the order the camera streams them, pixel2_t in RSE): rows
    Y1, U, Y2, V, U and V averaged over the pair; columns run along each image row, rows top to
    bottom (column 80 i + j: row i, pixels 2j and 2j + 1)."""
    h, w = rgb.shape[:2]
    if rgb.ndim != 3 or rgb.shape[2] != 3 or w % 2:
        raise ConfigError("image", f"shape {rgb.shape} is not an (H, W, 3) RGB image with even W",
                          "pass the camera's frame")
    yuv = rgb_to_yuv(rgb).reshape(h, w // 2, 2, 3)
    out = np.empty((4, h * w // 2), dtype=np.float32)
    out[0] = yuv[:, :, 0, 0].ravel()
    out[1] = yuv[:, :, :, 1].mean(-1).ravel()
    out[2] = yuv[:, :, 1, 0].ravel()
    out[3] = yuv[:, :, :, 2].mean(-1).ravel()
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def from_mathworks_yuv(yuv: np.ndarray, width: int = WIDTH_PX) -> np.ndarray:
    """The RGB image (H, W, 3) uint8 of a 4-by-(H W / 2) Y1UY2V matrix."""
    if yuv.ndim != 2 or yuv.shape[0] != 4 or (2 * yuv.shape[1]) % width:
        raise ConfigError("image", f"shape {yuv.shape} is not a 4-by-N Y1UY2V matrix of "
                          f"{width}-pixel rows", "pass to_mathworks_yuv's output")
    f = yuv.astype(np.float32)
    h = 2 * yuv.shape[1] // width
    y = np.stack([f[0], f[2]], -1).reshape(h, width)
    u = np.repeat(f[1].reshape(h, width // 2), 2, axis=1) - 128.0
    v = np.repeat(f[3].reshape(h, width // 2), 2, axis=1) - 128.0
    r = y + v / 0.713
    b = y + u / 0.564
    g = (y - 0.299 * r - 0.114 * b) / 0.587
    return np.clip(np.rint(np.stack([r, g, b], -1)), 0, 255).astype(np.uint8)


# --- the camera in the flight loop -----------------------------------------------------------
class FlightCamera:
    """The camera of one flight: renders a frame at every frame cycle (`frame_cycles`, 60 Hz)
    from the pose the loop logged for that cycle, hands it to `hook(t_s, rgb)` and the hook's
    result to `on_result(t_s, result)` (a closed-loop mission's `on_frame`), whose setpoint
    the loop flies from the next cycle on. `record(t_s, rgb)` (the log's image topic) gets
    every frame; it decimates. The loops end their kernel chunks at frame cycles."""

    def __init__(self, renderer, control_dt_s: float, hook=None, on_result=None,
                 record=None, rate_hz: float = FRAME_RATE_HZ) -> None:
        self.renderer, self.dt, self.rate = renderer, control_dt_s, rate_hz
        self.hook, self.on_result, self.record = hook, on_result, record
        self.frames = 0
        self.render_s = 0.0  # wall time spent rendering, s
        self.pose_col = 0  # first column of /truth/pose in the kernel's rows (set by the loop)

    def due(self, k: int) -> bool:
        return is_frame_cycle(k, self.dt, self.rate)

    def next_due(self, k: int) -> int:
        """The first frame cycle >= k."""
        while not self.due(k):
            k += 1
        return k

    def shoot(self, t_s: float, pos, quat) -> None:
        import time

        t0 = time.perf_counter()
        img = self.renderer.render(pos, quat)
        self.render_s += time.perf_counter() - t0
        self.frames += 1
        if self.record is not None:
            self.record(t_s, img)
        if self.hook is not None:
            out = self.hook(t_s, img)
            if self.on_result is not None:
                self.on_result(t_s, out)

    def shoot_rows(self, k0: int, rows: np.ndarray) -> None:
        """Frames at the frame cycles among k0 .. k0 + len(rows) - 1 (kernel rows: t_s, then
        the frame's values; the pose from `pose_col`)."""
        c = self.pose_col
        for j in range(len(rows)):
            if self.due(k0 + j):
                r = rows[j]
                self.shoot(float(r[0]), r[c:c + 3], r[c + 3:c + 7])


# --- optical flow from images ----------------------------------------------------------------
def image_shift(prev: np.ndarray, cur: np.ndarray, min_peak: float = 0.05
                ) -> tuple[float, float, float]:
    """How far the floor moved in the image between two frames, by phase correlation of
    their brightness (a whole-image, sub-pixel shift): (dx_px right, dy_px down, peak). The
    peak (0..1) measures how well one shift explains the change; below `min_peak` the shift is
    NaN (a featureless floor). A straight line alone fixes only the shift across it (the
    aperture problem). Ground velocity from it: v = shift * height / FOCAL_PX * FRAME_RATE_HZ,
    the floor moving opposite to the drone."""
    a = rgb_to_yuv(prev)[..., 0]
    b = rgb_to_yuv(cur)[..., 0]
    win = np.outer(np.hanning(a.shape[0]), np.hanning(a.shape[1]))  # no wrap-around edges
    fa = np.fft.rfft2((a - a.mean()) * win)
    fb = np.fft.rfft2((b - b.mean()) * win)
    cross = fb * np.conj(fa)
    cross /= np.maximum(np.abs(cross), 1e-9)
    corr = np.fft.irfft2(cross, s=a.shape)
    i, j = np.unravel_index(int(np.argmax(corr)), corr.shape)
    peak = float(corr[i, j])
    if peak < min_peak:
        return math.nan, math.nan, peak
    h, w = corr.shape

    def sub(c_m, c_0, c_p):  # parabola through three samples: the vertex offset
        den = c_m - 2 * c_0 + c_p
        return 0.0 if den == 0 else 0.5 * (c_m - c_p) / den

    di = sub(corr[(i - 1) % h, j], corr[i, j], corr[(i + 1) % h, j])
    dj = sub(corr[i, (j - 1) % w], corr[i, j], corr[i, (j + 1) % w])
    dy = (i + di + h / 2) % h - h / 2
    dx = (j + dj + w / 2) % w - w / 2
    return float(dx), float(dy), peak
