"""Firmware you can flash: one configuration for `drone fly` and `drone firmware`, a constants
table the code reads, and RSE's custom-firmware interface (`librsedu.so`) generated."""

from __future__ import annotations

import json
import re

import pytest

from drone.cli import main
from firmware_gen.emit_c import CEmitter
from firmware_gen.fsw_spec import default_fsw, trace_fsw


def _code_only(text: str) -> str:
    return re.sub(r"/\*.*?\*/", "", text, flags=re.S)


# --- one configuration -------------------------------------------------------------------------

def test_drone_firmware_emits_the_configuration_drone_fly_flies(tmp_path, capsys):
    assert main(["firmware", "--out", str(tmp_path / "fw"), "--no-arm", "--pil-steps", "0",
                 "--json"]) == 0
    fw = json.loads(capsys.readouterr().out)
    assert main(["fly", "--controller-impl", "sil", "--no-log", "--json", "--duration", "0"]) == 0
    fly = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert fly["ir_hash"] == fw["ir_hash"]
    # not the repository's demo configuration (thrust table of the demo, sonar offset 0)
    assert fw["ir_hash"] != trace_fsw(default_fsw()).hash()


def test_every_emitted_constant_macro_is_used_by_the_code():
    em = CEmitter(trace_fsw(default_fsw()))
    files = em.files()
    code = _code_only("".join(text for kind, (_, text) in files.items() if kind != "params"))
    params = files["params"][1]
    macros = [m for m in re.findall(r"#define (\w+)", params) if not m.endswith("_PARAMS_H")]
    assert len(macros) > 50
    unused = [m for m in macros if not re.search(rf"\b{m}\b", code)]
    assert unused == []
