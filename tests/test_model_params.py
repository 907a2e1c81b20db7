"""Parameters, mass properties and the thrust table reject bad input with ModelError."""

import math

import pytest

from drone.errors import ModelError
from drone.model import MODEL_PARAMS, DroneModel, ThrustTable
from drone.model.drone_model import DEFAULT_FOLDER
from drone.model.mass import MassProps, check_inertia, combine

GOOD = ([40, 80, 120], [0.025, 0.054, 0.083], [116.0, 169.6, 214.3])


def test_unknown_parameter_name_raises_model_error_naming_it():
    with pytest.raises(ModelError, match="model.motor_tua_s: unknown parameter.*motor_tau_s"):
        DroneModel.load(params={"motor_tua_s": 0.05})


def test_out_of_range_parameter_raises_model_error():
    with pytest.raises(ModelError, match="model.motor_tau_s"):
        DroneModel.load(params={"motor_tau_s": -1})


@pytest.mark.parametrize("name", ["mass_frame_kg", "mass_battery_kg", "mass_motor_kg", "mass_prop_kg"])
def test_mass_at_or_below_zero_raises_model_error(name):
    for bad in (0.0, -0.01):
        with pytest.raises(ModelError, match=name):
            DroneModel.load(params={name: bad})


def test_inertia_not_positive_definite_raises_model_error():
    with pytest.raises(ModelError, match="positive definite"):
        check_inertia("part.inertia", [[1e-5, 0, 0], [0, 1e-5, 0], [0, 0, 0.0]])
    with pytest.raises(ModelError, match="positive definite"):
        combine([MassProps(0.01, (0, 0, 0), ((-1e-6, 0, 0), (0, 1e-6, 0), (0, 0, 1e-6)))], "x")


def test_parameter_overrides_reach_the_model():
    heavier = DroneModel.load(params={"mass_battery_kg": 0.021})
    assert heavier.mass_kg == pytest.approx(0.078)
    assert heavier.hover_command > DroneModel.load().hover_command


def test_parallel_axis_theorem_of_two_point_like_parts():
    tiny = ((1e-12, 0, 0), (0, 1e-12, 0), (0, 0, 1e-12))
    a = MassProps(1.0, (1.0, 0.0, 0.0), tiny)
    b = MassProps(1.0, (-1.0, 0.0, 0.0), tiny)
    c = combine([a, b])
    assert c.com_m == (0.0, 0.0, 0.0)
    assert c.inertia_kgm2[1][1] == pytest.approx(2.0) and c.inertia_kgm2[2][2] == pytest.approx(2.0)
    assert c.inertia_kgm2[0][0] == pytest.approx(2e-12)


def test_model_readme_lists_every_parameter_from_the_declarations():
    text = (DEFAULT_FOLDER / "README.md").read_text()
    assert MODEL_PARAMS.markdown_table() in text, "regenerate the README table"


def test_every_parameter_states_a_kind_and_a_source():
    for p in MODEL_PARAMS.params.values():
        assert p.kind in ("measured", "published", "assumed", "derived") and p.source and p.unit


# --- thrust table ------------------------------------------------------------------------------
def _csv(tmp_path, rows):
    path = tmp_path / "table.csv"
    path.write_text("command,grams_on_scale,rotor_hz,thrust_per_motor_n\n"
                    + "".join(f"{c},0,{h},{t}\n" for c, t, h in rows))
    return path


def test_committed_table_loads_and_matches_the_shared_data():
    t = ThrustTable.load(DEFAULT_FOLDER / "thrust_stand.csv")
    assert len(t.command) == 12 and t.thrust(200) == pytest.approx(0.138566)


def test_non_monotonic_table_raises_model_error(tmp_path):
    path = _csv(tmp_path, [(40, 0.03, 116), (80, 0.02, 170), (120, 0.08, 214)])
    with pytest.raises(ModelError, match="not increasing"):
        ThrustTable.load(path)


def test_negative_table_value_raises_model_error(tmp_path):
    path = _csv(tmp_path, [(40, -0.03, 116), (80, 0.05, 170), (120, 0.08, 214)])
    with pytest.raises(ModelError, match="negative"):
        ThrustTable.load(path)


def test_nan_in_table_raises_model_error(tmp_path):
    path = _csv(tmp_path, [(40, 0.03, 116), (80, math.nan, 170), (120, 0.08, 214)])
    with pytest.raises(ModelError, match="nan"):
        ThrustTable.load(path)


def test_table_with_fewer_than_three_rows_raises_model_error(tmp_path):
    path = _csv(tmp_path, [(40, 0.03, 116), (80, 0.05, 170)])
    with pytest.raises(ModelError, match="2 row"):
        ThrustTable.load(path)


def test_model_load_reports_a_bad_table_file(tmp_path):
    import shutil

    folder = tmp_path / "rs"
    shutil.copytree(DEFAULT_FOLDER, folder, ignore=shutil.ignore_patterns("*.png", "*.xml"))
    _csv(folder, [(40, 0.03, 116), (80, 0.05, 170)]).rename(folder / "thrust_stand.csv")
    with pytest.raises(ModelError, match="thrust_stand.csv"):
        DroneModel.load(folder)


def test_table_inverses_are_exact_at_and_between_rows():
    t = ThrustTable.from_columns(*GOOD)
    for c in (40.0, 60.0, 100.0, 120.0):
        assert t.command_for_rotor_speed(t.rotor_speed(c)) == pytest.approx(c)
        w = t.rotor_speed_for_thrust(t.thrust(c))
        assert t.thrust_for_rotor_speed(w) == pytest.approx(t.thrust(c))


def test_importing_the_thrust_table_does_not_import_mujoco_or_trimesh():
    import subprocess
    import sys

    code = ("import sys; from drone.model.thrust_table import ThrustTable; "
            "print('mujoco' in sys.modules or 'trimesh' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
