"""Polynomial trigonometry used by the flight software (no sin/cos in ops)."""

import math

import numpy as np
import pytest

from drone.fsw.approx import cos_approx, cos_tilt, sin_approx


@pytest.mark.parametrize("limit, tol", [(1.0, 3e-4), (math.pi / 2, 2e-3)])
def test_sin_and_cos_polynomials_are_accurate_over_flight_angles(limit, tol):
    for x in np.linspace(-limit, limit, 401):
        assert cos_approx(float(x)) == pytest.approx(math.cos(x), abs=tol)
        assert sin_approx(float(x)) == pytest.approx(math.sin(x), abs=tol)


def test_cos_tilt_is_negative_exactly_when_upside_down_and_right_near_60_degrees():
    for roll in np.linspace(-math.pi, math.pi, 73):
        for pitch in np.linspace(-1.5, 1.5, 31):
            exact = math.cos(roll) * math.cos(pitch)
            assert cos_tilt(float(roll), float(pitch)) == pytest.approx(exact, abs=3e-3)
    assert cos_tilt(math.radians(60), 0.0) == pytest.approx(0.5, abs=1e-3)
