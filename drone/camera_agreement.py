"""How closely the fast floor renderer matches MuJoCo's own image of the same scene.

    python -m drone.camera_agreement   # needs MUJOCO_GL=egl (or osmesa); prints JSON

Renders the default course from `POSES` (level and tilted, yawed, 0.5 to 1.5 m up) with both
renderers and compares them pixel by pixel: the mean absolute difference (0..255, over all
channels), the share of pixels where any channel differs by more than 16, and the share of
pixels that the follower's red threshold classes the same. tests/test_camera_mujoco.py runs it
where GL is available; README: "The downward camera" states the figures.
"""

from __future__ import annotations

import json
import math

import numpy as np

# (x, y MuJoCo world m, height m, yaw rad, roll rad, pitch rad)
POSES = ((0.8, 0.0, 1.0, 0.0, 0.0, 0.0), (1.6, -0.5, 0.8, 0.7, 0.1, 0.0),
         (3.0, -2.0, 1.2, -1.0, 0.0, 0.08), (3.6, -2.2, 0.5, 2.0, -0.05, 0.05),
         (2.1, -1.7, 1.5, -2.5, 0.15, -0.1), (1.6, 0.0, 1.0, 1.57, 0.0, 0.0))


def _quat(yaw: float, roll: float, pitch: float) -> np.ndarray:
    import mujoco

    q, out = np.zeros(4), np.zeros(4)
    mujoco.mju_mulQuat(q, np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]),
                       np.array([math.cos(pitch / 2), 0, math.sin(pitch / 2), 0]))
    mujoco.mju_mulQuat(out, q, np.array([math.cos(roll / 2), math.sin(roll / 2), 0, 0]))
    return out


def agreement() -> dict:
    from drone import camera, course as course_mod
    from drone.flight import MODEL_DIR
    from drone.model import DroneModel

    model = DroneModel.load(MODEL_DIR)
    c = course_mod.load_course()
    floor = course_mod.floor_of(c, model.params.platform_half_m)
    m = course_mod.render_spec(model, c, floor).compile()
    fast = camera.FloorCamera(floor, camera.camera_offset(m))
    mj = camera.MujocoCamera(m)
    per_pose = []
    for x, y, h, yaw, roll, pitch in POSES:
        q = _quat(yaw, roll, pitch)
        a = fast.render((x, y, h), q).astype(int)
        b = mj.render((x, y, h), q).astype(int)
        d = np.abs(a - b)
        same_red = course_mod.red_mask(a.astype(np.uint8)) == course_mod.red_mask(b.astype(np.uint8))
        per_pose.append({"mean_abs": float(d.mean()), "share_over_16": float((d.max(-1) > 16).mean()),
                         "red_mask_agree": float(same_red.mean()),
                         "red_px": [int(course_mod.red_mask(a.astype(np.uint8)).sum()),
                                    int(course_mod.red_mask(b.astype(np.uint8)).sum())]})
    mj.close()
    return {"poses": per_pose,
            "mean_abs": float(np.mean([p["mean_abs"] for p in per_pose])),
            "share_over_16_max": float(max(p["share_over_16"] for p in per_pose)),
            "red_mask_agree_min": float(min(p["red_mask_agree"] for p in per_pose))}


if __name__ == "__main__":
    print(json.dumps(agreement()))
