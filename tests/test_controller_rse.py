"""`--controller rse`: RSE's ControllerPID (structure and gains from RollingSpiderEdu's
controller_PID.mdl / rsedu_control.c, cited in drone/fsw/controllers/rse.py)."""

from __future__ import annotations

import pytest

from drone.flight import fly
from drone.fsw.controllers import Vehicle, make_controller
from drone.fsw.controllers.rse import RseConfig, RseController
from drone.signals import MODE_POSITION, Estimate, Setpoint

V = Vehicle()


def test_rse_is_a_built_in_name():
    assert isinstance(make_controller("rse", V, None, None, None), RseController)


def test_takeoff_is_112_percent_of_the_weight_for_200_armed_cycles_then_the_altitude_pd():
    c = RseController(vehicle=V)
    est, sp = Estimate(alt_m=0.9), Setpoint(alt_m=1.1, armed=True)
    thrusts = [c.step(est, sp).thrust_n for _ in range(201)]
    assert thrusts[:200] == [pytest.approx(1.12 * V.weight_n)] * 200
    # cycle 201: P_z 0.8 N/m on the 0.2 m error (D on zero vertical speed)
    assert thrusts[200] == pytest.approx(V.weight_n + 0.8 * 0.2)
    top = c.step(Estimate(alt_m=-5.0), sp).thrust_n  # SaturationThrust: 4 x 0.92 x 0.32664 N
    assert top == pytest.approx(4 * 0.92 * 0.32664221335170257)
    down = c.step(Estimate(alt_m=1.1, vz_up_m_s=-0.5), sp).thrust_n  # D_z 0.3 N s/m
    assert down == pytest.approx(V.weight_n + 0.3 * 0.5)
    c.step(est, Setpoint(alt_m=1.1, armed=False))  # disarming restarts the takeoff stage
    assert c.step(est, sp).thrust_n == pytest.approx(1.12 * V.weight_n)


def test_attitude_pid_terms_and_the_leaky_integrator():
    c = RseController(vehicle=V)
    sp = Setpoint(alt_m=1.1, armed=True, roll_rad=0.1, pitch_rad=0.1)
    u = c.step(Estimate(q_rad_s=1.0, p_rad_s=-1.0), sp)
    assert u.tau_y_nm == pytest.approx(0.013 * 0.1 - 0.002 * 1.0)  # P_pr(1), D_pr(1); I still 0
    assert u.tau_x_nm == pytest.approx(0.02 * 0.1 + 0.003 * 1.0)  # P_pr(2), D_pr(2)
    assert c.i_pitch == pytest.approx(0.005 * 0.1)
    u = c.step(Estimate(), sp)
    assert c.i_pitch_out == pytest.approx(0.01 * 0.005 * 0.1)  # I_pr x the integral
    # the leak: the input is e - 0.001 x the output one step late (0 on the first step)
    assert c.i_pitch == pytest.approx(0.0005 + 0.005 * (0.1 - 0.001 * 0.0))
    c.step(Estimate(), sp)
    assert c.i_pitch == pytest.approx(0.001 + 0.005 * (0.1 - 0.001 * 0.0005))
    for _ in range(20000):  # the +-2 rad s limit
        c.step(Estimate(), Setpoint(alt_m=1.1, armed=True, pitch_rad=1.0))
    assert c.i_pitch == 2.0


@pytest.mark.parametrize("yaw", [0.0, 1.0])
def test_position_mode_tilts_towards_the_target_with_p_xy_and_damps_with_d_xy(yaw):
    import math

    c = RseController(vehicle=V)
    # target 1 m ahead in the heading: pitch nose down (-0.24 rad); the drone's forward
    # velocity 0.5 m/s adds D_xy 0.1 x 0.5 nose up
    sp = Setpoint(alt_m=1.1, armed=True, mode_x=MODE_POSITION, mode_y=MODE_POSITION,
                  x_m=math.cos(yaw), y_m=math.sin(yaw))
    c.step(Estimate(yaw_rad=yaw, vx_m_s=0.5), sp)
    assert c.ref_pitch == pytest.approx(-0.24 + 0.05, abs=1e-3)
    assert c.ref_roll == pytest.approx(0.0, abs=1e-3)
    far = Setpoint(alt_m=1.1, armed=True, mode_x=MODE_POSITION, mode_y=MODE_POSITION,
                   y_m=10.0)
    c.step(Estimate(), far)
    assert c.ref_roll == pytest.approx(0.24 * 3.0)  # the error saturates at 3 m


def test_rse_flies_the_square_in_c_within_15_cm_rms():
    s = fly(mission="square", controller="rse", seed=0).summary
    assert s["exit_status"] == "completed" and s["fsw_runs_in"] == "c"
    assert s["xy_tracking_rms_m"] <= 0.15 and s["xy_final_drift_m"] < 0.15


def test_rse_flies_the_same_in_the_kernel_and_the_python_loop():
    from test_kernel import assert_same_flight

    kw = dict(mission="square", controller="rse", seed=2, duration_s=0.0)
    assert_same_flight(fly(engine="python", **kw), fly(**kw))


def test_rse_gains_are_settable_by_name():
    s = fly(mission="hover", controller="rse", duration_s=2.0,
            gains={"kp_alt_n_m": 1.0}).summary
    assert s["exit_status"] == "completed"
    assert RseConfig().kp_alt_n_m == 0.8
