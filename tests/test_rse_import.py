"""`drone log import`: the real RSE flights become logs with the simulator's topics and frames,
that plot, replay and read like simulated ones; bad files give one line and leave nothing."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from drone.cli import main
from drone.errors import LogError
from drone.log import read_log

FLIGHTS = Path(__file__).resolve().parents[2] / "shared" / "data" / "rolling_spider" / "flights"
LAYOUT = {"rse_example_2015-09": 27, "rse_example_2015-12": 29, "tfg_pid_altitude": 28,
          "tfg_fsf_altitude": 28, "tfg_pole_placement": 28, "tfg_lqr": 28, "tfg_rsdata": 28}
needs_flights = pytest.mark.skipif(not FLIGHTS.is_dir(),
                                   reason=f"the real flights are not at {FLIGHTS}")
sio = pytest.importorskip("scipy.io")


def raw(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The file read independently of the importer: time and {outport name: values}."""
    y = sio.loadmat(str(path))["rt_yout"][0, 0]
    sig = y["signals"][0]
    return y["time"].ravel(), {str(s["blockName"][0]).rsplit("/", 1)[1]:
                               np.asarray(s["values"], dtype=float) for s in sig}


def one(d: dict, *names: str) -> np.ndarray:
    return next(d[n] for n in names if n in d)


@needs_flights
def test_every_provided_flight_is_present():
    assert sorted(p.stem for p in FLIGHTS.glob("*.mat")) == sorted(LAYOUT)


@needs_flights
@pytest.mark.parametrize("name", sorted(LAYOUT))
def test_a_real_flight_imports_with_the_simulators_topics_and_frames(name, tmp_path):
    src = FLIGHTS / f"{name}.mat"
    out = tmp_path / f"{name}.mcap"
    assert main(["log", "import", str(src), str(out)]) == 0
    log = read_log(out)
    t, d = raw(src)
    n = len(t)
    meta = log.metadata
    assert meta["source_file"] == src.name
    assert meta["source_sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    assert meta["rse_layout"].startswith(f"{LAYOUT[name]} signals")
    assert meta["motor_values_against_spin"] == 0
    for topic in ("/sensors/imu", "/sensors/sonar", "/sensors/pressure", "/sensors/flow",
                  "/estimate", "/setpoint", "/motors"):
        assert log.count(topic) == n, topic
        np.testing.assert_allclose(log.topics[topic]["t_s"], t, atol=1e-9)
    assert log.count("/sensors/battery") == (n if LAYOUT[name] >= 28 else 0)
    for topic in ("/truth/pose", "/truth/twist", "/control"):  # what a real log lacks
        assert log.count(topic) == 0
    imu, est, mot = log.topics["/sensors/imu"], log.topics["/estimate"], log.topics["/motors"]
    assert np.array_equal(imu["acc_z"], d["ddzb"][:, 0])  # raw FRD, about -g at rest
    assert np.array_equal(imu["gyro_x"], d["pa"][:, 0])
    assert np.array_equal(est["alt_m"], -d["Z"][:, 0])  # NED z down -> altitude up
    assert np.array_equal(est["vz_up_m_s"], -d["dz"][:, 0])
    ref = one(d, "motors_refout", "motorsRS_cmdout")
    assert np.all(ref * [1, -1, 1, -1] >= 0)  # signed by spin direction
    for i in range(4):
        assert np.array_equal(mot[f"cmd{i + 1}"], np.abs(ref[:, i]))
        assert np.all(np.isnan(mot[f"omega{i + 1}"]))  # not measured
    pose_ref = one(d, "pose_refout", "poseRS_refout")
    assert np.array_equal(log.topics["/setpoint"]["alt_m"], -pose_ref[:, 2])
    assert np.array_equal(log.topics["/sensors/sonar"]["sonar_m"], d["altitude_sonarb"][:, 0])
    assert np.median(imu["acc_z"]) < -8.0  # FRD: gravity reads negative on z


@needs_flights
def test_plot_and_replay_work_on_an_imported_flight(tmp_path, capsys):
    out = tmp_path / "real.mcap"
    assert main(["log", "import", str(FLIGHTS / "rse_example_2015-12.mat"), str(out)]) == 0
    assert main(["plot", str(out), "-o", str(tmp_path / "real.png")]) == 0
    assert (tmp_path / "real.png").stat().st_size > 10_000
    from drone.replay import replay

    res = replay(out, tmp_path / "real.rrd")
    assert res.pose_topic == "/estimate"  # no ground truth: the estimate's pose
    assert res.rrd_path.stat().st_size > 10_000 and res.spinners == 0  # no rotor speeds
    assert main(["replay", str(out), "--rrd", str(tmp_path / "cli.rrd")]) == 0
    assert "pose from /estimate" in capsys.readouterr().out


@needs_flights
def test_an_imported_flight_decodes_with_the_mcap_library_alone(tmp_path):
    """What Foxglove does: the file's own protobuf schemas, no project code."""
    from mcap.reader import make_reader
    mcap_protobuf = pytest.importorskip("mcap_protobuf.decoder")

    src = FLIGHTS / "rse_example_2015-09.mat"  # the 27-signal layout
    out = tmp_path / "sep.mcap"
    assert main(["log", "import", str(src), str(out)]) == 0
    t, d = raw(src)
    acc = {}
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[mcap_protobuf.DecoderFactory()])
        for _, channel, message, m in reader.iter_decoded_messages(topics=["/sensors/imu"]):
            acc[message.log_time] = m.acc_x
    assert len(acc) == len(t)
    assert [acc[k] for k in sorted(acc)] == d["ddxb"][:, 0].tolist()


def test_replay_pose_falls_back_to_the_estimate():
    from drone.frames import euler_frd_to_quat
    from drone.log.reader import FlightLog
    from drone.replay.scene import pose_track

    t = np.arange(0.0, 1.0, 0.005)
    n = len(t)
    est = {"t_s": t, "roll_rad": np.full(n, 0.1), "pitch_rad": np.zeros(n),
           "yaw_rad": np.full(n, np.pi / 2), "alt_m": np.full(n, 1.2),
           "vx_m_s": np.full(n, 0.5), "vy_m_s": np.zeros(n)}
    log = FlightLog(path=Path("x.mcap"), declarations={}, metadata={}, schema_version=1,
                    attachments=[], complete=True, stopped="",
                    topics={"/estimate": est, "/truth/pose": {"t_s": np.zeros(0)}})
    topic, tt, xyz, q = pose_track(log)
    assert topic == "/estimate"
    # heading east (yaw +90 deg, turning right) at 0.5 m/s: world y right = MuJoCo -y
    np.testing.assert_allclose(xyz[-1], [0.0, -0.5 * t[-1], 1.2], atol=1e-9)
    w, x, y, z = euler_frd_to_quat(0.1, 0.0, np.pi / 2)
    np.testing.assert_allclose(q[0], [x, y, z, w])


def _one_line_error(capsys, *names: str) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("drone: error: ") and "\n" not in err
    for name in names:
        assert name in err
    return err


def test_a_foreign_mat_file_is_one_line_and_leaves_no_output(tmp_path, capsys):
    src = tmp_path / "other.mat"
    sio.savemat(str(src), {"speeds": np.arange(5.0), "label": "not a flight"})
    out = tmp_path / "out.mcap"
    assert main(["log", "import", str(src), str(out)]) == 2
    err = _one_line_error(capsys, "other.mat", "rt_yout")
    assert "speeds" in err  # says what it found instead
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.mat"]


def test_a_file_that_is_not_mat_is_one_line_and_leaves_no_output(tmp_path, capsys):
    src = tmp_path / "notes.mat"
    src.write_text("time,z\n0,1\n")
    out = tmp_path / "out.mcap"
    assert main(["log", "import", str(src), str(out)]) == 2
    _one_line_error(capsys, "notes.mat", "not a readable MATLAB .mat file")
    assert not out.exists()
    assert main(["log", "import", str(tmp_path / "missing.mat"), str(out)]) == 2
    _one_line_error(capsys, "missing.mat", "not found")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.mat"]


def test_a_matlab_v73_file_says_how_to_resave_it(tmp_path, capsys):
    src = tmp_path / "new.mat"  # the 128-byte MAT header of a v7.3 (HDF5) file
    src.write_bytes(b"MATLAB 7.3 MAT-file, HDF5 schema 1.00 .".ljust(124, b" ") + b"\x00\x02IM"
                    + b"\x89HDF\r\n\x1a\n" + bytes(64))
    assert main(["log", "import", str(src), str(tmp_path / "out.mcap")]) == 2
    _one_line_error(capsys, "new.mat", "v7.3", "-v7")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.mat"]


@needs_flights
def test_a_flight_missing_a_signal_names_it(tmp_path, capsys):
    mat = sio.loadmat(str(FLIGHTS / "tfg_rsdata.mat"))
    y = mat["rt_yout"]
    sig = y["signals"][0, 0]
    keep = [i for i in range(sig.shape[1]) if not str(sig[0, i]["blockName"][0]).endswith("prsb")]
    y["signals"][0, 0] = sig[:, keep]
    src = tmp_path / "cut.mat"
    sio.savemat(str(src), {"rt_yout": y})
    out = tmp_path / "cut.mcap"
    assert main(["log", "import", str(src), str(out)]) == 2
    _one_line_error(capsys, "cut.mat", "missing prsb")
    assert not out.exists()


@needs_flights
def test_a_failure_while_writing_leaves_no_output(tmp_path, monkeypatch):
    from drone.log import writer
    from drone.log.rse_import import import_rse

    def broken(self, rows):
        raise LogError("disk", "full")

    monkeypatch.setattr(writer.Frame, "write_block", broken)
    out = tmp_path / "real.mcap"
    with pytest.raises(LogError, match="full"):
        import_rse(FLIGHTS / "tfg_rsdata.mat", out)
    assert list(tmp_path.iterdir()) == []


def test_the_output_must_be_an_mcap_in_an_existing_folder(tmp_path):
    from drone.log.rse_import import import_rse

    with pytest.raises(LogError, match="must be an .mcap"):
        import_rse(tmp_path / "a.mat", tmp_path / "a.csv")
    with pytest.raises(LogError, match="does not exist"):
        import_rse(tmp_path / "a.mat", tmp_path / "no" / "a.mcap")
