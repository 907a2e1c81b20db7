"""Anyone's controller in the loop: chosen by name, file, module, entry point or object, with
no silent fallback; traceable ones in the kernel's C, the rest through the Python callback;
state the tracer would freeze refused, naming the attribute."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from drone.errors import ConfigError, FirmwareError
from drone.flight import fly
from drone.fsw.controllers import (CONTROLLERS, PidController, available_controllers,
                                   make_controller, resolve_controller)
from drone.signals import ControlOutput
from firmware_gen.capture import UndeclaredStateError

ROOT = Path(__file__).resolve().parents[1]
SHORT = dict(duration_s=0.5, seed=1)  # calibration, takeoff, 0.5 s of hover, landing

MARKED = '''
from drone.fsw.controllers import PidController
from drone.fsw.ops import clamp  # a name bound from ops: the tracer must patch this module

class Marked(PidController):
    """The PID with a constant logged marker and a clamp bound by name."""
    INTERNAL_FIELDS = PidController.INTERNAL_FIELDS + ("marker",)

    def step(self, est, sp):
        self.marker = 42.0
        u = super().step(est, sp)
        return type(u)(clamp(u.thrust_n, 0.0, 1.0), u.tau_x_nm, u.tau_y_nm, u.tau_z_nm)
'''


class Marked(PidController):
    INTERNAL_FIELDS = PidController.INTERNAL_FIELDS + ("marker",)

    def step(self, est, sp):
        self.marker = 42.0
        return super().step(est, sp)


def _marker(result) -> np.ndarray:
    return result.arrays["/control/internals"]["marker"]


@pytest.fixture
def package(tmp_path, monkeypatch):
    """An 'installed' package: pkgctl with an entry point `markctl` in drone.controllers."""
    (tmp_path / "pkgctl").mkdir()
    (tmp_path / "pkgctl" / "__init__.py").write_text(MARKED)
    info = tmp_path / "pkgctl-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: pkgctl\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[drone.controllers]\nmarkctl = pkgctl:Marked\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop("pkgctl", None)


def test_a_registered_name_flies_that_controller(monkeypatch):
    monkeypatch.setitem(CONTROLLERS, "marked", Marked)
    r = fly(controller="marked", engine="python", **SHORT)
    assert r.summary["controller"] == "marked"
    assert np.all(_marker(r) == 42.0) and len(_marker(r)) > 100


def test_an_installed_entry_point_flies_that_controller(package):
    assert "markctl" in available_controllers()
    cls = resolve_controller("markctl")
    assert cls.__module__ == "pkgctl" and cls.__name__ == "Marked"
    r = fly(controller="markctl", **SHORT)  # kernel: traced, its module's clamp patched
    assert r.summary["fsw_runs_in"] == "c"
    assert np.all(_marker(r) == 42.0)


def test_file_and_module_specs_and_objects(package, tmp_path):
    f = tmp_path / "mine.py"
    f.write_text(MARKED)
    a = resolve_controller(f"{f}:Marked")
    b = resolve_controller("pkgctl:Marked")
    assert a.__name__ == b.__name__ == "Marked" and a is not b
    # an instance: its config is used and the instance itself is not flown (a copy is)
    inst = Marked(dataclasses.replace(PidController().cfg, kp_alt_n_m=0.9))
    got = make_controller(inst)
    assert got is not inst and got.cfg.kp_alt_n_m == 0.9
    r = fly(controller=inst, **SHORT)
    assert r.summary["controller"] == "Marked" and np.all(_marker(r) == 42.0)
    assert r.summary["fsw_runs_in"] == "c"
    assert inst.i_alt == 0.0 and inst.marker == 0.0  # as reset() left it


def test_unknown_or_wrong_controllers_never_fall_back(package, tmp_path):
    with pytest.raises(ConfigError) as e:
        make_controller("lqr")
    msg = str(e.value)
    assert "unknown controller 'lqr'" in msg
    for name in ("open_loop", "p", "pid", "markctl"):
        assert name in msg
    f = tmp_path / "two.py"
    f.write_text(MARKED)
    with pytest.raises(ConfigError, match="has no class 'Nope'.*Marked"):
        resolve_controller(f"{f}:Nope")
    with pytest.raises(ConfigError, match="does not exist"):
        resolve_controller(f"{tmp_path / 'absent.py'}:X")
    with pytest.raises(ConfigError, match="not a controller class"):
        resolve_controller(int)
    with pytest.raises(ConfigError, match="cannot import module"):
        resolve_controller("no_such_pkg_xyz:Thing")


def test_gain_works_for_a_user_controllers_config():
    from drone.flight_setup import with_gains
    from drone.fsw.flight_software import FswConfig
    from drone.model.thrust_table import ThrustTable

    table = ThrustTable.load(ROOT / "models" / "rolling_spider" / "thrust_stand.csv")
    base = FswConfig(table=table, controller="examples/lqr.py:Lqr")
    cfg = with_gains(base, {"alt_max_m": 0.1})
    assert cfg.controller_config.alt_max_m == 0.1
    with pytest.raises(ConfigError, match=r"gains\['alt_max_m'\]: '0.1' is not a number"):
        with_gains(base, {"alt_max_m": "0.1"})
    with pytest.raises(ConfigError, match="not finite"):
        with_gains(base, {"alt_max_m": math.inf})
    with pytest.raises(ConfigError) as e:
        with_gains(base, {"nonsense": 1})
    assert "Lqr has no such gain" in str(e.value) and "tilt_max_rad" in str(e.value)


def test_cli_lists_the_controllers_and_the_gains_on_one_line():
    def drone(*args):
        return subprocess.run([sys.executable, "-m", "drone", "fly", "--no-log", *args],
                              capture_output=True, text=True, cwd=ROOT, timeout=300)

    r = drone("--controller", "lqr")
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "open_loop, p, pid" in r.stderr
    r = drone("--controller", "examples/lqr.py:Lqr", "--gain", "nonsense=1")
    assert r.returncode == 2 and "alt_max_m" in r.stderr and r.stderr.count("\n") == 1


# --- state the tracer would freeze ---------------------------------------------------------
class PrevError(PidController):
    """A derivative on the altitude error kept in an undeclared attribute."""

    def reset(self):
        super().reset()
        self.prev_e = 0.0

    def step(self, est, sp):
        u = super().step(est, sp)
        e = sp.alt_m - est.alt_m
        d = e - self.prev_e
        self.prev_e = e
        return ControlOutput(u.thrust_n + 0.5 * d, u.tau_x_nm, u.tau_y_nm, u.tau_z_nm)


class PrevErrorDeclared(PrevError):
    STATE_FIELDS = PidController.STATE_FIELDS + ("prev_e",)


class CountsSteps(PidController):
    def reset(self):
        super().reset()
        self.n = 0

    def step(self, est, sp):
        self.n += 1  # a Python counter: C would see it frozen at 1
        return super().step(est, sp)


def test_undeclared_state_is_refused_naming_the_attribute():
    with pytest.raises(UndeclaredStateError) as e:
        fly(controller=PrevError, **SHORT)
    msg = str(e.value)
    assert msg.startswith("controller.prev_e:") and "\n" not in msg
    assert "STATE_FIELDS" in msg
    with pytest.raises(UndeclaredStateError, match=r"^controller\.n: changes in step\(\)"):
        fly(controller=CountsSteps, **SHORT)


def test_an_internal_read_before_it_is_written_is_refused():
    class ReadsFirst(PidController):  # reads last step's p_alt before this step writes it
        def step(self, est, sp):
            bias = 0.01 * self.p_alt
            u = super().step(est, sp)
            return ControlOutput(u.thrust_n + bias, u.tau_x_nm, u.tau_y_nm, u.tau_z_nm)

    with pytest.raises(UndeclaredStateError, match=r"^controller\.p_alt: is read in step\(\) "
                       "before step\\(\\) writes it"):
        fly(controller=ReadsFirst, **SHORT)


def test_declared_python_state_flies_in_c_as_in_python():
    from test_kernel import assert_same_flight

    kw = dict(controller=PrevErrorDeclared, duration_s=2.0, seed=2)
    k = fly(**kw)
    assert k.summary["fsw_runs_in"] == "c"  # no STATE_RANGES needed for C double
    assert_same_flight(fly(engine="python", **kw), k)


def test_untraceable_code_flies_through_the_callback_as_in_python():
    from test_kernel import assert_same_flight

    kw = dict(controller="examples/numpy_pd.py:NumpyPD", duration_s=2.0, seed=2)
    k = fly(**kw)
    assert k.summary["fsw_runs_in"] == "python callback"
    notice = k.summary["notice"]
    assert "numpy_pd.py:" in notice and "docs/controllers.md" in notice and "\n" not in notice
    assert k.summary["exit_status"] == "completed"
    assert_same_flight(fly(engine="python", **kw), k)


def test_the_firmware_says_what_is_missing():
    with pytest.raises(FirmwareError) as e:
        fly(controller="examples/numpy_pd.py:NumpyPD", controller_impl="fixed", **SHORT)
    assert "needs a traceable controller" in str(e.value) and "numpy_pd.py:" in str(e.value)
    with pytest.raises(FirmwareError, match=r"state controller\.prev_e.*no declared range.*"
                       "STATE_RANGES"):
        fly(controller=PrevErrorDeclared, controller_impl="fixed", **SHORT)


# --- the traceable style's rules (docs/controllers.md), each checked ------------------------
def _trace(controller_cls):
    from drone.fsw.flight_software import FlightSoftware, FswConfig
    from drone.model.thrust_table import ThrustTable
    from firmware_gen.fsw_spec import trace_fsw

    table = ThrustTable.load(ROOT / "models" / "rolling_spider" / "thrust_stand.csv")
    return trace_fsw(FlightSoftware(FswConfig(table=table, controller=controller_cls)),
                     float_only=True)


BROKEN_RULES = {
    "if": "if est.alt_m > 1.0:\n    thrust = thrust + 0.01",
    "ternary": "thrust = thrust + (0.01 if est.alt_m > 1.0 else 0.0)",
    "and": "thrust = thrust + 0.01 * (est.alt_m > 1.0 and est.roll_rad > 0.0)",
    "builtin_min": "thrust = min(thrust, 1.0)",
    "divide_by_signal": "thrust = thrust + 0.001 / est.alt_m",
    "math": "thrust = thrust + 0.01 * math.sin(est.roll_rad)",
    "numpy": "thrust = float(np.clip(np.asarray([thrust], dtype=float), 0.0, 1.0)[0])",
}


@pytest.mark.parametrize("rule", sorted(BROKEN_RULES))
def test_each_broken_rule_stops_the_tracer_at_its_line(rule, tmp_path):
    from firmware_gen.capture import UntraceableError

    body = textwrap.indent(BROKEN_RULES[rule], " " * 8)
    f = tmp_path / f"rule_{rule}.py"
    f.write_text(textwrap.dedent('''
        import math
        import numpy as np
        from drone.fsw.controllers import PidController
        from drone.signals import ControlOutput

        class Broken(PidController):
            def step(self, est, sp):
                u = super().step(est, sp)
                thrust = u.thrust_n
        ''') + body + "\n        return ControlOutput(thrust, u.tau_x_nm, u.tau_y_nm, u.tau_z_nm)\n")
    cls = resolve_controller(f"{f}:Broken")
    with pytest.raises(UntraceableError) as e:
        _trace(cls)
    assert f"rule_{rule}.py:1" in str(e.value)  # the line in the user's file (lines 10..12)
    r = fly(controller=f"{f}:Broken", engine="python", duration_s=0.0)  # plain Python flies it
    assert r.summary["exit_status"] == "completed"


class DocFirst(PidController):  # docs/controllers.md, worked example, before
    STATE_FIELDS = INTERNAL_FIELDS = ()

    def __init__(self, config=None, vehicle=None):
        super().__init__()
        self.weight_n = 0.068 * 9.80665

    def reset(self):
        self.prev_e, self.i = 0.0, 0.0

    def step(self, est, sp):
        e = sp.alt_m - est.alt_m
        d = (e - self.prev_e) / self.dt
        self.prev_e = e
        if est.alt_m > 0.1:
            self.i += e * self.dt
        return ControlOutput(self.weight_n + 1.1 * e + 0.1 * d + self.i, 0.0, 0.0, 0.0)


class DocNoIf(DocFirst):  # the `if` removed, the state still undeclared
    def step(self, est, sp):
        from drone.fsw import ops

        e = sp.alt_m - est.alt_m
        d = (e - self.prev_e) / self.dt
        self.prev_e = e
        self.i = ops.clamp(ops.select(est.alt_m > 0.1, self.i + e * self.dt, self.i), -0.5, 0.5)
        return ControlOutput(self.weight_n + 1.1 * e + 0.1 * d + self.i, 0.0, 0.0, 0.0)


class DocTraceable(DocNoIf):  # after: declared, with ranges for the firmware
    STATE_FIELDS = ("prev_e", "i")
    STATE_RANGES = {"prev_e": (-12.0, 12.0), "i": (-0.5, 0.5)}


def test_the_documented_worked_example_behaves_as_documented():
    from firmware_gen.capture import UntraceableError

    with pytest.raises(UntraceableError, match="branching"):
        _trace(DocFirst)
    with pytest.raises(UndeclaredStateError, match=r"^controller\.prev_e: holds a signal after "
                       r"step\(\) but is not declared state"):
        _trace(DocNoIf)
    _trace(DocTraceable)  # C double
    s = fly(controller=DocTraceable, controller_impl="sil", duration_s=0.0).summary
    assert s["fsw_runs_in"] == "c" and s["controller_impl"] == "sil"


def test_a_python_list_grown_in_step_is_undeclared_state():
    class Remembers(PidController):
        def reset(self):
            super().reset()
            self.history = []

        def step(self, est, sp):
            self.history.append(1.0)
            return super().step(est, sp)

    with pytest.raises(UndeclaredStateError, match=r"^controller\.history: changes in step\(\)"):
        _trace(Remembers)
