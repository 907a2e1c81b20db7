"""The ARM926 build (ziglang), its symbol gate, PIL on unicorn's ARM926, `drone firmware`."""

from __future__ import annotations

import json
import random

import pytest

from drone.cli import main
from drone.errors import FirmwareError
from firmware_gen import build
from firmware_gen.emit_c import CEmitter
from firmware_gen.fsw_spec import default_fsw, trace_fsw
from firmware_gen.pil import PilTarget
from firmware_gen.sil import SilLibrary
from firmware_gen.stimulus import hover_states, random_case


@pytest.fixture(scope="module")
def fw(tmp_path_factory):
    out = tmp_path_factory.mktemp("arm")
    graph = trace_fsw(default_fsw())
    paths = CEmitter(graph).write(out)
    lib = build.build_host_library([paths["source"], paths["hook"]], out / "libfsw.so")
    arm = build.build_arm(graph.name, paths["source"], out)
    return graph, arm, SilLibrary(graph, lib)


def test_arm926_object_is_soft_float_arm_code_needing_no_runtime_helper(fw):
    from elftools.elf.elffile import ELFFile

    _, arm, _ = fw
    assert arm.undefined == ()
    with open(arm.obj, "rb") as f:
        elf = ELFFile(f)
        assert elf["e_machine"] == "EM_ARM"
        assert elf["e_flags"] & 0x400 == 0  # EF_ARM_ABI_FLOAT_HARD not set: soft-float ABI
    assert arm.text_bytes > 0 and "rs_fsw_step" in arm.stack_bytes


def test_symbol_gate_rejects_code_that_needs_a_divide_helper(tmp_path):
    src = tmp_path / "div.c"
    src.write_text("#include <stdint.h>\nint32_t div_step(int32_t a, int32_t b)"
                   "\n{\n    return a / b;\n}\n")
    with pytest.raises(FirmwareError, match="__aeabi_idiv"):
        build.build_arm("div", src, tmp_path)


def test_pil_is_bit_exact_with_sil_and_counts_every_steps_instructions(fw):
    graph, arm, sil = fw
    pil = PilTarget(graph, arm.elf)
    rng = random.Random(21)
    start = hover_states(graph, rng)
    counts = []
    for k in range(300):
        q, st = random_case(graph, rng, hover=k % 2 == 1, start=start if k % 3 else None)
        sil.state, pil.state = st, st
        assert pil.step(q) == sil.step(q), k
        assert pil.state == sil.state, k
        counts.append(pil.instructions)
    sil.initialize()
    pil.initialize()
    assert pil.state == sil.state
    for k in range(300):  # state carried on the target
        q, _ = random_case(graph, rng, hover=True, start=start)
        assert pil.step(q) == sil.step(q), k
    assert pil.state == sil.state
    assert min(counts) > 200 and len(set(counts)) > 10  # data-dependent paths are counted
    assert 0 < pil.stack_bytes < 4096


def test_firmware_command_emits_builds_and_reports_sizes(tmp_path, capsys):
    from drone.flight import FlightConfig
    from drone.flight_setup import fsw_config
    from drone.fsw.flight_software import FlightSoftware

    graph = trace_fsw(FlightSoftware(fsw_config(FlightConfig())))  # what `drone fly` flies
    assert main(["firmware", "--out", str(tmp_path / "fw"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("source", "header", "params", "hook"):
        assert (tmp_path / "fw" / s["files"][key].rsplit("/", 1)[-1]).is_file()
    assert s["text_bytes"] > 0 and s["state_bytes"] == 4 * len(graph.states) and s["stack_bytes"] > 0
    assert s["ir_hash"] == graph.hash()


def test_firmware_command_reports_a_bad_option_on_one_line_and_exits_2(tmp_path, capsys):
    assert main(["firmware", "--out", str(tmp_path / "fw"), "--controller", "bogus"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("drone: error: --controller") and "\n" not in err
