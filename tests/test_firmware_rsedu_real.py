"""librsedu.so on real sensor streams and its budgets as a whole: RSE's 7 real flights through
the host library (every cycle) and the emulated ARM926 library (PIL, every cycle too),
motor commands bit-exact with the fixed-point model; the static instruction and stack bound of
RSEDU_control never exceeded by the emulator; no soft-float on the path."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from firmware_gen import rsedu
from firmware_gen.rsedu_replay import (RseduHost, RseduModel, RseduPil, f32,
                                       real_flight_cycles)

FLIGHTS = Path(__file__).resolve().parents[2] / "shared" / "data" / "rolling_spider" / "flights"
MATS = sorted(FLIGHTS.glob("*.mat")) if FLIGHTS.is_dir() else []
HOVER_S = 40.0  # the library flies a 40 s hover: every flight (at most 38 s) is hovering while it lasts
needs_flights = pytest.mark.skipif(not MATS, reason=f"the real flights are not at {FLIGHTS}")



@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    from drone.flight import FlightConfig
    from drone.flight_setup import fsw_config
    from drone.fsw.flight_software import FlightSoftware
    from drone.missions import make_mission
    from firmware_gen.cache import cached_build
    from firmware_gen.fsw_spec import trace_fsw
    from firmware_gen.intinterp import IntInterpreter
    from firmware_gen.sil import SilLibrary

    out = tmp_path_factory.mktemp("rsedu_real")
    cfg = fsw_config(FlightConfig())
    graph = trace_fsw(FlightSoftware(cfg))
    mission = make_mission("hover", HOVER_S)
    built = rsedu.build(graph, mission, cfg.vehicle.dt_s, out)
    sil = SilLibrary(graph, cached_build(graph, root=out / "cache")["library"])
    return graph, cfg, mission, built, sil, IntInterpreter(graph)


def _model(lib):
    graph, cfg, mission, built, sil, ii = lib
    sil.initialize()
    return RseduModel(graph, mission, cfg.vehicle.dt_s, sil.step, ii.quantize_inputs)


def test_the_integer_ramp_is_the_missions_cosine_ramp(lib):
    graph, cfg, mission, *_ = lib
    m = rsedu.on_board_mission(graph, mission, cfg.vehicle.dt_s)
    assert m.ramps  # take-off and landing
    frac = {nm: graph.nodes[i].fmt.frac for nm, i in graph.inputs}
    for r in m.ramps:
        for k in range(m.k0[r.seg], m.k0[r.seg + 1]):
            want = mission.setpoint(k * cfg.vehicle.dt_s).alt_m
            assert abs(rsedu.smooth_q(k, r) * 2.0 ** -frac[r.name] - want) < 1e-6, k


def test_a_float_reading_is_converted_by_its_bits_like_the_hooks_rule(lib, tmp_path):
    """rsedu_q (integer operations on the float's bits) against the project's quantization,
    saturated to the input's range, for every conversion RSEDU_control makes (HAL floats, flow
    x 20), on float32 edge cases near each format's grid and random bits."""
    import random
    import struct
    import subprocess

    from firmware_gen import build
    from firmware_gen.fixed import quantize

    graph, built = lib[0], lib[3]
    drv = tmp_path / "q.c"
    drv.write_text('#include "rsedu.c"\n#include <stdio.h>\nint main(void)\n{\n'
                   '    unsigned b, j;\n'
                   '    while (scanf("%u %u", &b, &j) == 2) printf("%d\\n", rsedu_q(b, j));\n'
                   '    return 0;\n}\n')
    exe = tmp_path / "q"
    p = built["paths"]
    build.run(build.host_cc() + ["-std=gnu11", "-O1", "-fsanitize=undefined",
                                 "-fno-sanitize-recover=all", "-I", str(p["rsedu"].parent),
                                 str(drv), str(p["source"]), "-o", str(exe)], "rsedu_q driver")
    conv = rsedu.conversions(graph)
    assert [c.name for c in conv][-2:] == ["flow_vx_m_s", "flow_vy_m_s"] and conv[-1].mult == 20
    rng = random.Random(1)
    cases = []
    for _ in range(6000):
        j = rng.randrange(len(conv))
        c = conv[j]
        if rng.random() < 0.5:  # near the format's integer grid (ties, carries) and its range
            e = 150 - c.frac - rng.randint(-3, 24)
            b = (rng.getrandbits(1) << 31) | (min(max(e, 0), 254) << 23) | rng.getrandbits(23)
        else:
            b = rng.getrandbits(32)
        if (b >> 23) & 0xFF != 0xFF:  # finite (the caller holds the others)
            cases.append((b, j))
    proc = subprocess.run([str(exe)], input="".join(f"{b} {j}\n" for b, j in cases),
                          capture_output=True, text=True, check=True)
    got = list(map(int, proc.stdout.split()))
    assert len(got) == len(cases) > 5000
    for (b, j), g in zip(cases, got):
        c = conv[j]
        x = struct.unpack("<f", struct.pack("<I", b))[0] * c.mult
        want = min(max(quantize(max(min(x, 1e12), -1e12), c.frac), c.lo), c.hi)
        assert g == want, (hex(b), c)


@needs_flights
@pytest.mark.parametrize("mat", MATS, ids=[p.stem for p in MATS])
def test_real_flight_on_the_host_library_is_the_fixed_point_model_bit_for_bit(lib, mat):
    from drone.log.rse_import import load

    host, model = RseduHost(lib[3]["host"]), _model(lib)
    spinning = 0
    for k, (r, flow) in enumerate(real_flight_cycles(load(mat))):
        got, want = host.cycle(r, flow), model.cycle(r, flow)
        assert got == want, k
        spinning += any(got[1])
    assert spinning > 0


@needs_flights
@pytest.mark.parametrize("mat", MATS, ids=[p.stem for p in MATS])
def test_real_flight_on_the_emulated_arm_library_is_the_host_bit_for_bit(lib, mat):
    from drone.log.rse_import import load

    from firmware_gen.armstatic import Analyzer, load_image

    graph, cfg, mission, built, *_ = lib
    host, pil = RseduHost(built["host"]), RseduPil(built["arm"])
    for k, (r, flow) in enumerate(real_flight_cycles(load(mat))):
        assert pil.cycle(r, flow) == host.cycle(r, flow), k
    bound = Analyzer(load_image(built["arm_symbols"]),
                     rsedu.loop_trips(graph, mission, cfg.vehicle.dt_s)).bound("RSEDU_control")
    assert 0 < pil.max_instructions <= bound.instructions
    assert 0 < pil.stack_bytes <= bound.stack_bytes


def test_the_static_bound_holds_for_any_bytes_the_hal_can_hold(lib):
    """Random HAL bytes and flow frames (NaN, inf, huge, subnormal) through the emulated
    library: never more instructions or stack than the static bound."""
    import random
    import struct

    from firmware_gen.armstatic import Analyzer, load_image

    graph, cfg, mission, built, *_ = lib
    pil = RseduPil(built["arm"])
    rng = random.Random(7)
    specials = [float("nan"), float("inf"), -float("inf"), 3.4e38, -3.4e38, 1e-45, 0.0]
    for k in range(1200):
        r = {f: rng.choice(specials + [rng.uniform(-1e5, 1e5)]) for f in
             ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "sonar_m", "pressure_pa",
              "battery_v")}
        r = {f: (f32(v) if math.isfinite(v) and abs(v) < 3e38 else v) for f, v in r.items()}
        r["battery_pct"] = rng.getrandbits(32)
        flow = tuple(rng.choice(specials + [rng.uniform(-1, 1)]) for _ in range(3)) \
            if rng.random() < 0.4 else None
        if k == 400:
            pil._call("rsedu_reset")  # and again through the take-off ramp
        pil.cycle(r, flow)
    bound = Analyzer(load_image(built["arm_symbols"]),
                     rsedu.loop_trips(graph, mission, cfg.vehicle.dt_s)).bound("RSEDU_control")
    assert 0 < pil.max_instructions <= bound.instructions
    assert pil.stack_bytes <= bound.stack_bytes


def test_no_soft_float_on_the_rsedu_control_path(lib):
    from firmware_gen.armstatic import Analyzer, load_image

    graph, cfg, mission, built, *_ = lib
    img = load_image(built["arm_symbols"])
    b = Analyzer(img, rsedu.loop_trips(graph, mission, cfg.vehicle.dt_s)).bound("RSEDU_control")
    assert f"{graph.name}_step_ranged" in b.calls
    assert not [c for c in b.calls if c.startswith(("__aeabi_f", "__aeabi_d", "__aeabi_"))]
    assert not [n for n in img.functions if n.startswith(("__aeabi_f", "__aeabi_d"))]
    for obj in built["arm_objects"]:
        from firmware_gen.build import elf_summary
        undefined = elf_summary(obj)[2]
        assert not [s for s in undefined if s.startswith(("__aeabi_f", "__aeabi_d"))], obj


def test_the_int32_step_is_sanitizer_clean_for_random_int32_inputs(lib, tmp_path):
    """rs_fsw_step saturates its inputs: any int32 record, ASan+UBSan clean (before the
    saturation, acc_z + g of the calibration sum overflowed)."""
    import random
    import subprocess
    import struct

    from firmware_gen import build
    from firmware_gen.emit_c import c_ident

    graph, *_ = lib
    p = lib[3]["paths"]
    exe = build.build_sanitized_replay(graph.name, p["source"], p["source"].parent,
                                       [c_ident(c) for c, _ in graph.outputs])
    rng = random.Random(11)
    n_in = len(graph.inputs)
    for run in range(10):
        recs = b"".join(struct.pack(f"<{n_in}i", *(rng.randint(-2**31, 2**31 - 1)
                                                   for _ in range(n_in))) for _ in range(200))
        proc = subprocess.run([str(exe)], input=recs, capture_output=True, timeout=60)
        assert proc.returncode == 0, proc.stderr.decode()[-1500:]
        assert len(proc.stdout.decode().splitlines()) == 200
