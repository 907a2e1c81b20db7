"""Declarations once: one g, one motor command range, one wording and level per event, the log
frame from drone.log.topics, the kernel loaded from declared parameters, one noise path."""

from __future__ import annotations

import pickle

import mujoco
import pytest

from drone.frames import GRAVITY_M_S2
from drone.signals import Event, ExitStatus, event_level, flag_events


def test_the_mujoco_model_falls_with_the_projects_one_g():
    from drone.model import DroneModel

    m = DroneModel.load().compile()
    assert tuple(m.opt.gravity) == (0.0, 0.0, -GRAVITY_M_S2)


def test_an_event_level_is_declared_with_the_event_not_read_from_its_words():
    assert event_level(Event("motors cut: x", "error")) == "error"
    assert event_level("a plain note about motors cut") == "info"  # no substring rule
    ev = pickle.loads(pickle.dumps(Event("simulator diverged: nan", "error")))
    assert ev == "simulator diverged: nan" and ev.level == "error"
    with pytest.raises(ValueError):
        Event("x", "fatal")


def test_every_implementation_words_the_flag_events_alike():
    was, now = (False, False, False, None), (True, True, True, ExitStatus.TILT_LIMIT)
    evs = flag_events(was, now, 29.5, 30.0)
    assert evs == ["calibration done", "takeoff: battery 30 %",
                   "battery 29.5 % < 30 % in flight: landing",
                   "motors cut: " + ExitStatus.TILT_LIMIT.reason]
    assert [e.level for e in evs] == ["info", "info", "info", "error"]
    assert flag_events(now, now, 29.5, 30.0) == []
