"""Dryden gusts: the discrete filters have the Dryden statistics; the plant's drag sees the wind."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drone.errors import ConfigError
from drone.wind import FT_M, DrydenConfig, DrydenWind, _filter


def _autocorr(order: int, t_s: float, sigma: float, dt_s: float, lag: int) -> float:
    ad, _, c, chol = _filter(order, t_s, sigma, dt_s)
    p = chol @ chol.T
    return float(c @ np.linalg.matrix_power(ad, lag) @ p @ c) / sigma ** 2


@pytest.mark.parametrize("lag", [0, 50, 200, 400, 1000])
def test_longitudinal_filter_has_the_dryden_exponential_autocorrelation(lag):
    t_s, dt = 2.0, 0.005
    assert _autocorr(1, t_s, 0.4, dt, lag) == pytest.approx(math.exp(-lag * dt / t_s), abs=1e-9)


@pytest.mark.parametrize("lag", [0, 50, 200, 400, 1000])
def test_lateral_and_vertical_filters_have_the_dryden_autocorrelation(lag):
    t_s, dt = 2.0, 0.005
    tau = lag * dt / t_s
    assert _autocorr(2, t_s, 0.3, dt, lag) == pytest.approx((1 - tau / 2) * math.exp(-tau), abs=1e-9)


@pytest.mark.parametrize("order", [1, 2])
def test_one_discrete_step_keeps_the_stationary_covariance(order):
    ad, lq, _, chol = _filter(order, 1.5, 0.5, 0.005)
    p = chol @ chol.T
    assert np.allclose(ad @ p @ ad.T + lq @ lq.T, p, rtol=1e-9, atol=1e-15)


def test_gust_samples_have_the_configured_standard_deviations():
    cfg = DrydenConfig(0.5, 0.4, 0.2, 1.0, 1.0, 0.5, airspeed_m_s=1.0, dt_s=0.005)
    wind = DrydenWind(cfg, np.random.default_rng(7))
    x = np.array([wind.step() for _ in range(300_000)])  # 1500 s, ~750 correlation times
    assert x.std(axis=0) == pytest.approx([0.5, 0.4, 0.2], rel=0.1)
    assert np.abs(x.mean(axis=0)).max() < 0.05  # gusts only, no mean wind


def test_same_generator_seed_gives_the_same_gusts_and_another_seed_differs():
    cfg = DrydenConfig.low_altitude(0.3)
    a, b, c = ([w.step() for _ in range(500)] for w in
               (DrydenWind(cfg, np.random.default_rng(s)) for s in (1, 1, 2)))
    assert a == b and a != c


def test_zero_sigma_is_still_air():
    wind = DrydenWind(DrydenConfig.low_altitude(0.0), np.random.default_rng(0))
    assert all(wind.step() == (0.0, 0.0, 0.0) for _ in range(100))


def test_low_altitude_scales_follow_mil_f_8785c_clamped_at_10_ft():
    cfg = DrydenConfig.low_altitude(0.5, altitude_m=1.1)
    f = 0.177 + 0.000823 * 10.0
    assert cfg.length_w_m == pytest.approx(10 * FT_M)
    assert cfg.length_u_m == pytest.approx(10 / f ** 1.2 * FT_M) == cfg.length_v_m
    assert cfg.sigma_w_m_s == pytest.approx(0.5 * f ** 0.4)
    high = DrydenConfig.low_altitude(0.5, altitude_m=100 * FT_M)
    assert high.length_w_m == pytest.approx(100 * FT_M)


def test_negative_gust_intensity_is_a_config_error_naming_the_field():
    with pytest.raises(ConfigError, match="wind.sigma_u_m_s"):
        DrydenWind(DrydenConfig(-0.1, 0.1, 0.1, 1, 1, 1), np.random.default_rng(0))


def test_plant_drag_acts_on_the_air_relative_velocity():
    from drone.model import DroneModel, Plant

    plant = Plant(DroneModel.load(), start="air")
    p = plant.model.params
    plant.set_wind(1.0, -0.5, 0.2)  # MuJoCo world axes, m/s; the drone is at rest
    plant.set_commands((plant.hover_command,) * 4, True, 0.005)
    f = plant.mj_data.xfrc_applied[plant._body]
    assert f[:3] == pytest.approx([p.drag_xy_n_s_m * 1.0, -p.drag_xy_n_s_m * 0.5,
                                   p.drag_z_n_s_m * 0.2])


def test_gusty_flight_drifts_differently_from_still_air_and_still_completes():
    from drone.flight import fly

    still = fly(duration_s=1.0, seed=4)
    gusty = fly(duration_s=1.0, seed=4, wind_sigma_m_s=0.5)
    assert gusty.summary["exit_status"] == "completed"
    xs, xg = still.arrays["/truth/twist"]["x_m"], gusty.arrays["/truth/twist"]["x_m"]
    assert np.abs(xs - xg).max() > 1e-4
