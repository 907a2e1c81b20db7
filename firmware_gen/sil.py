"""SIL: the generated C as a host shared library, called through ctypes.

`SilLibrary(graph, path)` mirrors the emitted structs (field order = graph order) and exposes
`initialize()`, `step(inputs_q) -> outputs` on integers, `state` as a dict and `hook(in_si)` for
the float adapter, so every step can be compared field by field with `IntInterpreter`.
`step_si(values)` is the flight loop's fast path: SI floats in graph input order are packed
into one C double array, quantized in C (`N_step_si`, the adapter's rule) and the integer
outputs come back as one tuple in graph output order — no dicts, no per-field ctypes access.
"""

from __future__ import annotations

import ctypes
import struct
from pathlib import Path

from drone.errors import FirmwareError
from firmware_gen.emit_c import c_ident, motor_outputs
from firmware_gen.ir import Graph


def struct_types(graph: Graph) -> tuple[type, type, type]:
    """ctypes Structures for <name>_inputs, <name>_outputs, <name>_state."""
    def make(tag: str, fields: list[tuple[str, type]]) -> type:
        return type(f"{graph.name}_{tag}", (ctypes.Structure,), {"_fields_": fields})

    ins = make("inputs", [(c_ident(n), ctypes.c_int32) for n, _ in graph.inputs])
    outs = make("outputs", [(c_ident(n), ctypes.c_int16 if graph.nodes[i].fmt.word == 16
                             else ctypes.c_int32) for n, i in graph.outputs])
    st = [(c_ident(s.name), ctypes.c_int32) for s in graph.states] or [("unused", ctypes.c_int32)]
    return ins, outs, make("state", st)


class SilLibrary:
    def __init__(self, graph: Graph, path: Path) -> None:
        self.graph = graph
        from firmware_gen.cache import load_library

        self.lib = load_library(Path(path))
        self.Inputs, self.Outputs, self.State = struct_types(graph)
        n = graph.name
        self._init = getattr(self.lib, f"{n}_initialize")
        self._step = getattr(self.lib, f"{n}_step")
        self._init.argtypes = [ctypes.POINTER(self.State)]
        self._step.argtypes = [ctypes.POINTER(self.Inputs), ctypes.POINTER(self.Outputs),
                               ctypes.POINTER(self.State)]
        self._hook = getattr(self.lib, f"{n}_hook", None)
        if self._hook is not None:
            nin, nout = len(graph.inputs), len(motor_outputs(graph))
            self._hook.argtypes = [ctypes.POINTER(ctypes.c_float * nin),
                                   ctypes.POINTER(ctypes.c_int16 * nout), ctypes.POINTER(self.State)]
        self._in, self._out, self._st = self.Inputs(), self.Outputs(), self.State()
        self._step_si = getattr(self.lib, f"{n}_step_si", None)
        if self._step_si is not None:  # raw addresses: the cheapest ctypes call
            self._step_si.argtypes = [ctypes.c_void_p] * 3
            self._step_si.restype = None
            nin = len(graph.inputs)
            self._si = (ctypes.c_double * nin)()
            self._si_pack = struct.Struct(f"@{nin}d").pack_into
            self._out_unpack = struct.Struct("@" + "".join(
                "h" if graph.nodes[i].fmt.word == 16 else "i" for _, i in graph.outputs)
            ).unpack_from
            if struct.calcsize("@" + "".join("h" if graph.nodes[i].fmt.word == 16 else "i"
                                             for _, i in graph.outputs)) != ctypes.sizeof(
                                                 self.Outputs):
                raise FirmwareError(str(path), "output struct layout differs from ctypes'",
                                    "generator bug: report the IR hash")
            self._args = (ctypes.addressof(self._si), ctypes.addressof(self._out),
                          ctypes.addressof(self._st))
        self._in_names = [(c_ident(nm), nm) for nm, _ in graph.inputs]
        self._out_names = [(c_ident(nm), nm) for nm, _ in graph.outputs]
        self._st_names = [(c_ident(s.name), s.name) for s in graph.states]
        self.initialize()

    def initialize(self) -> None:
        self._init(ctypes.byref(self._st))

    def step(self, inputs_q: dict[str, int]) -> dict[str, int]:
        for cn, nm in self._in_names:
            setattr(self._in, cn, inputs_q[nm])
        self._step(ctypes.byref(self._in), ctypes.byref(self._out), ctypes.byref(self._st))
        return {nm: getattr(self._out, cn) for cn, nm in self._out_names}

    def step_si(self, values) -> tuple[int, ...]:
        """One step on SI floats (graph input order), quantized in C; integer outputs in graph
        output order."""
        self._si_pack(self._si, 0, *values)
        self._step_si(*self._args)
        return self._out_unpack(self._out)

    @property
    def state(self) -> dict[str, int]:
        return {nm: getattr(self._st, cn) for cn, nm in self._st_names}

    @state.setter
    def state(self, values: dict[str, int]) -> None:
        for cn, nm in self._st_names:
            setattr(self._st, cn, values[nm])

    def hook(self, in_si: list[float]) -> list[int]:
        """The float adapter: SI readings in graph input order -> int16 commands."""
        arr = (ctypes.c_float * len(in_si))(*in_si)
        cmd = (ctypes.c_int16 * len(motor_outputs(self.graph)))()
        self._hook(ctypes.byref(arr), ctypes.byref(cmd), ctypes.byref(self._st))
        return list(cmd)
