"""`drone model info --json` and `drone model export`, and their one-line errors."""

import json
import shutil
import subprocess
import sys

import pytest

from drone.cli import main
from drone.model.drone_model import DEFAULT_FOLDER


def test_model_info_json_prints_one_object_with_the_required_fields(capsys):
    assert main(["model", "info", "--json"]) == 0
    out = capsys.readouterr().out
    info = json.loads(out)
    assert out.count("\n") == 1
    assert info["mass_kg"] == pytest.approx(0.068, rel=0.01)
    assert len(info["com_m"]) == 3
    assert len(info["inertia_kgm2"]) == 3 and all(len(r) == 3 for r in info["inertia_kgm2"])
    assert 10 < info["hover_command"] < 500
    assert info["max_thrust_to_weight"] > 1.2


def test_model_info_with_wheels_is_heavier(capsys):
    main(["model", "info", "--json"])
    plain = json.loads(capsys.readouterr().out)
    main(["model", "info", "--json", "--wheels"])
    wheeled = json.loads(capsys.readouterr().out)
    assert wheeled["mass_kg"] > plain["mass_kg"]


def test_unknown_parameter_prints_one_line_and_exits_2(capsys):
    assert main(["model", "info", "--param", "motor_tua_s=0.1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "motor_tua_s" in err and "unknown parameter" in err


def test_malformed_param_option_prints_one_line_and_exits_2(capsys):
    assert main(["model", "info", "--param", "motor_tau_s"]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err


def test_bad_part_through_the_console_exits_non_zero_with_one_line(tmp_path):
    folder = tmp_path / "rs"
    shutil.copytree(DEFAULT_FOLDER, folder, ignore=shutil.ignore_patterns("*.png"))
    (folder / "assets" / "frame.stl").write_text("solid x\nfacet normal 0 0 1\nendsolid x\n")
    r = subprocess.run([sys.executable, "-m", "drone", "model", "info", "--folder", str(folder)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "frame.stl" in r.stderr and "ASCII STL" in r.stderr


def test_export_writes_both_xml_files_into_the_model_folder(tmp_path, capsys):
    folder = tmp_path / "rs"
    shutil.copytree(DEFAULT_FOLDER, folder, ignore=shutil.ignore_patterns("*.png", "*.xml"))
    assert main(["model", "export", "--folder", str(folder)]) == 0
    for name in ("rolling_spider.xml", "scene.xml"):
        assert (folder / name).read_text() == (DEFAULT_FOLDER / name).read_text()
