"""The logged frame's values in Python, derived from `drone.log.topics.FRAME`: one getter per
flight, compiled once from the declared sources (no hand-written tuple of 60 positions).

`frame_getter(sources, internal_fields)` -> f(r, fsw, c, w): the values of one cycle from its
readings `r`, the flight software `fsw` after its step, the motor commands `c` and the Truth
`w` at the cycle's start. `output_getter(names, internal_fields)` -> f(fsw): flight-software
outputs by their names (est_*, sp_*, u_*, int_*, sup_*), as the C kernel's flight software
gives them (the Python flight software called back from the kernel uses it)."""

from __future__ import annotations

import re

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _check(name: str) -> str:
    if not _NAME.match(name):
        raise ValueError(f"frame source name {name!r} is not an identifier")
    return name


def output_expr(name: str, internal_fields) -> str:
    """Python expression of a flight-software output over e (estimate), s (setpoint), u (control),
    sup (supervisor), i (internals)."""
    prefix, _, field = _check(name).partition("_")
    if name == "est_calibrated":
        return "(1.0 if e.calibrated else 0.0)"
    if name == "sp_armed":
        return "(1.0 if s.armed else 0.0)"
    if name == "sup_code":
        return "float(sup.code)"
    if name == "sup_land":
        return "(1.0 if sup.land > 0.5 else 0.0)"
    if prefix == "est":
        return f"e.{field}"
    if prefix == "sp":
        return f"s.{field}"
    if prefix == "u":
        return f"u.{field}"
    if prefix == "int":
        return f"i[{list(internal_fields).index(field)}]"
    raise ValueError(f"no flight-software output {name!r}")


def _value_expr(kind: str, name: str, internal_fields) -> str:
    if kind == "reading":
        return f"r.{_check(name)}"
    if kind == "output":
        return output_expr(name, internal_fields)
    if kind == "command":
        return f"c[{int(name)}]"
    if kind == "truth":
        m = re.fullmatch(r"w([1-4])", name)
        return f"w.rotor_speed_rad_s[{int(m.group(1)) - 1}]" if m else f"w.{_check(name)}"
    if kind == "world":
        return f"p[{int(name)}]"
    raise ValueError(f"unknown frame source kind {kind!r}")


_BINDINGS = (("e", "fsw.estimate"), ("s", "fsw.setpoint"), ("u", "fsw.control"),
             ("sup", "fsw.supervisor"), ("i", "fsw.internals()"))


def _prelude(exprs) -> str:
    """Bind only the names the expressions use (a fixed-point flight software has no
    `supervisor` object; internals() is not free)."""
    used = set(re.findall(r"\b([a-z]+)[.\[]", " ".join(exprs)))
    return "".join(f"    {n} = {v}\n" for n, v in _BINDINGS if n in used)


def frame_getter(sources, internal_fields):
    """f(r, fsw, c, w) -> the frame's values, in the order of `sources` ((kind, name) pairs of
    `drone.log.topics.frame_sources`)."""
    from drone.frames import vec_from_frd

    exprs = [_value_expr(k, n, internal_fields) for k, n in sources]
    body = ",\n        ".join(exprs)
    src = ("def values(r, fsw, c, w):\n" + _prelude(exprs)
           + "    p = vec_from_frd(w.x_m, w.y_m, -w.alt_m)\n"
           + f"    return ({body},)\n")
    ns = {"vec_from_frd": vec_from_frd}
    exec(compile(src, "<drone.frame_values.frame_getter>", "exec"), ns)
    return ns["values"]


def output_getter(names, internal_fields):
    """f(fsw) -> the listed flight-software outputs (a list of floats)."""
    exprs = [output_expr(n, internal_fields) for n in names]
    body = ", ".join(exprs)
    src = "def outputs(fsw):\n" + _prelude(exprs) + f"    return [{body}]\n"
    ns: dict = {}
    exec(compile(src, "<drone.frame_values.output_getter>", "exec"), ns)
    return ns["outputs"]
