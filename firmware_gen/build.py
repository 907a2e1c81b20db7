"""Builds of the emitted C: strict host shared library, ASan+UBSan replay driver, ARM926 object.

Toolchains: the host C compiler (`cc`, else zig's clang) and PyPI's `ziglang` for the ARM926EJ-S
(`zig cc -target arm-freestanding-eabi -mcpu=arm926ej_s`: ARMv5TE, no FPU, no divide) and its
`ld.lld` for the PIL image. Gates: warnings are errors; the ARM object may reference no undefined
symbol at all (so no `__aeabi_` float/divide/64-bit-divide helper, no allocator, no libc).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from drone.errors import FirmwareError

WARNINGS = ["-std=c99", "-Wall", "-Wextra", "-Wconversion", "-Wsign-conversion", "-Wshadow",
            "-Wpedantic", "-Werror"]
ARM_FLAGS = ["-target", "arm-freestanding-eabi", "-mcpu=arm926ej_s", "-marm", "-mfloat-abi=soft",
             "-Os", "-ffreestanding", "-fno-builtin", "-fno-common", "-ffunction-sections",
             "-fdata-sections", "-fno-unwind-tables",
             "-fno-asynchronous-unwind-tables", "-fno-exceptions"]
# (-Os is zig's ReleaseSmall; clang's own -Oz would save 0.5 % more but calls __aeabi_llsr;
#  LLVM's -pre-RA-sched=linearize saves 1.5 % .text for 10 % more stack)
FORBIDDEN_PREFIXES = ("__aeabi_", "__div", "__udiv", "__mod", "__umod", "malloc", "free",
                      "calloc", "realloc", "memcpy", "memset", "abort")
TEXT_BASE = 0x00010000  # PIL image layout
RAM_BASE = 0x00100000

LINKER_SCRIPT = f"""ENTRY(0)
SECTIONS
{{
  . = {TEXT_BASE:#x};
  .text : {{ *(.text .text.*) }}
  .rodata : {{ *(.rodata .rodata.*) }}
  . = {RAM_BASE:#x};
  .data : {{ *(.data .data.*) }}
  .bss : {{ *(.bss .bss.* COMMON) }}
  /DISCARD/ : {{ *(.ARM.exidx*) *(.comment) }}
}}
"""


def zig() -> list[str]:
    from drone.extras import require

    require("ziglang", "firmware build", "the ARM926 cross-compiler (zig cc)", FirmwareError)
    return [sys.executable, "-m", "ziglang"]


def host_cc() -> list[str]:
    for cc in ("cc", "gcc", "clang"):
        if shutil.which(cc):
            return [cc]
    try:
        import ziglang  # noqa: F401
    except ImportError:
        raise FirmwareError("C compiler", "no cc, gcc or clang on PATH, and no ziglang",
                            "install one (e.g. apt-get install gcc), or the 'firmware' extra "
                            "for zig cc: pip install 'drone[firmware]'") from None
    return zig() + ["cc"]


def run(cmd: list[str], what: str, cwd: Path | None = None, env: dict | None = None) -> str:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True,
                          env=None if env is None else {**os.environ, **env})
    if proc.returncode != 0:
        raise FirmwareError(what, f"build failed: {' '.join(map(str, cmd))}\n"
                            f"{proc.stdout}{proc.stderr}", "see the compiler message above")
    return proc.stdout + proc.stderr


def build_host_library(src: list[Path], out: Path) -> Path:
    """Strict-warning shared library (SIL)."""
    run(host_cc() + WARNINGS + ["-O2", "-fPIC", "-shared", *map(str, src), "-o", str(out)],
        "host library")
    return out


REPLAY_MAIN = """/* Test driver: reads int32 input records from stdin, prints outputs and state per step. */
#include <stdio.h>
#include "{N}.h"
int main(void)
{{
    {N}_inputs in;
    {N}_outputs out;
    {N}_state s;
    {N}_initialize(&s);
    while (fread(&in, sizeof in, 1, stdin) == 1) {{
        size_t k;
        const int32_t *st = (const int32_t *)(const void *)&s;
        {N}_step(&in, &out, &s);
        {out_print}
        for (k = 0; k < sizeof s / sizeof(int32_t); k++) printf(" %ld", (long)st[k]);
        printf("\\n");
    }}
    return 0;
}}
"""


def build_sanitized_replay(name: str, src: Path, out_dir: Path, outputs: list[str]) -> Path:
    """ASan+UBSan executable reading recorded integer inputs (the sanitizer gate)."""
    prints = " ".join(f'printf("%ld ", (long)out.{o});' for o in outputs)
    main = out_dir / f"{name}_replay.c"
    main.write_text(REPLAY_MAIN.format(N=name, out_print=prints))
    exe = out_dir / f"{name}_replay_asan"
    run(host_cc() + WARNINGS + ["-O1", "-g", "-fsanitize=address,undefined",
                                "-fno-sanitize-recover=all", "-fno-omit-frame-pointer",
                                str(src), str(main), "-o", str(exe)], "sanitizer build")
    return exe


@dataclass(frozen=True)
class ArmBuild:
    obj: Path  # relocatable object of <name>.c
    elf: Path  # linked image for PIL
    text_bytes: int  # .text of the object (all functions)
    rodata_bytes: int  # constant tables
    stack_bytes: dict[str, int]  # per function, from -fstack-usage
    undefined: tuple[str, ...]  # undefined symbols of the object (must be empty)
    step_stack_bytes: int = 0  # the step's frame plus its deepest helper chain


def build_arm(name: str, src: Path, out_dir: Path) -> ArmBuild:
    obj = out_dir / f"{name}_arm926.o"
    su = out_dir / f"{name}_arm926.su"  # -fstack-usage, spelled out so zig writes it here
    su.unlink(missing_ok=True)
    # zig's compile cache would skip clang on a repeated build, and clang is what writes the
    # stack-usage file: a private, throw-away cache makes every build a real compile (~0.4 s)
    with tempfile.TemporaryDirectory(prefix="drone-zig-") as cache:
        run(zig() + ["cc", *ARM_FLAGS, *WARNINGS, "-Xclang", "-stack-usage-file", "-Xclang",
                     str(su), "-c", str(src), "-o", str(obj)], "ARM926 build", cwd=out_dir,
            env={"ZIG_LOCAL_CACHE_DIR": cache, "ZIG_GLOBAL_CACHE_DIR": cache})
    script = out_dir / "pil.ld"
    script.write_text(LINKER_SCRIPT)
    elf = out_dir / f"{name}_arm926.elf"
    run(zig() + ["ld.lld", "-T", str(script), "--gc-sections", f"--undefined={name}_step",
                 f"--undefined={name}_initialize", "-o", str(elf), str(obj)], "ARM926 link")
    return load_arm(name, out_dir)


def load_arm(name: str, out_dir: Path) -> ArmBuild:
    """The facts of an ARM926 build in out_dir (just built, or from the build cache); raises
    if the object references any undefined symbol."""
    obj, elf = out_dir / f"{name}_arm926.o", out_dir / f"{name}_arm926.elf"
    text, rodata, undefined = elf_summary(obj)
    bad = [s for s in undefined if s.startswith(FORBIDDEN_PREFIXES)]
    if undefined:
        raise FirmwareError(str(obj), f"references undefined symbols {undefined}"
                            + (f" (forbidden: {bad})" if bad else ""),
                            "the step must need no runtime helper: no float, division or libc")
    frames = stack_usage(out_dir / f"{name}_arm926.su")
    src = out_dir / f"{name}.c"
    chain = chain_stack(src.read_text(), frames, f"{name}_step") if src.is_file() else 0
    return ArmBuild(obj, elf, text, rodata, frames, tuple(undefined), chain)


def elf_summary(obj: Path) -> tuple[int, int, list[str]]:
    """(.text bytes, .rodata bytes, undefined symbol names) of an ELF object."""
    from drone.extras import require

    require("elftools", "firmware build", "reading the ELF sizes", FirmwareError)
    from elftools.elf.elffile import ELFFile

    with open(obj, "rb") as f:
        elf = ELFFile(f)
        text = sum(s["sh_size"] for s in elf.iter_sections() if s.name.startswith(".text"))
        rodata = sum(s["sh_size"] for s in elf.iter_sections() if s.name.startswith(".rodata"))
        symtab = elf.get_section_by_name(".symtab")
        undefined = sorted({s.name for s in symtab.iter_symbols()
                            if s["st_shndx"] == "SHN_UNDEF" and s.name})
    return text, rodata, undefined


def chain_stack(src_text: str, frames: dict[str, int], root: str) -> int:
    """Worst stack of `root` with everything it calls: its -fstack-usage frame plus the deepest
    chain of the functions it calls (read off the C source; nothing recurses)."""
    calls: dict[str, set[str]] = {}
    for m in re.finditer(r"^(?:static\s+(?:FX_NOINLINE\s+)?)?\w+\s+(\w+)\(([^)]*)\)\s*\n\{(.*?)^\}",
                         src_text, flags=re.M | re.S):
        calls[m.group(1)] = {c for c in re.findall(r"\b(\w+)\(", m.group(3)) if c in frames}

    def depth(fn: str, seen: frozenset = frozenset()) -> int:
        inner = [depth(c, seen | {fn}) for c in calls.get(fn, ()) if c not in seen]
        return frames.get(fn, 0) + max(inner, default=0)
    return depth(root)


def stack_usage(su: Path) -> dict[str, int]:
    """Function -> stack bytes from a -fstack-usage file ("file:line:function<TAB>bytes<TAB>kind")."""
    out: dict[str, int] = {}
    if su.is_file():
        for line in su.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) >= 2 and parts[1].strip().isdigit():
                out[parts[0].rsplit(":", 1)[-1]] = int(parts[1])
    return out
