"""Project errors: one line naming where, what and the fix; they survive a process pool."""

import pickle

import pytest

from drone.cli import main
from drone.errors import ConfigError, DroneError, LogError, ModelError


@pytest.mark.parametrize("cls", [DroneError, ModelError, ConfigError, LogError])
def test_errors_pickle_with_their_message_and_fields(cls):
    e = pickle.loads(pickle.dumps(cls("parts/frame.stl", "is empty", "export it again")))
    assert type(e) is cls and (e.where, e.problem, e.fix) == ("parts/frame.stl", "is empty",
                                                              "export it again")
    assert str(e) == "parts/frame.stl: is empty (export it again)"


def test_cli_prints_a_project_error_as_one_line_and_exits_2(capsys, tmp_path):
    bad = tmp_path / "not.mcap"
    bad.write_text("hello")
    assert main(["log", "info", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("drone: error: ") and str(bad) in err[0]
