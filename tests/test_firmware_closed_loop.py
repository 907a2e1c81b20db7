"""Closed loop: the traced firmware flies the simulator; SIL and PIL are checked every step.

`drone.flight_setup._make_fsw` is pointed at `FirmwareFlightSoftware(..., verify=True)`: the SIL
library is compared with the integer interpreter, and the emulated ARM926 with the SIL library,
on every output and state field of every step (a difference raises and fails the flight).
"""

from __future__ import annotations

import pytest

import drone.flight_setup as flight_setup
from drone.flight import fly
from firmware_gen.runtime import FirmwareFlightSoftware

DURATION_S = 30.0


@pytest.fixture
def firmware_impls(monkeypatch):
    made = []

    def make(cfg, fsw_cfg):
        if cfg.controller_impl == "float":
            return flight_setup.FlightSoftware(fsw_cfg)
        fw = FirmwareFlightSoftware(fsw_cfg, impl=cfg.controller_impl, verify=True)
        made.append(fw)
        return fw

    monkeypatch.setattr(flight_setup, "_make_fsw", make)
    return made


def _quality(summary):
    return {k: summary[k] for k in ("altitude_rms_error_m", "roll_std_rad", "pitch_std_rad")}


def test_fixed_point_hovers_within_ten_percent_of_float(firmware_impls):
    ref = fly(duration_s=DURATION_S, controller_impl="float").summary
    fx = fly(duration_s=DURATION_S, controller_impl="fixed").summary
    assert ref["exit_status"] == fx["exit_status"] == "completed"
    for key, value in _quality(ref).items():
        assert abs(_quality(fx)[key] - value) <= 0.1 * value, key


@pytest.mark.parametrize("impl", ["sil", "pil"])
def test_compiled_firmware_is_bit_exact_on_every_step_of_a_30s_flight(firmware_impls, impl):
    fx = fly(duration_s=DURATION_S, controller_impl="fixed").summary
    # the Python loop: `verify` runs every step on the reference one level down as well
    out = fly(duration_s=DURATION_S, controller_impl=impl, engine="python").summary
    fw = firmware_impls[-1]
    assert fw.impl == impl and fw.cycle >= DURATION_S / 0.005
    assert out["exit_status"] == "completed"
    assert _quality(out) == _quality(fx)  # same commands every step -> the same flight
    if impl == "pil":
        assert fw.engine.max_instructions > fw.last_instructions / 2 > 0
