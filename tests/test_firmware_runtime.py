"""`FirmwareFlightSoftware`: the traced flight software with FlightSoftware's step shape."""

from __future__ import annotations

import random

import pytest

from drone.errors import FirmwareError
from drone.fsw.flight_software import FlightSoftware
from drone.signals import MotorCommands, SensorReadings, Setpoint
from firmware_gen.fsw_spec import SENSOR_RANGES, default_fsw
from firmware_gen.runtime import FirmwareFlightSoftware
from firmware_gen.stimulus import HOVER_SI


def _sequence(n, seed):
    rng = random.Random(seed)
    for k in range(n):
        r = SensorReadings(**{f: rng.gauss(*HOVER_SI[f]) for f in SENSOR_RANGES})
        phase = "calibrate" if k < 420 else "takeoff" if k < 600 else "hover"
        yield r, Setpoint(alt_m=1.1, armed=k >= 420, phase=phase)


def test_fixed_implementation_follows_the_float_flight_software_step_by_step():
    cfg = default_fsw().cfg
    ref, fx = FlightSoftware(cfg), FirmwareFlightSoftware(cfg, impl="fixed")
    worst_cmd = worst_att = 0.0
    for r, sp in _sequence(800, 1):
        a, b = ref.step(r, sp), fx.step(r, sp)
        assert isinstance(b, MotorCommands)
        worst_cmd = max(worst_cmd, max(abs(x - y) for x, y in zip(a.as_tuple(), b.as_tuple())))
        worst_att = max(worst_att, abs(ref.estimate.roll_rad - fx.estimate.roll_rad))
        assert fx.armed == ref.armed and fx.status == ref.status
    assert worst_cmd <= 1 and worst_att < 1e-4
    assert fx.estimate.calibrated and abs(fx.control.thrust_n - ref.control.thrust_n) < 1e-3
    assert len(fx.internals()) == len(ref.internals())
    assert [text.split(":")[0] for _, text in fx.events][:2] == ["calibration done", "takeoff"]


@pytest.mark.parametrize("impl", ["sil", "pil"])
def test_compiled_implementations_verify_bit_exactly_against_their_reference(impl, tmp_path):
    fw = FirmwareFlightSoftware(default_fsw().cfg, impl=impl, build_dir=tmp_path, verify=True)
    fixed = FirmwareFlightSoftware(default_fsw().cfg, impl="fixed")
    for r, sp in _sequence(700, 2):
        assert fw.step(r, sp) == fixed.step(r, sp)
    assert fw.engine.state == fixed.engine.state
    if impl == "pil":
        assert fw.last_instructions > 0


def test_sil_fast_path_gives_the_verified_paths_commands_and_read_outs(tmp_path, monkeypatch):
    monkeypatch.setenv("DRONE_FIRMWARE_CACHE", str(tmp_path))
    cfg = default_fsw().cfg
    fast = FirmwareFlightSoftware(cfg, impl="sil")  # C quantizes the SI floats
    checked = FirmwareFlightSoftware(cfg, impl="sil", verify=True)  # Python quantizes, compares
    assert fast._fast and not checked._fast
    for k, (r, sp) in enumerate(_sequence(700, 3)):
        assert fast.step(r, sp) == checked.step(r, sp), k
        assert fast.estimate == checked.estimate and fast.setpoint == checked.setpoint
        assert fast.control == checked.control and fast.internals() == checked.internals()
        assert fast.armed == checked.armed and fast.status == checked.status
    assert fast.engine.state == checked.engine.state and fast.events == checked.events
    assert [p.name.startswith("rs_fsw-") for p in tmp_path.iterdir()] == [True]  # one build


def test_unknown_implementation_is_refused_with_the_choices():
    with pytest.raises(FirmwareError, match="float, fixed, sil, pil"):
        FirmwareFlightSoftware(default_fsw().cfg, impl="fpga")
