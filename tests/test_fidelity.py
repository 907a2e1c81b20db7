"""The hover statistics: the definitions on a synthetic flight whose answers are known, an
independent computation on a real flight, and the same function on a simulated flight."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from drone.cli import main
from drone.errors import LogError
from drone.fidelity import hover_stats

FLIGHTS = Path(__file__).resolve().parents[2] / "shared" / "data" / "rolling_spider" / "flights"
DT = 0.005


def synthetic(vz_burst=True) -> dict:
    """12 s at 200 Hz: motors (240, 250, 260, 250) from 1 s, sonar at 1 m from 2 s with ten zero
    readings at 4 s and a 0.4 m jump at 5-5.3 s (the estimate stays at 1 m), a vertical-speed
    burst at 8-8.2 s, acc-z 70 Hz plus 5 Hz, battery 4.2 V at rest then 4.0 - 0.01 t V."""
    t = np.arange(0, 2400) * DT
    n = len(t)
    rng = np.random.default_rng(1)
    on = t >= 1.0
    motors = {f"cmd{i + 1}": np.where(on, c, 0.0) for i, c in enumerate((240, 250, 260, 250))}
    sonar = np.where(t >= 2.0, 1.0 + 0.001 * rng.standard_normal(n), 0.3)
    alt = np.where(t >= 2.0, 1.0, 0.3)
    sonar[(t >= 5.0) & (t < 5.3)] += 0.4
    sonar[(t >= 4.0) & (t < 4.05)] = 0.0
    vz = np.zeros(n)
    if vz_burst:
        vz[(t >= 8.0) & (t < 8.2)] = 0.3
    acc_z = -9.81 + 0.5 * np.sin(2 * np.pi * 70 * t) + 0.05 * np.sin(2 * np.pi * 5 * t)
    zeros = np.zeros(n)
    return {
        "/motors": {"t_s": t, **motors},
        "/sensors/sonar": {"t_s": t, "sonar_m": sonar},
        "/sensors/imu": {"t_s": t, "acc_x": 0.01 * rng.standard_normal(n), "acc_y": zeros,
                         "acc_z": acc_z, "gyro_x": zeros, "gyro_y": zeros, "gyro_z": zeros},
        "/estimate": {"t_s": t, "vz_up_m_s": vz, "alt_m": alt, "roll_rad": zeros,
                      "pitch_rad": 0.01 * np.sin(2 * np.pi * t)},
        "/sensors/battery": {"t_s": t, "battery_v": np.where(on, 4.0 - 0.01 * t, 4.2)},
    }


def test_the_window_is_the_longest_steady_run_trimmed():
    s = hover_stats(synthetic())
    # runs: sonar steady from 2.5 s (centred 1 s std) to the zeros, from them to the jump, from
    # the jump to the vz burst, and from 8.2 s to the end minus half a window (11.5 s): the last
    # is the longest
    w = s["window"]
    assert w["t_start_s"] == pytest.approx(8.2 + 0.5, abs=DT)
    assert w["t_end_s"] == pytest.approx(12.0 - 0.5 - DT - 0.5, abs=2 * DT)
    assert s["motor_mean"] == pytest.approx(250.0)
    assert s["motor_means"] == pytest.approx([240, 250, 260, 250])
    assert s["motor_spread_pct"] == pytest.approx(np.std([240, 250, 260, 250]) / 250 * 100)
    assert s["motor_lowest_pct"] == pytest.approx((240 / (760 / 3) - 1) * 100)
    assert s["motor_std"] == pytest.approx([0, 0, 0, 0])
    assert s["acc_z_share_60_100hz"] == pytest.approx(0.125 / (0.125 + 0.00125), abs=2e-3)
    assert s["acc_z_peak_hz"] == pytest.approx(70.0, abs=200 / 256)
    assert s["pitch_std_rad"] == pytest.approx(0.01 / math.sqrt(2), rel=0.05)
    assert s["battery_drain_v_per_10s"] == pytest.approx(0.1)
    assert s["battery_sag_v"] == pytest.approx(4.2 - (4.0 - 0.01 * 1.4975), abs=1e-9)
    assert s["airborne_onset_s"] == pytest.approx(2.0)
    assert (s["sonar_zero_count"], s["sonar_off_count"]) == (10, 10 + 60)  # zeros are off too


def test_without_the_burst_the_window_starts_after_the_jump():
    w = hover_stats(synthetic(vz_burst=False))["window"]
    # the centred 1 s std stays above 5 cm while the window holds more than ~3 of the jump's
    # samples: steady from about 5.3 + 0.5 - 0.015 s, then trimmed by 0.5 s
    assert 5.3 + 0.5 - 0.05 + 0.5 < w["t_start_s"] < 5.3 + 0.5 + 0.5


def test_no_steady_hover_gives_none_and_a_log_without_imu_an_error():
    d = synthetic()
    d["/estimate"]["vz_up_m_s"] = np.full(len(d["/estimate"]["t_s"]), 0.5)  # always climbing
    s = hover_stats(d)
    assert s["window"] is None and s["motor_mean"] is None and s["acc_std_m_s2"] is None
    assert s["battery_drain_v_per_10s"] == pytest.approx(0.1)  # needs airborne only
    with pytest.raises(LogError, match="/sensors/imu"):
        hover_stats({})
    del d["/motors"]
    with pytest.raises(LogError, match="/motors"):
        hover_stats(d)


def _independent_window(t, motors, sonar, vz):
    """The window re-derived with other means: cumulative sums and a plain loop."""
    n = 200
    c1 = np.concatenate([[0.0], np.cumsum(sonar)])
    c2 = np.concatenate([[0.0], np.cumsum(sonar * sonar)])
    std = np.full(len(t), np.inf)
    for i in range(n // 2, len(t) - n + n // 2 + 1):
        a, b = i - n // 2, i - n // 2 + n
        m = (c1[b] - c1[a]) / n
        std[i] = math.sqrt(max((c2[b] - c2[a]) / n - m * m, 0.0))
    ok = (motors > 100).all(axis=1) & (sonar > 0.6) & (std < 0.05) & (np.abs(vz) < 0.2)
    best, start = None, None
    for i, flag in enumerate(list(ok) + [False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if t[i - 1] - t[start] > 2.0 and (best is None or
                                              t[i - 1] - t[start] > t[best[1]] - t[best[0]]):
                best = (start, i - 1)
            start = None
    return slice(best[0] + 100, best[1] - 100 + 1)  # 0.5 s = 100 samples trimmed each side


@pytest.mark.skipif(not FLIGHTS.is_dir(), reason=f"the real flights are not at {FLIGHTS}")
def test_a_real_flight_matches_an_independent_computation(tmp_path):
    sio = pytest.importorskip("scipy.io")
    signal = pytest.importorskip("scipy.signal")
    from drone.log import read_log

    src = FLIGHTS / "rse_example_2015-12.mat"
    out = tmp_path / "dec.mcap"
    assert main(["log", "import", str(src), str(out)]) == 0
    s = hover_stats(read_log(out))
    y = sio.loadmat(str(src))["rt_yout"][0, 0]
    d = {str(x["blockName"][0]).rsplit("/", 1)[1]: np.asarray(x["values"], dtype=float)
         for x in y["signals"][0]}
    t = y["time"].ravel()
    motors = np.abs(d["motors_refout"])
    w = _independent_window(t, motors, d["altitude_sonarb"][:, 0], -d["dz"][:, 0])
    assert s["window"]["t_start_s"] == pytest.approx(t[w][0])
    assert s["window"]["t_end_s"] == pytest.approx(t[w][-1])
    assert s["motor_mean"] == pytest.approx(motors[w].mean(), rel=1e-12)
    assert s["motor_std"] == pytest.approx(motors[w].std(axis=0), rel=1e-9)
    assert s["acc_std_m_s2"] == pytest.approx([d[k][w, 0].std() for k in ("ddxb", "ddyb",
                                                                            "ddzb")], rel=1e-9)
    f, p = signal.welch(d["ddzb"][w, 0], fs=200.0, nperseg=256)
    band = (f >= 60) & (f <= 100)
    assert s["acc_z_share_60_100hz"] == pytest.approx(p[band].sum() / p[1:].sum(), rel=1e-9)
    # what the issue reports of this flight, over its hand-picked hover of 3-6.5 s
    assert s["motor_mean"] == pytest.approx(259.7, abs=1.0)
    assert s["acc_std_m_s2"] == pytest.approx([0.78, 0.58, 2.29], abs=0.05)
    assert 69 <= s["acc_z_peak_hz"] <= 72
    assert (s["sonar_zero_count"], s["sonar_off_count"]) == (31, 83)


def test_the_same_function_runs_on_a_simulated_flight(tmp_path, capsys):
    import drone
    from drone.log import read_log

    path = tmp_path / "sim.mcap"
    r = drone.fly(duration_s=4.0, log_path=str(path))
    mem = hover_stats(r.arrays)
    assert hover_stats(r) == mem
    disk = hover_stats(read_log(path))
    assert mem["window"] is not None
    assert 2.0 < mem["window"]["t_start_s"] < mem["window"]["t_end_s"] < r.summary["sim_time_s"]
    for key in ("motor_mean", "acc_z_share_60_100hz", "battery_drain_v_per_10s", "roll_std_rad"):
        assert disk[key] == pytest.approx(mem[key], rel=1e-6), key
    assert mem["motor_mean"] == pytest.approx(r.summary["hover_command_mean"], rel=0.03)
    assert all(math.isfinite(v) for v in mem["acc_std_m_s2"] + mem["gyro_std_rad_s"])
    assert main(["log", "stats", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["motor_mean"] == pytest.approx(disk["motor_mean"])
    assert main(["log", "stats", str(path), str(path)]) == 0
    table = capsys.readouterr().out
    assert "motor command mean" in table and "acc-z variance at 60-100 Hz" in table
