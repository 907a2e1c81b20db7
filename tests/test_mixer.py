"""Mixer: allocation from the rotor geometry, capping, table inversion, power gain, limits."""

from pathlib import Path

import pytest

from drone.fsw.mixer import Mixer, MixerConfig
from drone.model.thrust_table import ThrustTable

TABLE = ThrustTable.load(Path(__file__).resolve().parents[1] / "models" / "rolling_spider"
                         / "thrust_stand.csv")


def mixer(**kw) -> Mixer:
    return Mixer(MixerConfig.from_table(TABLE, **kw))


def forward(m: Mixer, t):
    c = m.cfg
    thrust = sum(t)
    tx = -sum(y * ti for (_, y), ti in zip(c.rotor_xy_m, t))
    ty = sum(x * ti for (x, _), ti in zip(c.rotor_xy_m, t))
    tz = -sum(s * c.k_over_b_m * ti for s, ti in zip(c.spin, t))
    return thrust, tx, ty, tz


def test_unsaturated_allocation_reproduces_thrust_and_torques():
    m = mixer()
    u = (0.7, 0.002, -0.001, 0.0002)
    assert forward(m, m.allocate(*u)) == pytest.approx(u, abs=1e-12)


@pytest.mark.parametrize("torque, raised", [((1e-3, 0, 0), (0, 3)), ((0, 1e-3, 0), (0, 1)),
                                            ((0, 0, 1e-4), (1, 3))])
def test_positive_torques_raise_the_expected_motors(torque, raised):
    m = mixer()
    t = m.allocate(0.7, *torque)
    others = [i for i in range(4) if i not in raised]
    assert min(t[i] for i in raised) > max(t[i] for i in others)


def test_capping_removes_the_excess_from_all_motors_alike_keeping_differences():
    m = mixer()
    u = (1.15, 0.01, 0.0, 0.0)  # front-left and rear-left motors ask for more than the maximum
    raw = [r[0] * u[0] + r[1] * u[1] for r in m.inverse]
    assert max(raw) > m.t_max
    t = m.allocate(*u)
    assert max(t) == pytest.approx(m.t_max)
    for i in range(4):
        for j in range(4):
            assert t[i] - t[j] == pytest.approx(raw[i] - raw[j], abs=1e-12)


def test_thrust_to_command_inverts_the_measured_table():
    m = mixer()
    for cmd in (40.0, 95.0, 200.0, 333.0, 480.0):
        per_motor = TABLE.thrust(cmd)
        out = m.step(4 * per_motor, 0.0, 0.0, 0.0, True)
        assert out == pytest.approx((cmd,) * 4, abs=1e-9)


def test_power_gain_scales_all_motor_commands():
    full = mixer().step(0.7, 0.001, 0.0, 0.0, True)
    half = mixer(power_gain=0.5).step(0.7, 0.001, 0.0, 0.0, True)
    assert half == pytest.approx(tuple(0.5 * c for c in full))


def test_armed_commands_clamp_to_10_500_and_disarmed_are_zero():
    m = mixer()
    assert m.step(0.0, 0.0, 0.0, 0.0, True) == (10.0,) * 4
    assert m.step(5.0, 0.0, 0.0, 0.0, True) == (500.0,) * 4
    assert m.step(0.7, 0.0, 0.0, 0.0, False) == (0.0,) * 4


def test_power_gain_outside_unit_interval_is_rejected():
    with pytest.raises(ValueError, match="power_gain"):
        mixer(power_gain=0.0)


def test_mixer_geometry_and_yaw_sign_match_the_models_rotor_actuators():
    mujoco = pytest.importorskip("mujoco")
    from drone.model import DroneModel

    model = DroneModel.load(Path(__file__).resolve().parents[1] / "models" / "rolling_spider")
    m = Mixer(MixerConfig.from_table(model.table, rotor_xy_m=model.rotor_xy_frd_m,
                                     spin=model.spin_dirs, k_over_b_m=model.k_over_b_m))
    mj = model.compile()
    for i in range(4):
        act = mj.actuator(f"thrust{i + 1}")
        site = mj.site(int(act.trnid[0]))
        assert site.name == f"rotor{i + 1}"
        # site z is the thrust axis (up); gear[5] is the yaw torque per newton about it (up),
        # i.e. -gear[5] about FRD z (down) — the mixer's yaw row
        yaw_frd = -float(act.gear[5])
        assert yaw_frd == pytest.approx(-m.cfg.spin[i] * m.cfg.k_over_b_m)
        x, y_flu = float(mj.site_pos[site.id][0]), float(mj.site_pos[site.id][1])
        assert (x, -y_flu) == pytest.approx(m.cfg.rotor_xy_m[i], abs=2e-3)
