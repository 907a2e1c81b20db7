"""The traced flight software as a drop-in for `FlightSoftware` in the flight loop.

    fsw = FirmwareFlightSoftware(FswConfig(...), impl="fixed" | "sil" | "pil")
    cmds = fsw.step(readings, setpoint, x_m, y_m)  # -> MotorCommands, like FlightSoftware

`fixed` runs the integer interpreter, `sil` the host library, `pil` the ARM926 image on the
emulator (`last_instructions` holds the count of the last step). With `verify=True` every step
is also run on the reference one level down (sil: the integer interpreter; pil: the host
library) and any difference in any output or state field raises `FirmwareError`. Read-outs the
flight loop logs (estimate, setpoint, control, internals, status, events, armed) come from the
graph's logged outputs, dequantized.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from drone.errors import FirmwareError
from drone.fsw.flight_software import NEAR_GROUND_PHASES, FlightSoftware, FswConfig
from drone.fsw.supervisor import TRIP_STATUSES
from drone.signals import ControlOutput, Estimate, ExitStatus, MotorCommands, SensorReadings, Setpoint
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
        self.graph = fsw_spec.trace_fsw(self._float)
        self.internal_fields = self._float.internal_fields
        self.controller = self._float.controller  # its config (gains) for the flight metadata
        self.reference = None
        if impl == "fixed":
            self.engine = IntInterpreter(self.graph)
        else:
            if build_dir is None:
                self._tmp = tempfile.TemporaryDirectory(prefix="drone-fw-")
                build_dir = self._tmp.name
            built = build_all(self.graph, Path(build_dir) / self.graph.hash(), arm=impl == "pil")
            from firmware_gen.sil import SilLibrary

            sil = SilLibrary(self.graph, built["library"])
            if impl == "sil":
                self.engine, self.reference = sil, IntInterpreter(self.graph) if verify else None
            else:
                from firmware_gen.pil import PilTarget

                self.engine = PilTarget(self.graph, built["arm"].elf)
                self.reference = sil if verify else None
        self._quant = IntInterpreter(self.graph)  # input quantization (the adapter's rule)
        self._lsb = {nm: self.graph.nodes[i].fmt.lsb for nm, i in self.graph.outputs}
        self.reset()

    def reset(self) -> None:
        self.engine.initialize()
        if self.reference is not None:
            self.reference.initialize()
        self.cycle = 0
        self.events: list[tuple[float, str]] = []
        self.outputs: dict[str, int] = {}
        self.last_instructions = 0
        self._prev = {"cal": False, "flown": False, "land": False, "code": 0}

    def step(self, readings: SensorReadings, setpoint: Setpoint, x_m: float, y_m: float
             ) -> MotorCommands:
        si = {f: getattr(readings, f) for f in fsw_spec.SENSOR_RANGES}
        si.update(alt_sp_m=setpoint.alt_m, roll_sp_rad=setpoint.roll_rad,
                  pitch_sp_rad=setpoint.pitch_rad, yaw_sp_rad=setpoint.yaw_rad,
                  armed=1.0 if setpoint.armed else 0.0,
                  takeoff=1.0 if setpoint.phase in NEAR_GROUND_PHASES else 0.0, x_m=x_m, y_m=y_m)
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
        self.outputs = out
        self.phase = setpoint.phase
        self._note_events(self.cycle * self.cfg.vehicle.dt_s, readings)
        self.cycle += 1
        return MotorCommands(*(int(out[m]) for m in fsw_spec.MOTORS))

    def value(self, name: str) -> float:
        """A logged output in SI units."""
        return self.outputs.get(name, 0) * self._lsb[name]

    @property
    def estimate(self) -> Estimate:
        v = self.value
        flags = ("calibrated", "vel_valid")
        return Estimate(**{f: (v(f"est_{f}") > 0.5 if f in flags else v(f"est_{f}"))
                           for f in fsw_spec.ESTIMATE})

    @property
    def setpoint(self) -> Setpoint:
        v = self.value
        return Setpoint(v("sp_alt_m"), v("sp_roll_rad"), v("sp_pitch_rad"), v("sp_yaw_rad"),
                        armed=v("sp_armed") > 0.5, phase=getattr(self, "phase", "idle"))

    @property
    def control(self) -> ControlOutput:
        return ControlOutput(*(self.value(f"u_{f}") for f in fsw_spec.CONTROL))

    @property
    def armed(self) -> bool:
        return self.value("sp_armed") > 0.5

    @property
    def status(self) -> ExitStatus | None:
        return TRIP_STATUSES[int(round(self.value("sup_code")))]

    def internals(self) -> tuple[float, ...]:
        return tuple(self.value(f"int_{f}") for f in self.internal_fields)

    def _note_events(self, t: float, r: SensorReadings) -> None:
        p = self._prev
        cal, flown = self.estimate.calibrated, self.armed or p["flown"]
        land, code = self.value("sup_land") > 0.5, int(round(self.value("sup_code")))
        if cal and not p["cal"]:
            self.events.append((t, "calibration done"))
        if flown and not p["flown"]:
            self.events.append((t, f"takeoff: battery {r.battery_pct:.0f} %"))
        if land and not p["land"]:
            self.events.append((t, f"battery {r.battery_pct:.0f} % in flight: landing"))
        if code and not p["code"]:
            self.events.append((t, f"motors cut: {TRIP_STATUSES[code].reason}"))
        self._prev = {"cal": cal, "flown": flown, "land": land, "code": code}
