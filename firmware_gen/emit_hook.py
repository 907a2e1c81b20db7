"""The custom-firmware adapter: the only generated C with float.

`N_hook(in_si, cmd, state)` is what the drone's custom-firmware hook calls at 200 Hz: float SI
sensor readings in (order: N_IN_* in N.h), four int16 motor commands out. Each reading is
converted once, exactly like `IntInterpreter.quantize_inputs`: floor(x * 2^frac + 0.5) in
double, saturated to the declared range, non-finite readings read as 0.
`N_step_si(in_si, out, state)` is the same conversion from doubles (Python's floats: the SIL
flight loop's fast path) with every output, so the host does no per-input work in Python.
`N_step_si_f64(in_si, out_si, state)` and `N_init_si_f64(state)` are the same step behind the
calling convention of the double-precision flight software (`emit_f64`: `void (*)(const double
*, double *, void *)`), so a C flight loop calls either through one function pointer: every
output dequantized to SI (raw * 2^-frac, exact), the motor commands as their integer values.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from firmware_gen import fixed
from firmware_gen.emit_c import c_ident, motor_outputs

if TYPE_CHECKING:
    from firmware_gen.emit_c import CEmitter


def hook_source(em: CEmitter) -> str:
    """N_hook.c: the 200 Hz adapter, float SI readings in, int16 motor commands out."""
    N, U, g = em.N, em.U, em.g
    out = [em.banner(), f'#include "{N}_hook.h"', "",
           "/* SI float -> fixed: floor(x * 2^frac + 0.5) in double, saturated to the "
           "declared range;\n   non-finite readings read as 0. */",
           "static int32_t fx_from_si(double x, double scale, int32_t lo, int32_t hi)", "{",
           "    double v;", "    int32_t t;",
           "    if (!(x - x == 0.0)) x = 0.0;",
           "    v = x * scale + 0.5;",
           "    if (v < (double)lo) return lo;",
           "    if (v >= (double)hi + 1.0) return hi;",
           "    t = (int32_t)v;", "    if ((double)t > v) t -= 1;",
           "    return t < lo ? lo : (t > hi ? hi : t);", "}", "",
           f"/* Called at 200 Hz by the custom-firmware hook: readings in SI units (see "
           f"{U}_IN_*),\n   commands out. */",
           f"void {N}_hook(const float in_si[{U}_N_INPUTS], int16_t cmd[{U}_N_MOTORS], "
           f"{N}_state *s)", "{", f"    {N}_inputs in;", f"    {N}_outputs out;"]
    out += _convert_inputs(g)
    out.append(f"    {N}_step(&in, &out, s);")
    for k, nm in enumerate(motor_outputs(g)):
        out.append(f"    cmd[{k}] = out.{c_ident(nm)};")
    out += ["}", "", f"/* The host's (SIL's) entry: double SI readings in ({U}_IN_* order), every "
            "output out. */",
            f"void {N}_step_si(const double in_si[{U}_N_INPUTS], {N}_outputs *out, {N}_state *s)",
            "{", f"    {N}_inputs in;", *_convert_inputs(g), f"    {N}_step(&in, out, s);",
            "}", ""]
    out += ["/* The double-precision flight software's signature (emit_f64): SI in, SI out. */",
            f"void {N}_step_si_f64(const double *in_si, double *out_si, void *state)", "{",
            f"    {N}_outputs out;", f"    {N}_step_si(in_si, &out, ({N}_state *)state);"]
    for k, (nm, i) in enumerate(g.outputs):
        n = g.nodes[i]
        scale = "" if n.fmt.frac == 0 else f" * {float(2.0 ** -n.fmt.frac).hex()}"
        out.append(f"    out_si[{k}] = (double)out.{c_ident(nm)}{scale};")
    out += ["}", "", f"void {N}_init_si_f64(void *state)", "{",
            f"    {N}_initialize(({N}_state *)state);", "}", ""]
    return "\n".join(out)


def _convert_inputs(g) -> list[str]:
    out = []
    for k, (nm, i) in enumerate(g.inputs):
        n = g.nodes[i]
        lo, hi = fixed.input_bounds(n)
        out.append(f"    in.{c_ident(nm)} = fx_from_si(in_si[{k}], {float(2.0**n.fmt.frac)!r}, "
                   f"INT32_C({lo}), INT32_C({hi}));")
    return out


def hook_header(em: CEmitter) -> str:
    """N_hook.h: the adapter's prototype (the only header with float)."""
    N, U = em.N, em.U
    return "\n".join([em.banner(), f"#ifndef {U}_HOOK_H", f"#define {U}_HOOK_H",
                      f'#include "{N}.h"', "",
                      f"void {N}_hook(const float in_si[{U}_N_INPUTS], "
                      f"int16_t cmd[{U}_N_MOTORS], {N}_state *s);",
                      f"void {N}_step_si(const double in_si[{U}_N_INPUTS], {N}_outputs *out, "
                      f"{N}_state *s);",
                      f"void {N}_step_si_f64(const double *in_si, double *out_si, void *state);",
                      f"void {N}_init_si_f64(void *state); /* state: {N}_state */",
                      "", "#endif", ""])
