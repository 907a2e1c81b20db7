"""`drone calibrate`: fitters found in drone.calibration, run on real flights, checked against
the declarations, written as a --params TOML that `drone fly` reads back (the round trip)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import drone
from drone import calibration
from drone.cli import main
from drone.errors import ModelError
from drone.log import read_log

FLIGHTS = Path(__file__).resolve().parents[2] / "shared" / "data" / "rolling_spider" / "flights"
pytestmark = [pytest.mark.skipif(not FLIGHTS.is_dir(), reason=f"no real flights at {FLIGHTS}")]
pytest.importorskip("scipy.io")
TWO = [FLIGHTS / "rse_example_2015-12.mat", FLIGHTS / "tfg_rsdata.mat"]


@pytest.fixture(scope="module")
def flights():
    return calibration.load_flights(TWO)


def sag_fitter(flights):
    """A test-local fitter: the internal resistance from each flight's first voltage drop
    (first sample minus the mean of the first second) over an assumed 2 A."""
    sags = [float(f["/sensors/battery"]["battery_v"][0]
                  - f["/sensors/battery"]["battery_v"][:200].mean()) for f in flights]
    return {"model.battery_r_ohm": (float(np.mean(sags)) / 2.0, "first-second sag / 2 A")}


def test_flights_are_read_logs_with_name_and_metadata(flights):
    assert [f.name for f in flights] == ["rse_example_2015-12", "tfg_rsdata"]
    f = flights[0]
    assert set(f) >= {"/sensors/imu", "/motors", "/sensors/battery"}
    assert f.metadata["origin"] == "real flight" and "rse_calibration" in f.metadata
    assert f.metadata["source_file"] == TWO[0].name


def test_flights_of_the_same_file_name_are_told_apart(tmp_path):
    for d in ("day1", "day2"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "RSdata.mat").write_bytes(TWO[0].read_bytes())
    got = calibration.load_flights([tmp_path / "day1" / "RSdata.mat", tmp_path / "day2" /
                                    "RSdata.mat"])
    assert [f.name for f in got] == ["day1/RSdata", "day2/RSdata"]


def test_fitter_modules_are_discovered_without_registration():
    found = calibration.fitters()
    pkg = Path(calibration.__file__).parent
    with_fit = {p.stem for p in pkg.glob("*.py") if not p.stem.startswith("_")
                and "\ndef fit(" in p.read_text()}
    assert set(found) == with_fit and "rse_calibration" in found


def test_calibrate_runs_each_fitter_on_all_and_on_each_flight(flights):
    cal = calibration.calibrate(flights, {"sag": sag_fitter})
    value, how = cal.values["model.battery_r_ohm"]
    alone = [sag_fitter([f])["model.battery_r_ohm"][0] for f in flights]
    assert value == pytest.approx(np.mean(alone)) and how == "first-second sag / 2 A"
    assert cal.per_flight["model.battery_r_ohm"] == pytest.approx(alone)
    (row,) = cal.rows()
    from drone.model.parameters import MODEL_PARAMS

    assert row["default"] == MODEL_PARAMS.params["battery_r_ohm"].default
    assert row["min"] == min(alone) and row["fitter"] == "sag"
    report = cal.report()
    assert "model.battery_r_ohm" in report and "rse_example_2015-12" in report


def test_the_round_trip_fit_toml_fly(flights, tmp_path):
    cal = calibration.calibrate(flights, {"sag": sag_fitter})
    toml = cal.write(tmp_path / "my_drone.toml")
    value = cal.values["model.battery_r_ohm"][0]
    log = tmp_path / "f.mcap"
    r = drone.fly(params=toml, duration_s=0.0, log_path=log)
    assert r.exit_status.ok
    meta = read_log(log).metadata
    assert meta["model_params"]["battery_r_ohm"] == value  # exactly: written to read back
    src = meta["parameters"]["model"]["battery_r_ohm"]["from"]
    assert "first-second sag / 2 A" in src and "rse_example_2015-12, tfg_rsdata" in src


@pytest.mark.parametrize("bad", [lambda fl: {"model.nonsense": (1.0, "x")},
                                 lambda fl: {"nonsense.battery_r_ohm": (1.0, "x")}])
def test_undeclared_keys_are_errors_naming_the_fitter(flights, bad):
    with pytest.raises(ModelError) as e:
        calibration.calibrate(flights, {"bad": bad})
    assert "drone.calibration.bad" in str(e.value) and "not a declared parameter" in str(e.value)


@pytest.mark.parametrize("value, words", [(70.0, "outside"), (math.nan, "nan")])
def test_values_out_of_range_are_not_kept_and_reported(flights, tmp_path, value, words):
    def fit(fl):
        return {"model.battery_r_ohm": (value, "x"), "sensors.acc_bias_std": (0.2, "y")}

    cal = calibration.calibrate(flights, {"f": fit})
    assert list(cal.values) == ["sensors.acc_bias_std"]
    assert words in cal.rejected["model.battery_r_ohm"] and "f fitted" in cal.rejected[
        "model.battery_r_ohm"]
    assert "not written (kept at the default): model.battery_r_ohm" in cal.report()
    toml = cal.write(tmp_path / "d.toml")
    assert drone.params_file.load(toml).values == {"sensors": {"acc_bias_std": 0.2}}
    assert "# not written (kept at the default): model.battery_r_ohm" in toml.read_text()


def test_two_fitters_may_not_claim_one_parameter(flights):
    with pytest.raises(ModelError, match="both a and b"):
        calibration.calibrate(flights, {"a": sag_fitter, "b": sag_fitter})


def test_rse_calibration_fitter(flights):
    from drone.calibration.rse_calibration import fit

    got = fit(flights)
    cals = [f.metadata["rse_calibration"] for f in flights]
    gyro = np.array([c["gyro_rad_s"] for c in cals])
    assert got["sensors.gyro_bias_std"][0] == pytest.approx(np.sqrt((gyro ** 2).mean()))
    assert got["sensors.ground_pressure_pa"][0] == pytest.approx(
        np.mean([c["pressure_pa"] for c in cals]))
    assert fit([{"/sensors/imu": {}}]) == {}  # nothing to fit from a flight without them


def test_cli_writes_the_toml_and_reports(tmp_path, capsys):
    out = tmp_path / "my_drone.toml"
    assert main(["calibrate", *map(str, TWO), "--out", str(out), "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    rep = json.loads(lines[-1])
    assert {r["parameter"] for r in rep["parameters"]} >= {"sensors.gyro_bias_std"}
    text = out.read_text()
    assert "[sensors]" in text and "# RMS of RSE's at-rest gyro means" in text
    assert drone.params_file.load(out).values["sensors"]["gyro_bias_std"] == pytest.approx(
        next(r["value"] for r in rep["parameters"] if r["parameter"] == "sensors.gyro_bias_std"))


def test_cli_bad_input_is_one_line_exit_2_and_no_file(tmp_path, capsys):
    out = tmp_path / "my_drone.toml"
    junk = tmp_path / "junk.mat"
    junk.write_bytes(b"not a mat file")
    for args in ([str(junk), "--out", str(out)], [str(TWO[0]), "--out", str(tmp_path / "x.txt")],
                 [str(tmp_path / "missing.mat"), "--out", str(out)]):
        assert main(["calibrate", *args]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("drone: error:") and len(err.splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == [junk]


def test_a_failing_fitter_leaves_no_file(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(calibration, "fitters",
                        lambda: {"bad": lambda fl: {"model.battery_r_omh": (0.1, "x")}})
    out = tmp_path / "my_drone.toml"
    assert main(["calibrate", str(TWO[0]), "--out", str(out)]) == 2
    assert "drone.calibration.bad" in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_leave_one_out_calibrates_on_the_others_and_twins_each(tmp_path):
    seen = []

    def spy(flights):  # records which flights each calibration saw
        seen.append(sorted(f.name for f in flights))
        return sag_fitter(flights)

    loo = calibration.leave_one_out(TWO, tmp_path / "loo", fit={"sag": spy}, duration_s=1.0)
    # each calibration on the other flight (then each flight alone, for the spread)
    assert seen[0] == ["tfg_rsdata"] and ["rse_example_2015-12"] in seen
    assert loo.flights == ["rse_example_2015-12", "tfg_rsdata"]
    for name, toml, t in zip(loo.flights, loo.params, loo.twins):
        other = [f for f in TWO if f.stem != name]
        expect = sag_fitter(calibration.load_flights(other))["model.battery_r_ohm"][0]
        assert drone.params_file.load(toml).values["model"]["battery_r_ohm"] == expect
        assert t.source.stem == name and t.log_path.exists()
        meta = read_log(t.log_path).metadata
        assert meta["model_params"]["battery_r_ohm"] == expect
    m = loo.matrix()
    assert len(m["motor_mean"]) == 2
    table = loo.table()
    from drone.twin import STATS

    assert "motor command mean" in table and len(table.splitlines()) == 2 + len(STATS)
    assert json.loads(json.dumps(loo.as_json(), default=str))["flights"] == loo.flights


def test_leave_one_out_reports_how_far_the_real_flights_are_from_each_other():
    """The baseline column: each real flight against the median of the other real flights."""
    from types import SimpleNamespace

    from drone.twin import STATS

    reals = {"motor_mean": (1.0, 1.1, 2.0), "acc_z_share": (1.0, 1.0, 1.2)}

    def rows(i):
        return [{"statistic": name, "real": reals.get(name, (None,) * 3)[i], "sim": None,
                 "ratio": None, "within_30pct": None} for name, *_ in STATS]

    loo = calibration.LeaveOneOut(["a", "b", "c"], [], [SimpleNamespace(rows=rows(i))
                                                        for i in range(3)])
    base = loo.others_median()
    assert base["motor_mean"] == (0, 3)  # 1.55, 1.5 and 1.05 against 1.0, 1.1 and 2.0
    assert base["acc_z_share"] == (3, 3)
    assert base["acc_std_x"] == (0, 0)
    assert "real vs others' median" in loo.table().splitlines()[1]


def test_leave_one_out_example_script(tmp_path, capsys):
    import runpy

    mod = runpy.run_path(str(Path(__file__).resolve().parents[1] / "examples" /
                             "leave_one_out.py"))
    assert mod["main"]([str(tmp_path / "o"), "--flights", *map(str, TWO), "--duration", "1"]
                       ) == 0
    out = capsys.readouterr().out
    assert out.startswith("leave-one-out:") and "tfg_rsdata" in out
    assert mod["main"]([str(tmp_path / "p"), "--flights", str(TWO[0])]) == 2


@pytest.mark.parametrize("noise_m", [0.002, 0.006])
def test_sonar_noise_fitter_recovers_the_simulators_value(noise_m):
    from drone.calibration.sonar_noise import fit

    # three 60 s hovers: a late echo ends a steady window (1 s of rolling sonar std), so one
    # flight's window can be 12-52 s (seeds 0-5 at 60 s: the fit read 0.88-1.12 x the value,
    # centred on it); the three together hold ~1000 second differences
    flights = [calibration.Flight(drone.fly(duration_s=60.0, seed=s, sensor_options={
        "sonar_noise_m": noise_m}).arrays, f"sim{s}") for s in (0, 1, 2)]
    got, how = fit(flights)["sensors.sonar_noise_m"]
    assert got == pytest.approx(noise_m, rel=0.1) and "3 flight" in how


def test_sonar_noise_fitter_on_real_flights(flights):
    from drone.calibration.sonar_noise import fit, flight_noise

    each = [flight_noise(f) for f in flights]
    assert all(0.0005 < v < 0.02 for v in each)
    assert fit(flights)["sensors.sonar_noise_m"][0] == pytest.approx(
        np.sqrt(np.mean(np.square(each))))
    assert fit([calibration.Flight({}, "empty")]) == {}  # nothing to fit: nothing claimed
