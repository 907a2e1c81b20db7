"""System identification: fit a drone's parameters to its real flight logs (`drone calibrate`).

    from drone import calibration
    flights = calibration.load_flights(["a.mat", "b.mat"])     # imported like drone log import
    cal = calibration.calibrate(flights)
    cal.write("my_drone.toml"); print(cal.report())

Fitters are the modules of this package: each has
`fit(flights: list) -> dict[str, tuple[float, str]]`, where a flight is what `drone.log.read`
gives for an imported real log (topic -> arrays; here a `Flight`, that dict with the log's
`name` and `metadata` as attributes) and each key is "SET.param" of a parameter set a flight
uses (`drone.paramset.flight_sets()`), mapped to (value, how it was fitted). They are found with
pkgutil, so a new module here needs no registration. `calibrate` runs every fitter on all the
flights (the values written) and on each flight alone (the spread the report shows), and checks
every value against its declaration before anything is written.
"""

from __future__ import annotations

import importlib
import math
import pkgutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from drone.errors import DroneError, LogError, ModelError


class Flight(dict):
    """One real flight: `drone.log.read`'s topics dict, with `name` (the file's stem), `path`
    and `metadata` (the imported log's: source file, RSE's calibration, ...)."""

    def __init__(self, topics: dict, name: str, path: Path | None = None,
                 metadata: dict | None = None) -> None:
        super().__init__(topics)
        self.name, self.path, self.metadata = name, path, dict(metadata or {})


def fitters() -> dict[str, Callable]:
    """Module name -> its `fit`, for every module of this package that has one."""
    out = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{__name__}.{info.name}")
        if callable(getattr(mod, "fit", None)):
            out[info.name] = mod.fit
    return out


def load_flights(paths) -> list[Flight]:
    """Read real flights: RSE `.mat` logs (imported as `drone log import` does, through a
    temporary MCAP) or MCAP logs already imported. LogError naming a file that is neither."""
    from drone.log import read_log
    from drone.log.rse_import import import_rse

    flights = []
    with tempfile.TemporaryDirectory(prefix="drone-calibrate-") as tmp:
        for p in map(Path, paths):
            if p.suffix.lower() == ".mat":
                log = read_log(import_rse(p, Path(tmp) / f"{p.stem}.mcap").path)
            elif p.suffix.lower() == ".mcap":
                if not p.is_file():
                    raise LogError(p, "file not found", "give a real flight's .mat or .mcap")
                log = read_log(p)
                if log.metadata.get("origin") != "real flight":
                    raise LogError(p, "not an imported real flight (a simulated log?)",
                                   "give the RSdata.mat the drone wrote, or its drone log import")
            else:
                raise LogError(p, "neither an RSE .mat log nor an imported .mcap",
                               "give the RSdata.mat the drone wrote")
            flights.append(Flight(log.topics, p.stem, p, log.metadata))
    stems = [f.name for f in flights]
    for f in flights:  # two RSdata.mat from different folders: name them by folder too
        if stems.count(f.name) > 1:
            f.name = f"{f.path.parent.name}/{f.path.stem}"
    return flights


@dataclass
class Calibration:
    """The fit: values {"SET.param": (value, note)}, the fitter of each, and each parameter's
    fit from every flight alone (None where that flight cannot give it)."""

    flights: list[str]
    values: dict[str, tuple[float, str]] = field(default_factory=dict)
    fitter: dict[str, str] = field(default_factory=dict)
    per_flight: dict[str, list[float | None]] = field(default_factory=dict)
    rejected: dict[str, str] = field(default_factory=dict)  # "SET.param" -> why (not written)

    def notes(self) -> dict[str, tuple[float, str]]:
        """The values with their notes as the TOML carries them: how, and from which flights."""
        src = ", ".join(self.flights)
        return {k: (v, f"{how} [{self.fitter[k]}; from {src}]") for k, (v, how) in
                self.values.items()}

    def write(self, path) -> Path:
        from drone import params_file

        return params_file.write(path, self.notes(), header=(
            "A drone's parameters, fitted by `drone calibrate` to its real flights:\n"
            + "\n".join(f"  {n}" for n in self.flights)
            + "".join(f"\nnot written (kept at the default): {k}: {why}"
                      for k, why in sorted(self.rejected.items()))
            + "\nFly it with: drone fly --params THIS_FILE"))

    def rows(self) -> list[dict]:
        """Per parameter: value, declared default and unit, the per-flight fits and spread."""
        from drone.paramset import flight_sets

        sets = flight_sets()
        out = []
        for key, (value, how) in sorted(self.values.items()):
            s, _, k = key.partition(".")
            p = sets[s].params[k]
            each = [v for v in self.per_flight.get(key, []) if v is not None]
            out.append({"parameter": key, "value": value, "default": p.default, "unit": p.unit,
                        "per_flight": self.per_flight.get(key, []),
                        "min": min(each) if each else None, "max": max(each) if each else None,
                        "fitter": self.fitter[key], "how": how})
        return out

    def report(self) -> str:
        """The fit report: one row per parameter."""
        rows = self.rows()
        head = ("parameter", "value", "default", "unit", "per flight min..max (n)", "fitter")
        cells = [head] + [(r["parameter"], f"{r['value']:.6g}", f"{r['default']:.6g}", r["unit"],
                           "-" if r["min"] is None else
                           f"{r['min']:.4g}..{r['max']:.4g} "
                           f"({sum(v is not None for v in r['per_flight'])})", r["fitter"])
                          for r in rows]
        w = [max(len(c[i]) for c in cells) for i in range(len(head))]
        lines = [f"fitted to {len(self.flights)} flight(s): {', '.join(self.flights)}"]
        lines += ["  ".join(c[i].ljust(w[i]) for i in range(len(head))).rstrip() for c in cells]
        lines += [f"not written (kept at the default): {k}: {why}"
                  for k, why in sorted(self.rejected.items())]
        return "\n".join(lines)


def _checked(name: str, got, sets, rejected: dict | None = None
             ) -> dict[str, tuple[float, str]]:
    """A fitter's result, each key a declared parameter (else ModelError) and each value finite
    and in its range: one that is not is left out, with why in `rejected` (given) or a
    ModelError (not given)."""
    if not isinstance(got, dict):
        raise ModelError(f"drone.calibration.{name}", f"fit returned {type(got).__name__}",
                         "return {'SET.param': (value, how)}")
    out = {}
    for key, item in got.items():
        where = f"drone.calibration.{name}: {key}"
        s, _, k = str(key).partition(".")
        if s not in sets or k not in sets[s].params:
            raise ModelError(where, "not a declared parameter",
                             f"use SET.param of the sets {', '.join(sets)}")
        value, how = item
        v = float(value)
        try:
            if not math.isfinite(v):
                raise ModelError(where, f"fitted {v}", "the fitter must skip what it cannot fit")
            sets[s].params[k].check(v, s)
        except ModelError as exc:
            if rejected is not None:
                rejected[key] = f"{name} fitted {exc.problem.removeprefix('fitted ')}"
                continue
            raise ModelError(where, f"fitted {exc.problem}", "check the fitter and its flights"
                             ) from None
        out[key] = (v, str(how))
    return out


def calibrate(flights: list, fit: dict[str, Callable] | None = None) -> Calibration:
    """Run the fitters (`fit`: name -> function; default every module's `fit`) on all the
    flights together, and on each alone for the spread. ModelError if two fitters claim one
    parameter or a key is not a declared parameter; a value that is not finite or outside its
    declared range is not kept (`Calibration.rejected` says why: the report and the TOML)."""
    from drone.paramset import flight_sets

    if not flights:
        raise LogError("flights", "no flights to calibrate on", "give one or more real logs")
    sets = flight_sets()
    fit = fitters() if fit is None else fit
    names = [getattr(f, "name", f"flight {i + 1}") for i, f in enumerate(flights)]
    cal = Calibration(names)
    for name, fn in fit.items():
        got = _checked(name, fn(list(flights)), sets, cal.rejected)
        for key in got:
            if key in cal.fitter:
                raise ModelError(key, f"fitted by both {cal.fitter[key]} and {name}",
                                 "keep one fitter per parameter")
            cal.fitter[key] = name
        cal.values.update(got)
        alone = []
        for f in flights:
            try:
                alone.append(_checked(name, fn([f]), sets, {}) if len(flights) > 1 else got)
            except DroneError:  # this flight alone cannot give it (e.g. no battery logged)
                alone.append({})
        for key in got:
            cal.per_flight[key] = [a[key][0] if key in a else None for a in alone]
    return cal


@dataclass
class LeaveOneOut:
    """For each flight: calibrated on the others, its twin flown with those parameters."""

    flights: list[str]
    params: list[Path]  # the TOML each twin flew
    twins: list  # drone.twin.TwinResult per flight

    def matrix(self) -> dict[str, list]:
        """statistic -> [row of drone.twin.compare per flight]."""
        from drone.twin import STATS

        return {name: [next(r for r in t.rows if r["statistic"] == name) for t in self.twins]
                for name, *_ in STATS}

    def others_median(self) -> dict[str, tuple[int, int]]:
        """statistic -> (flights whose real value is within 30 % of the median of the other
        flights' real values, flights with a value): what any prediction from the other
        flights alone could reach if the simulator were perfect, the real flights' own
        spread."""
        from drone.twin import WITHIN

        out = {}
        for name, rows in self.matrix().items():
            real = [r["real"] for r in rows]
            ok = n = 0
            for i, v in enumerate(real):
                others = [x for j, x in enumerate(real) if j != i and x is not None]
                if v is None or not others:
                    continue
                med = float(np.median(others))
                n += 1
                ok += bool(med == v or (v != 0.0 and abs(med / v - 1.0) <= WITHIN))
            out[name] = (ok, n)
        return out

    def table(self) -> str:
        """Per statistic: the ratio sim / real of each flight's twin (* outside 30 %), how
        many are within 30 %, and how many real flights are within 30 % of the other real
        flights' median (`others_median`)."""
        from drone.twin import STATS, WITHIN

        head = ["statistic"] + self.flights + [f"within {100 * WITHIN:.0f} %",
                                               "real vs others' median"]
        cells = [head]
        base = self.others_median()
        for (name, label, *_), rows in zip(STATS, self.matrix().values()):
            ratio = [("-" if r["within_30pct"] is None else "inf*") if r["ratio"] is None
                     else f"{r['ratio']:.2f}" + ("" if r["within_30pct"] else "*") for r in rows]
            known = [r for r in rows if r["within_30pct"] is not None]
            ok = sum(bool(r["within_30pct"]) for r in known)
            cells.append([label] + ratio + [f"{ok} of {len(known)}",
                                            "{} of {}".format(*base[name])])
        w = [max(len(c[i]) for c in cells) for i in range(len(head))]
        lines = ["leave-one-out: each flight's twin, calibrated on the other flights: "
                 "sim / real (* more than 30 % off)"]
        for c in cells:
            lines.append("  ".join([c[0].ljust(w[0])] + [x.rjust(w[i]) for i, x in
                                                         enumerate(c) if i]))
        return "\n".join(lines)

    def as_json(self) -> dict:
        return {"flights": self.flights, "params": [str(p) for p in self.params],
                "statistics": self.matrix(),
                "real_within_30pct_of_others_median": {
                    k: {"within": a, "of": b} for k, (a, b) in self.others_median().items()}}


def leave_one_out(paths, out_dir, *, fit: dict[str, Callable] | None = None,
                  controller: str = "rse", duration_s: float | None = None, seed: int = 0,
                  plot: bool = False) -> LeaveOneOut:
    """For each real flight of `paths`: calibrate on all the others, write that calibration
    (`out_dir`/loo_<name>.toml) and fly the flight's twin with it (`out_dir`/loo_<name>.mcap,
    and .png with plot=True). `duration_s`: twin only each log's first seconds."""
    from drone.outputs import output_dir
    from drone.twin import twin

    paths = [Path(p) for p in paths]
    if len(paths) < 2:
        raise LogError("flights", f"{len(paths)} flight(s): leave-one-out needs two or more",
                       "give the real flights to calibrate on")
    out = output_dir(out_dir, "out_dir")
    flights = load_flights(paths)
    tomls, twins = [], []
    for i, (path, flight) in enumerate(zip(paths, flights)):
        others = flights[:i] + flights[i + 1:]
        cal = calibrate(others, fit)
        out.mkdir(parents=True, exist_ok=True)
        toml = cal.write(out / f"loo_{flight.name}.toml")
        tomls.append(toml)
        twins.append(twin(path, out / f"loo_{flight.name}.mcap", controller=controller,
                          params=toml, seed=seed, duration_s=duration_s, plot=plot))
    return LeaveOneOut([f.name for f in flights], tomls, twins)
