"""Declared fields of configuration dataclasses: type, physical range, unit and CLI option,
written once next to the field; the checks derive from the declaration.

    @dataclass(frozen=True)
    class FlightConfig:
        duration_s: float | None = spec(None, lo=0.0, hi=1e6, unit="s", optional=True,
                                        option="--duration")

    check_fields(cfg, naming)   # ConfigError naming the field as the user wrote it

`Naming` says how the user called a field: `PYTHON` by its keyword (`duration_s`,
`gains['kp_alt_n_m']`), `CLI` by its option (`--duration`, `--gain kp_alt_n_m`), so one check
gives the right name in both.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
from dataclasses import MISSING, dataclass
from typing import Any

from drone.errors import ConfigError

NUMBER, INT, BOOL, STR, PATH, DICT, ANY = "number", "int", "bool", "str", "path", "dict", "any"
_WHAT = {NUMBER: "a number", INT: "a whole number", BOOL: "True or False", STR: "a string",
         PATH: "a path (str or pathlib.Path)", DICT: "a dict", ANY: "anything"}


@dataclass(frozen=True)
class Spec:
    kind: str = NUMBER  # NUMBER, INT, BOOL, STR, PATH, DICT or ANY
    lo: float | None = None  # physical range (inclusive unless lo_open), in `unit`
    hi: float | None = None
    unit: str = ""
    lo_open: bool = False  # the range is (lo, hi]
    optional: bool = False  # None is allowed
    choices: tuple = ()  # allowed values (a string field)
    option: str | None = None  # the CLI option that sets the field, e.g. "--duration"
    option_scale: float = 1.0  # the option's value = the field's x this (e.g. 100: percent)
    option_unit: str | None = None  # the option's unit, when it differs from `unit`

    def range_text(self, scale: float = 1.0, unit: str | None = None) -> str:
        unit = self.unit if unit is None else unit
        lo, hi = (_num(v if scale == 1.0 else v * scale) for v in (self.lo, self.hi))
        return f"{'(' if self.lo_open else '['}{lo}, {hi}]{' ' + unit if unit else ''}"


def spec(default=MISSING, *, default_factory=MISSING, **kw) -> Any:
    """A dataclass field declared with a `Spec` (its keywords) in its metadata."""
    return dataclasses.field(default=default, default_factory=default_factory,
                             metadata={"spec": Spec(**kw)})


def spec_of(f: dataclasses.Field) -> Spec | None:
    return f.metadata.get("spec")


def specs(cls) -> dict[str, Spec]:
    """Field name -> Spec of a dataclass (class or instance), declared fields only."""
    return {f.name: s for f in dataclasses.fields(cls) if (s := spec_of(f)) is not None}


class Naming:
    """How the user named a field: by the dataclass keyword (Python) or by the CLI option."""

    def __init__(self, cli: bool) -> None:
        self.cli = cli

    def where(self, name: str, s: Spec | None = None) -> str:
        return s.option if self.cli and s is not None and s.option else name

    def item(self, name: str, key: str, s: Spec | None = None) -> str:
        """One entry of a dict field: `gains['kp']` from Python, `--gain kp` from the CLI."""
        if self.cli and s is not None and s.option:
            return f"{s.option} {key}"
        return f"{name}[{key!r}]"

    def scale(self, s: Spec) -> tuple[float, str]:
        if self.cli and s.option:
            return s.option_scale, s.unit if s.option_unit is None else s.option_unit
        return 1.0, s.unit


PYTHON, CLI = Naming(cli=False), Naming(cli=True)


def _num(v: float) -> str:
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e7:
        return str(int(v))
    return f"{v:g}"


def _is_kind(value, kind: str) -> bool:
    if kind == NUMBER:
        return isinstance(value, numbers.Real) and not isinstance(value, bool)
    if kind == INT:
        return isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if kind == BOOL:
        return isinstance(value, bool)
    if kind == STR:
        return isinstance(value, str)
    if kind == PATH:
        return isinstance(value, (str, os.PathLike))
    if kind == DICT:
        return isinstance(value, dict)
    if kind == ANY:  # checked by its own resolver (e.g. the controller spec)
        return True
    raise ValueError(f"unknown kind {kind!r}")


def check_value(value, s: Spec, where: str, naming: Naming = PYTHON):
    """`value` if it is of the declared kind, in range and among the choices; else a
    ConfigError at `where` that says the allowed values."""
    if value is None and s.optional:
        return value
    if not _is_kind(value, s.kind):
        raise ConfigError(where, f"{value!r} is not {_WHAT[s.kind]}",
                          f"give {_WHAT[s.kind]}" + (f" in {s.range_text()}" if s.lo is not None
                                                    else ""))
    if s.choices and value not in s.choices:
        raise ConfigError(where, f"unknown value {value!r}",
                          f"choose one of {', '.join(map(str, s.choices))}")
    if s.kind in (NUMBER, INT) and (s.lo is not None or s.hi is not None):
        scale, unit = naming.scale(s)
        shown = f"{_num(value if scale == 1.0 else value * scale)}{' ' + unit if unit else ''}"
        allowed = s.range_text(scale, unit)
        if math.isnan(value):
            raise ConfigError(where, "nan is not a number", f"give a value in {allowed}")
        if math.isinf(value):
            raise ConfigError(where, f"{shown} is not finite", f"give a value in {allowed}")
        below = value <= s.lo if s.lo_open else value < s.lo
        if below or value > s.hi:
            raise ConfigError(where, f"{shown} is out of range",
                              f"give a value in {allowed}")
    return value


def check_fields(obj, naming: Naming = PYTHON) -> None:
    """Check every declared field of the dataclass instance `obj` against its Spec."""
    for name, s in specs(obj).items():
        check_value(getattr(obj, name), s, naming.where(name, s), naming)
