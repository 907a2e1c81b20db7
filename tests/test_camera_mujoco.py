"""The fast floor renderer against MuJoCo's own image (needs a headless OpenGL: EGL or
OSMesa; skipped with the reason without one, e.g. on CI machines without libEGL/libOSMesa)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from drone.camera import gl_backend

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def backend():
    b, why = gl_backend()
    if b is None:
        pytest.skip(f"no headless OpenGL for MuJoCo's renderer: {why}")
    return b


def _run(backend: str, code: str) -> str:
    env = {**os.environ, "MUJOCO_GL": backend,
           "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip().splitlines()[-1]


def test_fast_renderer_agrees_with_mujocos_image(backend):
    r = json.loads(_run(backend, "from drone.camera_agreement import agreement; import json; "
                                 "print(json.dumps(agreement()))"))
    assert r["mean_abs"] < 2.0  # of 255, all channels, over every pose
    assert r["share_over_16_max"] < 0.05  # pixels differing visibly: the line's edges only
    assert r["red_mask_agree_min"] > 0.995  # what the follower thresholds is the same
    for p in r["poses"]:
        a, b = p["red_px"]
        assert abs(a - b) <= 0.05 * max(a, b) + 10  # the red area, within the edges


def test_a_flight_with_mujocos_renderer_gives_the_hook_its_frames(backend):
    code = ("from drone.flight import fly; import json; r = fly(mission='line', duration_s=1.0, "
            "camera='mujoco'); s = r.summary; print(json.dumps([s['exit_status'], s['camera'], "
            "s['camera_frames'], s['sim_time_s']]))")
    status, cam, frames, sim_s = json.loads(_run(backend, code))
    assert status == "completed" and cam == "mujoco"
    assert abs(frames - 60 * sim_s) <= 1
