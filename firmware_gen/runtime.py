"""The traced flight software as a drop-in for `FlightSoftware` in the flight loop.

    fsw = FirmwareFlightSoftware(FswConfig(...), impl="fixed" | "sil" | "pil")
    cmds = fsw.step(readings, setpoint)  # -> MotorCommands, like FlightSoftware

`fixed` runs the integer interpreter, `sil` the host library, `pil` the ARM926 image on the
emulator (`last_instructions` holds the count of the last step). With `verify=True` every step
is also run on the reference one level down (sil: the integer interpreter; pil: the host
library) and any difference in any output or state field raises `FirmwareError`. Read-outs the
flight loop logs (estimate, setpoint, control, internals, status, events, armed) come from the
graph's logged outputs, dequantized (one list of scaled values per step).
Unverified `sil` is the fast path: the SI floats go to the C adapter `N_step_si` in one packed
array and the outputs come back as one tuple (`SilLibrary.step_si`); a step then costs less
than the float `FlightSoftware.step`. Without `build_dir` the C is built once per content in
the build cache (`firmware_gen.cache`).
"""

from __future__ import annotations

import dataclasses
from operator import attrgetter
from pathlib import Path

from drone.errors import FirmwareError
from drone.fsw.flight_software import NEAR_GROUND_PHASES, FlightSoftware, FswConfig
from drone.fsw.supervisor import TRIP_STATUSES
from drone.signals import (SETPOINT_EXTRAS, ControlOutput, Estimate, ExitStatus, MotorCommands,
                           SensorReadings, Setpoint, flag_events)
from firmware_gen import fsw_spec
from firmware_gen.intinterp import IntInterpreter
from firmware_gen.ir import Graph

IMPLS = ("fixed", "sil", "pil")


def build_all(graph: Graph, out_dir: Path, arm: bool = True) -> dict:
    """Emit the C and build the host library (and ARM926 image); returns their paths/facts."""
    from firmware_gen import build
    from firmware_gen.emit_c import CEmitter

    out_dir = Path(out_dir)
    paths = CEmitter(graph).write(out_dir)
    lib = build.build_host_library([paths["source"], paths["hook"]],
                                   out_dir / f"lib{graph.name}.so")
    res = {"paths": paths, "library": lib}
    if arm:
        res["arm"] = build.build_arm(graph.name, paths["source"], out_dir)
    return res


class FirmwareFlightSoftware:
    def __init__(self, config: FswConfig, impl: str = "fixed", build_dir: str | Path | None = None,
                 verify: bool = False) -> None:
        if impl not in IMPLS:
            raise FirmwareError("--controller-impl", f"unknown implementation {impl!r}",
                                f"choose one of float, {', '.join(IMPLS)}")
        self.cfg, self.impl, self.verify = config, impl, verify
        self._float = FlightSoftware(config)
        from firmware_gen.capture import UntraceableError

        try:
            self.graph = fsw_spec.trace_fsw(self._float)
        except UntraceableError as exc:
            from drone.fsw.controllers import controller_label

            raise FirmwareError(f"--controller-impl {impl}", f"the firmware needs a traceable "
                                f"controller; {controller_label(config.controller)} is not: "
                                f"{exc.where}: {exc.problem}",
                                f"{exc.fix}; or fly it with --controller-impl float") from None
        self.internal_fields = self._float.internal_fields
        self.controller = self._float.controller  # its config (gains) for the flight metadata
        self.reference = None
        if impl == "fixed":
            self.engine = IntInterpreter(self.graph)
        else:
            if build_dir is None:  # the build cache: compiled once per emitted C and toolchain
                from firmware_gen.cache import cached_build

                built = cached_build(self.graph, arm=impl == "pil")
            else:
                built = build_all(self.graph, Path(build_dir) / self.graph.hash(),
                                  arm=impl == "pil")
            from firmware_gen.sil import SilLibrary

            sil = SilLibrary(self.graph, built["library"])
            if impl == "sil":
                self.engine, self.reference = sil, IntInterpreter(self.graph) if verify else None
            else:
                from firmware_gen.pil import PilTarget

                self.engine = PilTarget(self.graph, built["arm"].elf)
                self.reference = sil if verify else None
        self._quant = IntInterpreter(self.graph)  # input quantization (the adapter's rule)
        g = self.graph
        self._lsb = {nm: g.nodes[i].fmt.lsb for nm, i in g.outputs}
        # the fast path (sil, not verified): SI floats straight into C, one tuple back
        self._fast = impl == "sil" and not verify and getattr(self.engine, "_step_si", None)
        names = [nm for nm, _ in g.inputs]
        sensors = [f for f in fsw_spec.SENSOR_RANGES if f in names]
        self._sensors = attrgetter(*sensors)
        self._order = [names.index(f) for f in sensors + [f for f in names if f not in sensors]]
        self._identity = self._order == list(range(len(names)))
        self._scale = [g.nodes[i].fmt.lsb for _, i in g.outputs]
        pos = {nm: k for k, (nm, _) in enumerate(g.outputs)}
        self._pos = pos
        self._est_idx = [pos[f"est_{f}"] for f in fsw_spec.ESTIMATE]
        self._est_flag = [f in ("calibrated", "vel_valid") for f in fsw_spec.ESTIMATE]
        fields = tuple(f.name for f in dataclasses.fields(Estimate))
        self._est_positional = fields[:len(fsw_spec.ESTIMATE)] == tuple(fsw_spec.ESTIMATE)
        self._sp_idx = [pos[f"sp_{f}"] for f in ("alt_m", "roll_rad", "pitch_rad", "yaw_rad")]
        self._sp_extra_idx = [pos[f"sp_{f}"] for f in SETPOINT_EXTRAS]
        self._extras = attrgetter(*SETPOINT_EXTRAS)
        self._u_idx = [pos[f"u_{f}"] for f in fsw_spec.CONTROL]
        self._int_idx = [pos[f"int_{f}"] for f in self.internal_fields]
        self._motor_idx = [pos[m] for m in fsw_spec.MOTORS]
        self.reset()

    def reset(self) -> None:
        self.engine.initialize()
        if self.reference is not None:
            self.reference.initialize()
        self.cycle = 0
        self.events: list[tuple[float, str]] = []
        self._raw: tuple[int, ...] = (0,) * len(self.graph.outputs)
        self._si = [0.0] * len(self.graph.outputs)
        self.last_instructions = 0
        self.phase = "idle"
        self._prev = (False, False, False, 0)

    @property
    def outputs(self) -> dict[str, int]:
        """The last step's integer outputs by name."""
        return dict(zip(self._pos, self._raw))

    def step(self, readings: SensorReadings, setpoint: Setpoint) -> MotorCommands:
        cmd = (setpoint.alt_m, setpoint.roll_rad, setpoint.pitch_rad, setpoint.yaw_rad,
               1.0 if setpoint.armed else 0.0,
               1.0 if setpoint.phase in NEAR_GROUND_PHASES else 0.0) + self._extras(setpoint)
        vals = self._sensors(readings) + cmd
        if not self._identity:
            vals = [vals[k] for k in self._order]
        if self._fast:
            raw = self.engine.step_si(vals)
        else:
            raw = self._step_checked(dict(zip((nm for nm, _ in self.graph.inputs), vals)))
        self._raw = raw
        self._si = si = [r * s for r, s in zip(raw, self._scale)]
        self.phase = setpoint.phase
        self._note_events(self.cycle * self.cfg.vehicle.dt_s, readings, si)
        self.cycle += 1
        m = self._motor_idx
        return MotorCommands(raw[m[0]], raw[m[1]], raw[m[2]], raw[m[3]])

    def _step_checked(self, si: dict[str, float]) -> tuple[int, ...]:
        """Quantize in Python, step the engine and (verify) its reference; compare them."""
        q = self._quant.quantize_inputs(si)
        out = self.engine.step(q)
        if self.reference is not None:
            ref = self.reference.step(q)
            if ref != out or self.reference.state != self.engine.state:
                diff = [k for k in out if out[k] != ref[k]]
                sd = [k for k, v in self.engine.state.items() if self.reference.state[k] != v]
                raise FirmwareError(f"{self.impl} step {self.cycle}",
                                    f"differs from its reference: outputs {diff}, states {sd}",
                                    "generator or toolchain bug: report the IR hash "
                                    f"{self.graph.hash()}")
        if self.impl == "pil":
            self.last_instructions = self.engine.instructions
        return tuple(out[nm] for nm in self._pos)

    def value(self, name: str) -> float:
        """A logged output in SI units."""
        return self._si[self._pos[name]]

    @property
    def estimate(self) -> Estimate:
        si = self._si
        vals = [si[k] > 0.5 if flag else si[k] for k, flag in zip(self._est_idx, self._est_flag)]
        if self._est_positional:
            return Estimate(*vals)
        return Estimate(**dict(zip(fsw_spec.ESTIMATE, vals)))

    @property
    def setpoint(self) -> Setpoint:
        si, k = self._si, self._sp_idx
        return Setpoint(si[k[0]], si[k[1]], si[k[2]], si[k[3]], armed=self.armed,
                        phase=self.phase,
                        **{f: si[i] for f, i in zip(SETPOINT_EXTRAS, self._sp_extra_idx)})

    @property
    def control(self) -> ControlOutput:
        si, k = self._si, self._u_idx
        return ControlOutput(si[k[0]], si[k[1]], si[k[2]], si[k[3]])

    @property
    def armed(self) -> bool:
        return self._si[self._pos["sp_armed"]] > 0.5

    @property
    def status(self) -> ExitStatus | None:
        return TRIP_STATUSES[int(round(self._si[self._pos["sup_code"]]))]

    def internals(self) -> tuple[float, ...]:
        si = self._si
        return tuple([si[k] for k in self._int_idx])

    def _note_events(self, t: float, r: SensorReadings, si: list[float]) -> None:
        pos = self._pos
        cal = si[pos["est_calibrated"]] > 0.5
        flown = si[pos["sp_armed"]] > 0.5 or self._prev[1]
        land, code = si[pos["sup_land"]] > 0.5, int(round(si[pos["sup_code"]]))
        if (cal, flown, land, code) == self._prev:
            return
        p_cal, p_flown, p_land, p_code = self._prev
        self.events.extend((t, ev) for ev in flag_events(
            (p_cal, p_flown, p_land, TRIP_STATUSES[p_code]),
            (cal, flown, land, TRIP_STATUSES[code]), r.battery_pct,
            self.cfg.supervisor.battery_flight_pct))
        self._prev = (cal, flown, land, code)
