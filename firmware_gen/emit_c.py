"""C emitter: the IR as C99 on <stdint.h> only, with the integer semantics of `firmware_gen.fixed`.

Files for a graph named N: `N_params.h` (every constant and table, with value and Q format),
`N.h` (input/output/state structs, prototypes), `N.c` (`N_initialize`, `N_step` and static
helpers: saturation, CORDIC atan2, integer square root; no float, no division, no heap, no libc,
no mutable statics) and `N_hook.c` (the 200 Hz custom-firmware adapter: float SI readings in,
four int16 motor commands out; the only file with float, converting once at the boundary).
"""

from __future__ import annotations

import re
from pathlib import Path

from firmware_gen import fixed
from firmware_gen.ir import GENERATOR_VERSION, Graph, Node


def c_ident(name: str) -> str:
    return re.sub(r"[^0-9A-Za-z_]", "_", name)


def motor_outputs(g: Graph) -> list[str]:
    """Names of the int16 outputs (the motor commands the hook writes), in order."""
    return [nm for nm, i in g.outputs if g.nodes[i].fmt.word == 16]


def _lit64(v: int) -> str:
    return f"INT64_C({v})"


def conv(expr: str, f_from: int, f_to: int, w32: bool = False) -> str:
    """C for fixed.conv on an int64_t expression (int32_t with `w32`: the caller has shown that
    every intermediate fits, so the narrower arithmetic gives the same integers)."""
    k = f_from - f_to
    lit = _lit32 if w32 else _lit64
    if k > 0:
        return f"(({expr} + {lit(1 << (k - 1))}) >> {k})"
    if k < 0:
        return f"({expr} * {lit(1 << -k)})"
    return expr


def _lit32(v: int) -> str:
    return f"INT32_C({v})"


def arm_immediate(v: int) -> bool:
    """Whether an ARM data-processing instruction encodes v (or -v, ~v: cmn, mvn, sub) as an
    immediate: 8 bits rotated right by an even amount."""
    for w in (v, -v, ~v):
        w &= 0xFFFFFFFF
        if any(((w << r | w >> (32 - r)) & 0xFFFFFFFF) < 256 for r in range(0, 32, 2)):
            return True
    return False


class CEmitter:
    def __init__(self, graph: Graph) -> None:
        self.g = graph
        self.N = graph.name
        self.U = graph.name.upper()
        self.ihash = graph.hash()

    # -- naming ---------------------------------------------------------------------------
    def tables(self) -> dict[int, tuple]:
        """Distinct interp tables (identical breakpoints, values, slopes and formats share one,
        and one lookup function): first node id -> (node, bq, yq, sq, fs)."""
        if not hasattr(self, "_tables"):
            self._tables: dict[int, tuple] = {}
            self._table_of: dict[int, int] = {}
            seen: dict[tuple, int] = {}
            for n in self.g.nodes:
                if n.op == "interp":
                    x = self.g.nodes[n.args[0]]
                    bq, yq, sq, fs = fixed.interp_tables(n, x)
                    key = (tuple(bq), tuple(yq), tuple(sq), fs, x.fmt.frac, n.fmt.frac)
                    tid = seen.setdefault(key, n.id)
                    self._table_of[n.id] = tid
                    if tid == n.id:
                        self._tables[tid] = (n, bq, yq, sq, fs)
        return self._tables

    def table_of(self, node_id: int) -> int:
        self.tables()
        return self._table_of[node_id]

    def ref(self, i: int) -> str:
        n = self.g.nodes[i]
        if n.op == "const":
            return f"{self.U}_C{n.id}"
        return f"n{n.id}"

    def r64(self, i: int) -> str:
        return f"(int64_t){self.ref(i)}"

    def arg(self, n: Node, f_to: int, w32: bool) -> str:
        """n converted to fraction f_to, as int32_t or int64_t arithmetic (a constant is
        converted here, to a literal)."""
        if n.op == "const" and n.fmt.frac != f_to:
            v = fixed.conv(fixed.quantize(n.value, n.fmt.frac), n.fmt.frac, f_to)
            return _lit32(v) if w32 else _lit64(v)
        return conv(self.ref(n.id) if w32 else self.r64(n.id), n.fmt.frac, f_to, w32)

    def tabulate(self, body: str) -> tuple[str, list[int]]:
        """32-bit constants of the step that are no ARM immediate (nor their negation or
        complement) read from one table through an opaque base pointer: one load each, as
        from a literal pool, but the values sit once in .rodata instead of in pools in .text."""
        consts = {f"{self.U}_C{n.id}": fixed.quantize(n.value, n.fmt.frac)
                  for n in self.g.nodes if n.op == "const"}
        table: list[int] = []

        def sub(m: re.Match) -> str:
            v = consts[m.group(1)] if m.group(1) else int(m.group(2))
            if arm_immediate(v):
                return m.group(0)
            if v not in table:
                table.append(v)
            return f"k[{table.index(v)}]"

        pat = re.compile(rf"\b({self.U}_C\d+)\b|\bINT32_C\((-?\d+)\)")
        return pat.sub(sub, body), table

    # -- files ----------------------------------------------------------------------------
    def banner(self) -> str:
        rows = "\n".join(f" *   {k:<28} {q:<9} [{lo:.6g}, {hi:.6g}]"
                         for k, q, lo, hi in self.g.q_formats())
        return (f"/* Generated by firmware_gen {GENERATOR_VERSION} from the traced controller "
                f"'{self.N}'. Do not edit.\n * IR hash {self.ihash}; {len(self.g.nodes)} nodes "
                f"{self.g.count()}\n * Fixed point: int32 signals; int32 arithmetic where it "
                f"provably fits, else int64;\n * round to nearest (ties up), arithmetic shift "
                f"right; no division.\n * Q formats (sQi.f):\n{rows}\n */\n")

    def params_h(self) -> str:
        U = self.U
        out = [self.banner(), f"#ifndef {U}_PARAMS_H", f"#define {U}_PARAMS_H",
               "#include <stdint.h>", ""]
        for n in self.g.nodes:
            if n.op == "const":
                q = fixed.quantize(n.value, n.fmt.frac)
                out.append(f"#define {U}_C{n.id} INT32_C({q}) /* {n.value!r} {n.fmt.label()} */")
        out.append("")
        for tid, (n, bq, yq, sq, fs) in self.tables().items():
            for tag, vals in (("BP", bq), ("Y0", yq), ("SL", sq)):
                body = ", ".join(f"INT32_C({v})" for v in vals)
                out.append(f"static const int32_t {U}_T{tid}_{tag}[{len(vals)}] = {{{body}}};")
            out.append(f"/* table {tid}: xs={n.table[0]} ys={n.table[1]}, slope frac {fs} */")
        body = ", ".join(f"INT32_C({v})" for v in fixed.ATAN_TABLE)
        out += ["", f"#define {U}_CORDIC_ITERS {fixed.CORDIC_ITERS}",
                f"#define {U}_HALF_PI_Q INT32_C({fixed.HALF_PI_Q}) /* pi/2 sQ2.29 */",
                f"static const int32_t {U}_ATAN_TAB[{fixed.CORDIC_ITERS}] = {{{body}}};",
                "", "#endif", ""]
        return "\n".join(out)

    def header(self) -> str:
        N, U, g = self.N, self.U, self.g
        out = [self.banner(), f"#ifndef {U}_H", f"#define {U}_H", "#include <stdint.h>", ""]
        out.append("typedef struct {")
        for nm, i in g.inputs:
            n = g.nodes[i]
            out.append(f"    int32_t {c_ident(nm)}; /* {n.fmt.label()} [{n.lo:.6g}, {n.hi:.6g}] */")
        out += [f"}} {N}_inputs;", "", "typedef struct {"]
        for nm, i in g.outputs:
            n = g.nodes[i]
            out.append(f"    int{n.fmt.word}_t {c_ident(nm)}; /* {n.fmt.label()} */")
        out += [f"}} {N}_outputs;", "", "typedef struct {"]
        for s in g.states:
            n = g.nodes[s.read]
            out.append(f"    int32_t {c_ident(s.name)}; /* {n.fmt.label()} [{n.lo:.6g}, {n.hi:.6g}] */")
        if not g.states:
            out.append("    int32_t unused;")
        out += [f"}} {N}_state;", "", f"#define {U}_N_INPUTS {len(g.inputs)}",
                f"#define {U}_N_OUTPUTS {len(g.outputs)}",
                f"#define {U}_N_MOTORS {len(motor_outputs(g))} /* the int16 outputs */", ""]
        for k, (nm, _) in enumerate(g.inputs):
            out.append(f"#define {U}_IN_{c_ident(nm).upper()} {k}")
        out += ["", f"void {N}_initialize({N}_state *s);",
                f"void {N}_step(const {N}_inputs *restrict in, {N}_outputs *restrict out,",
                f"    {N}_state *restrict s);",
                "", "#endif", ""]
        return "\n".join(out)

    def source(self) -> str:
        N, U, g = self.N, self.U, self.g
        from firmware_gen.outline import outline

        self.shared = outline(g, lambda i: self.node(g.nodes[i]), "fx_f")
        body, table = self.tabulate(self.step_body())
        out = [self.banner(), f'#include "{N}.h"', f'#include "{N}_params.h"', "",
               "/* Helpers used more than once stay out of line: smaller code on the ARM926. */",
               "#if defined(__GNUC__) || defined(__clang__)",
               "#define FX_NOINLINE __attribute__((noinline))", "#else",
               "#define FX_NOINLINE", "#endif", ""]
        if "fx_sat(" in body:
            out += ["static int32_t fx_sat(int64_t x, int32_t lo, int32_t hi)",
                    "{", "    return (int32_t)(x < lo ? lo : (x > hi ? hi : x));", "}", ""]
        if "fx_sat32(" in body:
            out += ["static int32_t fx_sat32(int32_t x, int32_t lo, int32_t hi)",
                    "{", "    return x < lo ? lo : (x > hi ? hi : x);", "}", ""]
        ops = {n.op for n in g.nodes}
        if "atan2" in ops:
            out += [
                "/* CORDIC vectoring; |x|, |y| < 2^28, normalized to [2^27, 2^28); angle in sQ2.29;"
                " 0 for (0, 0). */",
                "static FX_NOINLINE int32_t fx_atan2(int32_t y, int32_t x)", "{",
                "    int32_t z = 0, t, i, sh = 0, k;",
                "    int32_t m;",
                "    if (x == 0 && y == 0) return 0;",
                "    m = (x < 0 ? -x : x) | (y < 0 ? -y : y);",
                "    for (k = 16; k > 0; k >>= 1) {",
                f"        if (m < (INT32_C(1) << ({fixed.CORDIC_IN_BITS} - k))) {{ m <<= k; sh += k; }}",
                "    }",
                "    x = x * (INT32_C(1) << sh);",
                "    y = y * (INT32_C(1) << sh);",
                "    if (x < 0) {",
                f"        if (y >= 0) {{ t = x; x = y; y = -t; z = {U}_HALF_PI_Q; }}",
                f"        else {{ t = x; x = -y; y = t; z = -{U}_HALF_PI_Q; }}",
                "    }",
                f"    for (i = 0; i < {U}_CORDIC_ITERS; i++) {{",
                "        const int32_t xs = x >> i, ys = y >> i;",
                f"        if (y > 0) {{ x += ys; y -= xs; z += {U}_ATAN_TAB[i]; }}",
                f"        else {{ x -= ys; y += xs; z -= {U}_ATAN_TAB[i]; }}",
                "    }", "    return z;", "}", ""]
        if "sqrt" in ops:
            out += [
                "/* floor(sqrt(v >> 2s)) << s, s the fewest 2-bit shifts bringing v below 2^32:",
                "   bit by bit on 32 bits, no division; 16 significant bits. */",
                "static FX_NOINLINE int32_t fx_isqrt(uint64_t v)", "{",
                "    uint32_t hi = (uint32_t)(v >> 32), n, r = 0, b = (uint32_t)1 << 30;",
                "    int32_t sh = 0;",
                "    while (hi != 0) { hi >>= 2; sh += 1; }",
                "    n = (uint32_t)(v >> (2 * sh));",
                "    while (b > n) b >>= 2;",
                "    while (b != 0) {",
                "        if (n >= r + b) { n -= r + b; r = (r >> 1) + b; }",
                "        else { r >>= 1; }",
                "        b >>= 2;", "    }", "    return (int32_t)(r << sh);", "}", ""]
        for tid, (n, bq, _, _, fs) in self.tables().items():
            out += self.lookup_fn(tid, n, bq, fs)
        for f in self.shared.functions:
            params = ", ".join(f"int32_t p{k}" for k in range(f.nparams)) or "void"
            out += [f"/* shared by {f.calls} identical expression trees */",
                    f"static FX_NOINLINE int32_t {f.name}({params})", "{"]
            out += [f"    {x}" for x in f.body] + ["}", ""]
        if table:
            vals = ",\n    ".join(", ".join(f"INT32_C({v})" for v in table[k:k + 6])
                                  for k in range(0, len(table), 6))
            out += ["/* the step's constants that no ARM instruction holds as an immediate "
                    f"(values of {U}_C* and\n   saturation limits, see {N}_params.h) */",
                    f"static const int32_t {U}_K[{len(table)}] = {{\n    {vals}\n}};", ""]
        out += [f"void {N}_initialize({N}_state *s)", "{"]
        for st in g.states:
            q = fixed.state_init(st.init, g.nodes[st.read])
            out.append(f"    s->{c_ident(st.name)} = INT32_C({q}); /* {st.init!r} */")
        head = []
        if table:
            head = ["    /* read through a pointer the compiler cannot see through, so each "
                    "constant is one load", "       off one base register (not a literal pool "
                    "per use) */",
                    f"    const int32_t *const volatile kp = {U}_K;",
                    "    const int32_t *const k = kp;"]
        out += ["}", "", f"void {N}_step(const {N}_inputs *restrict in, {N}_outputs *restrict out, "
                f"{N}_state *restrict s)", "{", *head, body, "}", ""]
        return "\n".join(out)

    def order(self, inside: dict[int, int], call: dict) -> list[int]:
        """Evaluation order of the step's statements: depth first from the sinks (outputs and
        state stores, in graph order), so each value is computed just before its first use —
        short live ranges, less spilling on the ARM926's 13 registers."""
        g = self.g
        sinks = sorted({i for _, i in g.outputs} | {s.next for s in g.states})
        seen: set[int] = set()
        out: list[int] = []
        for root in sinks:
            stack = [(root, False)]
            while stack:
                i, done = stack.pop()
                if done:
                    out.append(i)
                    continue
                if i in seen or g.nodes[i].op == "const":
                    continue
                seen.add(i)
                stack.append((i, True))
                deps = call[i][1] if i in call else g.nodes[i].args
                for a in reversed(deps):
                    if a not in seen:
                        stack.append((a, False))
        return [i for i in out if i not in inside]

    def step_body(self) -> str:
        """Statements in `order`; an input/state is read where first used, an output stored
        where computed, a state stored once its new value exists and its old one is last read."""
        g, out = self.g, []
        shared = getattr(self, "shared", None)
        inside = shared.inside if shared else {}
        call = shared.call if shared else {}
        order = [i for i in self.order(inside, call) if g.nodes[i].op not in ("input", "state")]
        pos = {i: k for k, i in enumerate(order)}
        last_use: dict[int, int] = {}
        for i in order:
            for a in (call[i][1] if i in call else g.nodes[i].args):
                last_use[a] = max(last_use.get(a, -1), pos[i])
        store_at: dict[int, list[str]] = {}
        for st in g.states:
            at = max(pos.get(st.next, -1), last_use.get(st.read, -1))
            store_at.setdefault(at, []).append(f"s->{c_ident(st.name)} = {self.ref(st.next)};")
        for nm, i in g.outputs:
            w = g.nodes[i].fmt.word
            at = pos.get(i, -1)
            store_at.setdefault(at, []).append(f"out->{c_ident(nm)} = (int{w}_t){self.ref(i)};")
        loaded: set[int] = set()
        for i in sorted({i for _, i in g.outputs} | {s.next for s in g.states}):
            if g.nodes[i].op in ("input", "state"):  # stored or output unchanged: read first
                loaded.add(i)
                out.append(f"    {self.node(g.nodes[i])}")
        out += [f"    {x}" for x in store_at.get(-1, ())]
        for k, i in enumerate(order):
            n = g.nodes[i]
            for a in (call[i][1] if i in call else n.args):
                if g.nodes[a].op in ("input", "state") and a not in loaded:
                    loaded.add(a)
                    out.append(f"    {self.node(g.nodes[a])}")
            if i in call:
                fn, params = call[i]
                line = f"const int32_t n{i} = {fn}({', '.join(self.ref(p) for p in params)});"
            else:
                line = self.node(n)
            if line:
                src = n.src.rsplit("/", 1)[-1] if n.src else ""
                out.append(f"    {line} /* {n.fmt.label()} {src} */".replace("*/ */", "*/"))
            out += [f"    {x}" for x in store_at.get(k, ())]
        return "\n".join(out)

    def node(self, n: Node) -> str:
        nodes, op, a = self.g.nodes, n.op, n.args
        fr, v = n.fmt.frac, f"n{n.id}"
        if op == "const":
            return ""
        if op == "input":
            return f"const int32_t {v} = in->{c_ident(n.name)};"
        if op == "state":
            return f"const int32_t {v} = s->{c_ident(n.name)};"
        if op in ("add", "sub", "cmp"):
            x, y = nodes[a[0]], nodes[a[1]]
            gf, w32 = fixed.align(x, y, n)
            sym = {"add": "+", "sub": "-", "lt": "<", "le": "<=", "gt": ">", "ge": ">=",
                   "eq": "==", "ne": "!="}[n.cmp or op]
            ex, ey = self.arg(x, gf, w32), self.arg(y, gf, w32)
            if op == "cmp":
                return f"const int32_t {v} = (int32_t)({ex} {sym} {ey});"
            return f"const int32_t {v} = (int32_t){conv(f'({ex} {sym} {ey})', gf, fr, w32)};"
        if op == "mul":
            x, y = nodes[a[0]], nodes[a[1]]
            e = conv(f"({self.r64(x.id)} * {self.r64(y.id)})", x.fmt.frac + y.fmt.frac, fr)
            return f"const int32_t {v} = (int32_t){e};"
        if op == "neg":
            return f"const int32_t {v} = (int32_t)(-{self.ref(a[0])});"
        if op in ("and", "or"):
            sym = "&" if op == "and" else "|"
            return f"const int32_t {v} = ({self.ref(a[0])} {sym} {self.ref(a[1])});"
        if op == "not":
            return f"const int32_t {v} = ({self.ref(a[0])} ^ 1);"
        if op == "select":
            t, f = nodes[a[1]], nodes[a[2]]
            w32 = fixed.fits32(t, fr) and fixed.fits32(f, fr)
            et, ef = self.arg(t, fr, w32), self.arg(f, fr, w32)
            return f"const int32_t {v} = (int32_t)({self.ref(a[0])} ? {et} : {ef});"
        if op == "clamp":
            x = nodes[a[0]]
            lo, hi = fixed.clamp_limits(n, x, nodes)
            w32 = fixed.fits32(x, fr)
            if lo is None:  # the argument's range is inside the limits: no saturation
                return f"const int32_t {v} = (int32_t){self.arg(x, fr, w32)};"
            k = x.fmt.frac - fr
            if not w32 and k < 0:  # x * 2^-k saturated: compare x first, shift only in range
                hip, lop = hi >> -k, -((-lo) >> -k)  # floor(hi / 2^-k), ceil(lo / 2^-k)
                xr = self.ref(x.id)
                return (f"const int32_t {v} = {xr} > INT32_C({hip}) ? INT32_C({hi}) : ({xr} < "
                        f"INT32_C({lop}) ? INT32_C({lo}) : {xr} * INT32_C({1 << -k}));")
            fn = "fx_sat32" if w32 else "fx_sat"
            return f"const int32_t {v} = {fn}({self.arg(x, fr, w32)}, INT32_C({lo}), INT32_C({hi}));"
        if op == "interp":
            return f"const int32_t {v} = fx_lookup{self.table_of(n.id)}({self.ref(a[0])});"
        if op == "atan2":
            y, x = nodes[a[0]], nodes[a[1]]
            gf = fixed.atan2_frac(y, x)
            ey = f"(int32_t){conv(self.r64(y.id), y.fmt.frac, gf)}"
            ex = f"(int32_t){conv(self.r64(x.id), x.fmt.frac, gf)}"
            e = conv(f"(int64_t)fx_atan2({ey}, {ex})", fixed.CORDIC_FRAC, fr)
            return f"const int32_t {v} = (int32_t){e};"
        if op == "sqrt":
            x = nodes[a[0]]
            xr = self.ref(x.id)
            e = conv(f"(int64_t)({xr} > 0 ? {xr} : 0)", x.fmt.frac, fixed.sqrt_shift(x, n))
            return f"const int32_t {v} = fx_isqrt((uint64_t){e});"
        raise ValueError(f"no C for op {op}")

    def lookup_fn(self, tid: int, n: Node, bq: list[int], fs: int) -> list[str]:
        """The table lookup shared by every interp node on table `tid`: binary segment search
        (the same segment as the interpreter's linear scan), then one rounded product."""
        T, x = f"{self.U}_T{tid}", self.g.nodes[n.args[0]]
        e = conv(f"(((int64_t)x - {T}_BP[k]) * {T}_SL[k])", x.fmt.frac + fs, n.fmt.frac)
        m = len(bq) - 2  # last segment index: k = number of interior breakpoints <= x
        step = 1 << (m.bit_length() - 1) if m > 0 else 0
        out = [f"/* table {tid}: piecewise-linear lookup, {x.fmt.label()} -> {n.fmt.label()} */",
               f"static FX_NOINLINE int32_t fx_lookup{tid}(int32_t x)", "{", "    int32_t k = 0;"]
        first = True
        while step:
            guard = f"k + {step} <= {m} && " if step * 2 <= m or not first else ""
            out.append(f"    if ({guard}x >= {T}_BP[k + {step}]) k += {step};")
            step >>= 1
            first = False
        return out + [f"    return (int32_t)({T}_Y0[k] + {e});", "}", ""]

    def write(self, out_dir: Path) -> dict[str, Path]:
        """Write the five files; returns {kind: path}."""
        from firmware_gen.emit_hook import hook_header, hook_source

        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        files = {"params": (f"{self.N}_params.h", self.params_h()),
                 "header": (f"{self.N}.h", self.header()),
                 "source": (f"{self.N}.c", self.source()),
                 "hook_header": (f"{self.N}_hook.h", hook_header(self)),
                 "hook": (f"{self.N}_hook.c", hook_source(self))}
        paths = {}
        for kind, (fname, text) in files.items():
            p = out_dir / fname
            p.write_text(text)
            paths[kind] = p
        return paths
