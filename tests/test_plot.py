"""`drone plot`: the figure shows acceleration, gyro, height, the horizontal path and motor
commands from the log."""

from __future__ import annotations

import numpy as np
import pytest

from drone.cli import main
from drone.errors import LogError
from drone.log import FlightRecorder, read_log
from drone.log.synthetic import model_files, synthetic_flight, write_flight
from drone.plot import PANELS, figure


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("plot") / "synthetic.mcap"
    synthetic_flight(path, duration_s=2.0)
    return path


def test_figure_has_the_four_scopes_with_the_logged_data(flight_log):
    log = read_log(flight_log)
    fig = figure(log)
    axes = fig.axes
    assert [ax.get_title(loc="left") for ax in axes] == [p[0] for p in PANELS]
    acc_z = next(ln for ln in axes[0].get_lines() if ln.get_label() == "acc_z")
    np.testing.assert_array_equal(acc_z.get_ydata(), log.topics["/sensors/imu"]["acc_z"])
    cmds = [ln.get_label() for ln in axes[4].get_lines()]
    assert cmds == ["cmd1", "cmd2", "cmd3", "cmd4"]
    xy = {ln.get_label(): ln for ln in axes[3].get_lines()}
    assert {"x estimate", "y estimate"} <= set(xy)  # (the synthetic log has no references)
    np.testing.assert_array_equal(xy["y estimate"].get_ydata(), log.topics["/estimate"]["y_m"])
    assert {ln.get_label() for ln in axes[2].get_lines()} == {"estimate", "setpoint", "sonar"}


def test_cli_plot_writes_a_png(flight_log, tmp_path, capsys):
    out = tmp_path / "fig.png"
    assert main(["plot", str(flight_log), "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(out) in capsys.readouterr().out


def test_plot_of_a_log_without_imu_is_refused(tmp_path):
    p = tmp_path / "motors_only.mcap"
    rec = FlightRecorder(p, {}, model_files())
    rec.write("/motors", 0.0, (1, 2, 3, 4, 0, 0, 0, 0))
    rec.close()
    with pytest.raises(LogError, match=r"motors_only.mcap: no messages on /sensors/imu"):
        figure(read_log(p))


def test_plot_of_a_truncated_log_says_so_in_the_title(tmp_path):
    p = tmp_path / "a.mcap"
    rec = FlightRecorder(p, {}, model_files(), flush_interval_s=0.0)
    write_flight(rec, 1.0)
    rec.close()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(p.read_bytes()[: p.stat().st_size - 5000])
    assert "truncated" in figure(read_log(cut))._suptitle.get_text()
