"""The flight software is traceable: its step functions never branch in Python on a signal.

Every signal is replaced by a symbol whose `bool()` raises, and `drone.fsw.ops` by symbolic
versions, as `firmware_gen` does; one full `FlightSoftware.core_step` for each controller must
go through, and every state field must come out symbolic (so a tracer sees all of it).
"""

from pathlib import Path

import pytest

from drone.fsw import ops
from drone.fsw.flight_software import FlightSoftware, FswConfig
from drone.model.thrust_table import ThrustTable
from drone.signals import SETPOINT_EXTRAS, SensorReadings, Setpoint

TABLE = ThrustTable.load(Path(__file__).resolve().parents[1] / "models" / "rolling_spider"
                         / "thrust_stand.csv")


class Sym:
    def __init__(self, name="s"):
        self.name = name

    def _op(self, other):
        if isinstance(other, Sym) or isinstance(other, (int, float)):
            return Sym()
        raise TypeError(f"unexpected operand {other!r}")

    __add__ = __radd__ = __sub__ = __rsub__ = __mul__ = __rmul__ = _op
    __lt__ = __le__ = __gt__ = __ge__ = _op

    def __truediv__(self, other):
        if isinstance(other, Sym):
            raise TypeError("division by a signal")
        return Sym()

    def __rtruediv__(self, other):
        raise TypeError("division by a signal")

    def __neg__(self):
        return Sym()

    def __bool__(self):
        raise TypeError(f"Python branch on signal {self.name}")

    def __float__(self):
        raise TypeError("float() of a signal")

    __int__ = __index__ = __float__


def sym(*_args, **_kw):
    return Sym()


@pytest.fixture
def symbolic_ops(monkeypatch):
    for name in ("select", "clamp", "minimum", "maximum", "absolute", "logical_and",
                 "logical_or", "logical_not", "atan2", "sqrt", "wrap_pi"):
        monkeypatch.setattr(ops, name, sym)

    def interp(xs, ys, x):
        assert isinstance(xs, tuple) and isinstance(ys, tuple)  # constant tables
        return Sym()

    monkeypatch.setattr(ops, "interp", interp)


def test_sym_refuses_python_branching():
    with pytest.raises(TypeError):
        bool(Sym() > 0)


@pytest.mark.parametrize("controller", ["open_loop", "p", "pid"])
def test_core_step_traces_without_python_branches_on_signals(controller, symbolic_ops):
    fsw = FlightSoftware(FswConfig(table=TABLE, controller=controller))
    for comp in fsw.components.values():
        for f in comp.STATE_FIELDS:
            setattr(comp, f, Sym(f))
    r = SensorReadings(*(Sym(n) for n in SensorReadings.__slots__))
    cmd = Setpoint(*(Sym(f) for f in ("alt", "roll", "pitch", "yaw", "armed")), "hover",
                   *(Sym(f) for f in SETPOINT_EXTRAS))
    out = fsw.core_step(r, cmd, Sym("takeoff"))
    assert len(out) == 4 and all(isinstance(c, Sym) for c in out)
    for name, comp in fsw.components.items():
        for f in comp.STATE_FIELDS:
            assert isinstance(getattr(comp, f), Sym), f"{name}.{f} was not updated symbolically"
