"""The C flight kernel equals the Python reference loop, bit for bit, on whole flights.

The plant, sensors and loop half is checked with the Python FlightSoftware called back from C
(`drone.kernel.entries.python_entry`), so a difference can only come from the kernel's C; the
generated float flight software is checked separately (tests/test_firmware_f64.py) and then
end to end with the default entries here.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

import drone.kernel as kernel_mod
import drone.kernel.entries as entries
from drone.flight import fly
from drone.signals import ExitStatus


def assert_same_flight(a, b) -> None:
    assert a.summary["exit_status"] == b.summary["exit_status"]
    assert a.summary["sim_time_s"] == b.summary["sim_time_s"]
    assert a.events == b.events
    assert a.arrays.keys() == b.arrays.keys()
    for topic, cols in a.arrays.items():
        for name, v in cols.items():
            w = b.arrays[topic][name]
            if getattr(v, "dtype", None) is not None and v.dtype.kind == "f":
                same = len(v) == len(w) and np.array_equal(v, w, equal_nan=True)
                if not same:
                    n = min(len(v), len(w))
                    bad = np.flatnonzero(~((v[:n] == w[:n]) | (np.isnan(v[:n]) & np.isnan(w[:n]))))
                    pytest.fail(f"{topic}.{name}: lengths {len(v)}/{len(w)}, first differences "
                                f"at rows {bad[:3]}: {v[bad[:1]]} vs {w[bad[:1]]}")
            else:
                assert list(v) == list(w), f"{topic}.{name}"


@pytest.fixture
def python_fsw_in_kernel(monkeypatch):
    monkeypatch.setattr(entries, "fsw_entry", lambda cfg, rig: entries.python_entry(rig.fsw))


SCENARIOS = {
    "hover": dict(duration_s=8.0, seed=1),
    "step_mission": dict(mission="step", duration_s=12.0, seed=2),
    "p_controller_tumbles": dict(controller="p", duration_s=6.0, seed=0),
    "no_noise_no_aero": dict(duration_s=5.0, sensor_noise=False, ground_effect=False, drag=False),
    "wind_and_dropouts": dict(duration_s=8.0, seed=3, wind_sigma_m_s=0.5,
                              sensor_options={"sonar_dropout_prob": 0.2}),
    "weak_motor_cut": dict(duration_s=10.0, seed=1, plant_options={"motor_scale": (0.5, 1, 1, 1)}),
    "battery_refusal": dict(duration_s=5.0, seed=1, battery_soc=0.45),
    "sonar_stuck_heavier_drone": dict(duration_s=8.0, seed=4, sensor_options={"sonar_stuck_s": 3.0},
                                      plant_options={"mass_scale": 1.1, "inertia_scale": 1.2}),
}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_kernel_plant_and_sensors_equal_the_python_loop(name, python_fsw_in_kernel):
    kw = SCENARIOS[name]
    assert_same_flight(fly(engine="python", **kw), fly(engine="kernel", **kw))


def test_chunk_boundaries_do_not_change_the_flight(python_fsw_in_kernel, monkeypatch):
    kw = dict(duration_s=5.0, seed=5, wind_sigma_m_s=0.3)
    a = fly(engine="kernel", **kw)
    monkeypatch.setattr(kernel_mod, "CHUNK", 7)
    assert_same_flight(a, fly(engine="kernel", **kw))


POISON_AFTER_S = 3.0  # sim time after which every MuJoCo step leaves a NaN velocity


def _poisoned_flight(monkeypatch, engine: str):
    """A hover whose MuJoCo state turns non-finite in the middle of a control period (after
    the first physics step past POISON_AFTER_S), in either engine."""
    if engine == "kernel":
        init = kernel_mod.Kernel.__init__
        keep = []

        def patched(self, plant, *a, **kw):
            init(self, plant, *a, **kw)
            lib = kernel_mod._libmujoco()
            real = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(
                ctypes.cast(lib.mj_step, ctypes.c_void_p).value)
            d = plant.mj_data

            @ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
            def poisoned(m, dd):
                real(m, dd)
                if d.time > POISON_AFTER_S:
                    d.qvel[0] = math.nan

            keep.append(poisoned)
            self.k.mj_step = ctypes.cast(poisoned, ctypes.c_void_p).value

        monkeypatch.setattr(kernel_mod.Kernel, "__init__", patched)
    else:
        import mujoco

        real_step = mujoco.mj_step

        def poisoned(m, d, *a, **kw):
            real_step(m, d, *a, **kw)
            if d.time > POISON_AFTER_S:
                d.qvel[0] = math.nan

        monkeypatch.setattr(mujoco, "mj_step", poisoned)
    r = fly(controller="pid", mission="hover", duration_s=5.0, seed=1, engine=engine)
    monkeypatch.undo()
    return r


def test_simulator_divergence_ends_both_engines_at_the_same_cycle(monkeypatch, tmp_path):
    """A NaN that appears between two physics steps of a cycle is never stepped (MuJoCo 4.1
    crashes in its collision code on one): both engines end as SIM_DIVERGED in the same
    cycle with the same events, and MuJoCo's warnings do not land in MUJOCO_LOG.TXT."""
    monkeypatch.chdir(tmp_path)
    k = _poisoned_flight(monkeypatch, "kernel")
    monkeypatch.chdir(tmp_path)
    p = _poisoned_flight(monkeypatch, "python")
    for r in (k, p):
        assert r.exit_status is ExitStatus.SIM_DIVERGED
        assert POISON_AFTER_S <= r.summary["sim_time_s"] <= POISON_AFTER_S + 0.02
        assert any("non-finite" in text for _, text in r.events)
    assert k.summary["sim_time_s"] == p.summary["sim_time_s"]
    assert k.events == p.events
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_engine_choice_is_validated():
    from drone.errors import ConfigError

    with pytest.raises(ConfigError, match="^engine: "):  # from Python: the keyword
        fly(engine="fortran", duration_s=0.1)
    with pytest.raises(ConfigError, match="pil"):
        fly(engine="kernel", controller_impl="pil", duration_s=0.1)


@pytest.mark.parametrize("impl,kw", [
    ("float", dict(duration_s=10.0, seed=2)),
    ("float", dict(mission="step", duration_s=6.0, seed=3, wind_sigma_m_s=0.3)),
    ("float", dict(duration_s=5.0, seed=1, battery_soc=0.45)),
    ("float", dict(duration_s=6.0, seed=1, plant_options={"motor_scale": (0.5, 1, 1, 1)})),
    ("float", dict(controller="p", duration_s=4.0)),
    ("float", dict(mission="step", duration_s=3.0, wheels=True, power_gain=0.8,
                   gains={"kp_alt_n_m": 1.3})),
    ("float", dict(duration_s=3.0, control_dt_s=0.01, physics_dt_s=0.002,
                   plant_options={"start": "air"})),
    ("sil", dict(duration_s=10.0, seed=2)),
    ("sil", dict(duration_s=6.0, seed=1, plant_options={"motor_scale": (0.5, 1, 1, 1)})),
])
def test_default_kernel_flights_equal_the_python_loop(impl, kw):
    """End to end: the kernel with the generated flight software (float: the f64 C; sil: the
    fixed-point C) flies exactly the flight of the Python loop, events included."""
    kw = dict(kw, controller_impl=impl)
    assert_same_flight(fly(engine="python", **kw), fly(engine="kernel", **kw))


def test_battery_landing_in_the_kernel_equals_the_python_loop():
    kw = dict(duration_s=30.0, seed=1, battery_soc=0.55, model_params={"battery_capacity_ah": 0.01})
    a, b = fly(engine="python", **kw), fly(engine="kernel", **kw)
    assert a.summary["exit_status"] == "battery_low_landed"
    assert_same_flight(a, b)


@pytest.mark.parametrize("engine", ["kernel", "python"])
def test_pace_holds_the_flight_to_a_multiple_of_real_time(engine):
    import time

    t0 = time.perf_counter()
    r = fly(duration_s=0.0, pace=20.0, engine=engine, mission="hover")  # 8.5 s of mission
    wall = time.perf_counter() - t0
    assert r.summary["exit_status"] == "completed"
    assert wall >= r.summary["sim_time_s"] / 20.0 - 0.06  # never ahead of 20x real time
    from drone.errors import ConfigError

    with pytest.raises(ConfigError, match="^pace: "):
        fly(duration_s=0.1, pace=0.0)


def test_time_step_runs_the_entry_from_c():
    from drone.flight import FlightConfig
    from drone.flight_setup import build_flight
    from drone.kernel import time_step
    from drone.kernel.entries import f64_entry

    rig = build_flight(FlightConfig(engine="kernel"))
    entry = f64_entry(rig.fsw)
    inputs = {name: 0.0 for name in entry.inputs}
    inputs.update(acc_z=-9.81, pressure_pa=101325.0, battery_v=4.0, battery_pct=90.0)
    ns = time_step(entry, inputs, n=2000, repeats=2)
    assert math.isfinite(ns) and ns > 0.0
    state = np.ctypeslib.as_array(entry.keep[1])
    n_est = entry.keep[0].state_names.index("estimator.n")
    assert state[n_est] > 0  # the calls really stepped the flight software


def test_flight_setup_runs_blas_on_one_thread_and_restores_it(monkeypatch):
    """The set-up's LAPACK calls must not wake OpenBLAS's spinning thread pool (it slowed
    parallel flights 1.4x); the caller's thread settings come back afterwards."""
    from threadpoolctl import threadpool_info

    from drone import flight_setup
    from drone.flight import FlightConfig

    seen = []
    real = flight_setup.DroneModel.load

    def load(*a, **kw):
        seen.append([i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"])
        return real(*a, **kw)

    from threadpoolctl import threadpool_limits

    monkeypatch.setattr(flight_setup.DroneModel, "load", load)
    with threadpool_limits(limits=2, user_api="blas"):  # the caller's setting: 2 threads
        before = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
        flight_setup.build_flight(FlightConfig(wind_sigma_m_s=0.3))
        after = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
    assert before and all(n == 2 for n in before)
    assert seen and all(n == 1 for n in seen[0])
    assert after == before


def test_both_engines_take_their_frame_convention_from_drone_frames(monkeypatch):
    from drone import frames

    assert frames.vec_to_frd(1.0, 1.0, 1.0) == frames.FRD_SIGNS
    assert frames.quat_to_frd(1.0, 1.0, 1.0, 1.0)[1:] == frames.FRD_SIGNS
    monkeypatch.setattr(frames, "FRD_SIGNS", (1.0, 1.0, 1.0))  # a (wrong) convention
    b = fly(engine="kernel", duration_s=0.0, mission="hover")
    a = fly(engine="python", duration_s=0.0, mission="hover")
    ya, yb = a.arrays["/sensors/imu"]["acc_z"], b.arrays["/sensors/imu"]["acc_z"]
    assert 9.0 < ya[0] and 9.0 < yb[0]  # gravity's sign follows the one convention, everywhere
