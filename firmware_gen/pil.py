"""PIL: the ARM926 image executed on unicorn's ARM926 CPU model, one call per step.

The linked image (`build.build_arm`, text at TEXT_BASE, data at RAM_BASE) is loaded segment by
segment. Each step writes the input struct and calls `<name>_step(in, out, state)` with the
AAPCS registers, the return address pointing at a stop address; the state struct lives in
emulated RAM between calls. A block hook counts executed instructions (ARM mode: 4 bytes
each); the stack is pre-filled with a pattern so its high-water mark can be measured.
Struct layouts match the host's (int32/int16 fields only), so the SIL ctypes types are reused.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

from drone.errors import FirmwareError
from firmware_gen.build import RAM_BASE, TEXT_BASE
from firmware_gen.emit_c import c_ident
from firmware_gen.ir import Graph
from firmware_gen.sil import struct_types

TEXT_SIZE = 0x00040000
RAM_SIZE = 0x00040000
IO_BASE = RAM_BASE + 0x20000  # inputs, outputs, state structs
STACK_TOP = RAM_BASE + RAM_SIZE - 0x10
STACK_FILL = 0x4000  # bytes below STACK_TOP pre-filled to measure stack use
STOP_ADDR = TEXT_BASE + TEXT_SIZE - 0x100  # return address: emulation stops there
PATTERN = b"\xa5"


class PilTarget:
    def __init__(self, graph: Graph, elf_path: Path) -> None:
        from drone.extras import require

        require("unicorn", "--controller-impl pil", "the ARM926 emulator", FirmwareError)
        require("elftools", "--controller-impl pil", "reading the ARM image", FirmwareError)
        from elftools.elf.elffile import ELFFile
        from unicorn import UC_ARCH_ARM, UC_HOOK_BLOCK, UC_MODE_ARM, Uc, arm_const

        self.graph = graph
        self.arm = arm_const
        self.uc = uc = Uc(UC_ARCH_ARM, UC_MODE_ARM)
        uc.ctl_set_cpu_model(arm_const.UC_CPU_ARM_926)
        uc.mem_map(TEXT_BASE, TEXT_SIZE)
        uc.mem_map(RAM_BASE, RAM_SIZE)
        self.symbols: dict[str, int] = {}
        with open(elf_path, "rb") as f:
            elf = ELFFile(f)
            for seg in elf.iter_segments():
                if seg["p_type"] == "PT_LOAD" and seg["p_memsz"]:
                    data = seg.data() + b"\0" * (seg["p_memsz"] - seg["p_filesz"])
                    uc.mem_write(seg["p_paddr"], data)
            for sym in elf.get_section_by_name(".symtab").iter_symbols():
                if sym["st_info"]["type"] == "STT_FUNC":
                    self.symbols[sym.name] = sym["st_value"]
        for fn in (f"{graph.name}_step", f"{graph.name}_initialize"):
            if fn not in self.symbols:
                raise FirmwareError(str(elf_path), f"symbol {fn} missing", "rebuild the firmware")
        uc.mem_write(STOP_ADDR, b"\xfe\xff\xff\xea")  # b . (never executed: emulation stops)
        self.Inputs, self.Outputs, self.State = struct_types(graph)
        self.in_addr = IO_BASE
        self.out_addr = IO_BASE + 0x1000
        self.state_addr = IO_BASE + 0x2000
        self._in_names = [(c_ident(nm), nm) for nm, _ in graph.inputs]
        self._out_names = [(c_ident(nm), nm) for nm, _ in graph.outputs]
        self._st_names = [(c_ident(s.name), s.name) for s in graph.states]
        self.instructions = 0  # of the last call
        self.max_instructions = 0
        self.stack_bytes = 0  # high-water mark over all calls
        uc.hook_add(UC_HOOK_BLOCK, self._count)
        uc.mem_write(STACK_TOP - STACK_FILL, PATTERN * STACK_FILL)
        self.initialize()

    def _count(self, uc, address, size, user_data) -> None:
        self.instructions += size // 4

    def _call(self, fn: str, *args: int) -> int:
        a = self.arm
        uc = self.uc
        for reg, val in zip((a.UC_ARM_REG_R0, a.UC_ARM_REG_R1, a.UC_ARM_REG_R2), args):
            uc.reg_write(reg, val)
        uc.reg_write(a.UC_ARM_REG_SP, STACK_TOP)
        uc.reg_write(a.UC_ARM_REG_LR, STOP_ADDR)
        self.instructions = 0
        uc.emu_start(self.symbols[fn], STOP_ADDR)
        low = bytes(uc.mem_read(STACK_TOP - STACK_FILL, STACK_FILL))
        used = STACK_FILL - (len(low) - len(low.lstrip(PATTERN)))
        self.stack_bytes = max(self.stack_bytes, used)
        return self.instructions

    def initialize(self) -> None:
        self._call(f"{self.graph.name}_initialize", self.state_addr)

    def step(self, inputs_q: dict[str, int]) -> dict[str, int]:
        ins = self.Inputs(**{cn: inputs_q[nm] for cn, nm in self._in_names})
        self.uc.mem_write(self.in_addr, bytes(ins))
        n = self._call(f"{self.graph.name}_step", self.in_addr, self.out_addr, self.state_addr)
        self.max_instructions = max(self.max_instructions, n)
        out = self.Outputs.from_buffer_copy(
            bytes(self.uc.mem_read(self.out_addr, ctypes.sizeof(self.Outputs))))
        return {nm: getattr(out, cn) for cn, nm in self._out_names}

    @property
    def state(self) -> dict[str, int]:
        st = self.State.from_buffer_copy(
            bytes(self.uc.mem_read(self.state_addr, ctypes.sizeof(self.State))))
        return {nm: getattr(st, cn) for cn, nm in self._st_names}

    @state.setter
    def state(self, values: dict[str, int]) -> None:
        st = self.State(**{cn: values[nm] for cn, nm in self._st_names})
        self.uc.mem_write(self.state_addr, bytes(st))
