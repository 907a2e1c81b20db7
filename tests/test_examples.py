"""The worked examples in examples/ fly as the README says: the LQR (designed from MuJoCo's
own linearization) in the kernel's C and as fixed-point SIL, the numpy controller through the
callback."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from drone.flight import fly

ROOT = Path(__file__).resolve().parents[1]
LQR = str(ROOT / "examples" / "lqr.py") + ":Lqr"
NUMPY_PD = str(ROOT / "examples" / "numpy_pd.py") + ":NumpyPD"
HOVER = dict(duration_s=8.0, seed=3)  # 5 s of hover figures after the 3 s settling


def _lqr_module():
    from drone.fsw.controllers import resolve_controller

    return sys.modules[resolve_controller(LQR).__module__]  # as --controller loads it


def test_lqr_design_from_the_mujoco_linearization():
    m = _lqr_module()
    ad, bd, weight = m.linearize()
    assert weight == pytest.approx(0.068 * 9.81, rel=0.05)
    # FRD signs: a roll torque rolls right, a pitch torque pitches up, thrust climbs
    assert bd[7, 1] > 0 and bd[8, 2] > 0 and bd[6, 0] > 0
    assert ad[4, 2] < 0 and ad[5, 1] > 0  # pitch up decelerates forward; roll right drifts right
    k = np.array(m.design_gains(m.LqrConfig()))
    a = np.eye(13)
    a[:10, :10] = ad
    b = np.zeros((13, 4))
    b[:10] = bd
    for row, col in ((10, 0), (11, 4), (12, 5)):
        a[row, :10], b[row] = 0.005 * ad[col], 0.005 * bd[col]
    assert max(abs(np.linalg.eigvals(a - b @ k))) < 1.0
    assert k[0, 0] > 0 and k[1, 1] > 0 and k[2, 2] > 0 and k[3, 3] > 0  # each loop opposes


def test_lqr_hovers_in_the_kernel_as_c_equal_to_python():
    from test_kernel import assert_same_flight

    k = fly(controller=LQR, **HOVER)
    s = k.summary
    assert s["fsw_runs_in"] == "c" and "notice" not in s
    assert s["exit_status"] == "completed"
    assert s["altitude_rms_error_m"] < 0.01 and s["max_tilt_hover_rad"] < 0.05
    assert s["max_drift_m"] < 1.0
    assert_same_flight(fly(engine="python", controller=LQR, duration_s=1.0, seed=3),
                       fly(controller=LQR, duration_s=1.0, seed=3))


def test_lqr_flies_as_fixed_point_sil():
    from test_kernel import assert_same_flight

    s = fly(controller=LQR, controller_impl="sil", **HOVER).summary
    assert s["exit_status"] == "completed" and s["fsw_runs_in"] == "c"
    assert s["altitude_rms_error_m"] < 0.01 and s["max_tilt_hover_rad"] < 0.05
    kw = dict(controller=LQR, controller_impl="sil", duration_s=1.0, seed=4)
    assert_same_flight(fly(engine="python", **kw), fly(engine="kernel", **kw))


def test_numpy_pd_hovers_through_the_callback_with_the_notice():
    s = fly(controller=NUMPY_PD, **HOVER).summary
    assert s["fsw_runs_in"] == "python callback" and "traceable style" in s["notice"]
    assert s["exit_status"] == "completed"
    assert s["altitude_rms_error_m"] < 0.01 and s["max_tilt_hover_rad"] < 0.05


def _plant_effect_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("plant_effect", ROOT / "examples" / "plant_effect.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_plant_effect_written_once_flies_equal_in_both_engines():
    from test_kernel import assert_same_flight

    m = _plant_effect_module()
    opts = {"effects": [m.side_push_effect(start_s=1.0, force_n=0.05)]}
    k = fly(duration_s=4.0, seed=2, plant_options=opts)
    p = fly(duration_s=4.0, seed=2, engine="python", plant_options=opts)
    assert k.summary["engine"] == "kernel" and k.summary["fsw_runs_in"] == "c"
    assert_same_flight(p, k)
    nominal = fly(duration_s=4.0, seed=2)
    # pushed along MuJoCo's +y (left): the firmware's y (right) goes negative
    y_push, y_nom = k.arrays["/truth/twist"]["y_m"], nominal.arrays["/truth/twist"]["y_m"]
    assert y_push[-1] < y_nom[-1] - 0.05


def test_a_plant_effect_parameter_out_of_its_declared_range_is_refused():
    from drone.errors import ModelError

    m = _plant_effect_module()
    with pytest.raises(ModelError, match="force_n"):
        fly(duration_s=1.0, plant_options={"effects": [m.side_push_effect(force_n=5.0)]})
