"""Static worst case of an ARM (A32) function in a linked image: instructions and stack.

The machine code is decoded from the entry (no disassembler needed: only what changes the
control flow or the stack pointer is decoded; every other instruction falls through and counts
1, executed or not, as the emulator counts it). Calls (`bl`) add the callee's bound; a `b` to
another function's entry is a tail call. Loops: `trips[function]` lists the most iterations of each of the
function's loops in one call (an entry `(n, callee)`: the one loop whose body calls callee); each loop (a header of back edges found by a depth-first walk)
adds at most its count times its body's longest path. Which machine loop is which source loop is
not needed: the counts sorted and paired with the bodies sorted is the most any pairing costs,

    bound(f) = longest acyclic path + sum_i trips_i x body_i   (both sorted, descending)

(more machine loops than counts: every iteration the longest body, sum of the counts times);
(a loop in a function without a declared count, an indirect branch, recursion or an unknown
write of sp raise `FirmwareError`: no bound is claimed then). Stack: the deepest sp offset of
each function (push/pop, sub/add sp, #imm, str/ldr with sp writeback) plus its callees' at each
call. Both are checked against the emulator (`RseduPil`): no run exceeds them.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from drone.errors import FirmwareError


@dataclass(frozen=True)
class Image:
    code: dict  # address -> 32-bit word (the executable segments)
    functions: dict  # name -> address
    sizes: dict  # name -> bytes

    def name_at(self, addr: int) -> str:
        for nm, a in self.functions.items():
            if a <= addr < a + max(self.sizes.get(nm, 0), 4):
                return nm
        return hex(addr)


def load_image(path) -> Image:
    """The executable PT_LOAD segments and the function symbols (.symtab, else .dynsym)."""
    from elftools.elf.elffile import ELFFile

    code: dict[int, int] = {}
    funcs: dict[str, int] = {}
    sizes: dict[str, int] = {}
    with open(path, "rb") as f:
        elf = ELFFile(f)
        for seg in elf.iter_segments():
            if seg["p_type"] == "PT_LOAD" and seg["p_flags"] & 1:
                data = seg.data()
                base = seg["p_vaddr"]
                for k in range(0, len(data) - 3, 4):
                    code[base + k] = struct.unpack_from("<I", data, k)[0]
        for secname in (".symtab", ".dynsym"):
            sec = elf.get_section_by_name(secname)
            if sec is None:
                continue
            for s in sec.iter_symbols():
                if s["st_info"]["type"] == "STT_FUNC" and s["st_shndx"] != "SHN_UNDEF":
                    funcs.setdefault(s.name, s["st_value"] & ~1)
                    sizes.setdefault(s.name, s["st_size"])
    return Image(code, funcs, sizes)


def _imm(w: int) -> int:
    rot = ((w >> 8) & 0xF) * 2
    v = w & 0xFF
    return ((v >> rot) | (v << (32 - rot))) & 0xFFFFFFFF if rot else v


def decode(w: int, addr: int):
    """(kind, target, sp_delta): kind in fall | branch | call | ret | indirect; sp_delta the
    change of sp in bytes (None: an unknown write of sp)."""
    cond = w >> 28
    if cond == 0xF:
        return ("indirect", None, 0)  # blx imm (Thumb) and other unconditional space
    cnd = cond != 0xE
    if (w >> 25) & 7 == 5:  # b / bl
        off = w & 0xFFFFFF
        if off & 0x800000:
            off -= 1 << 24
        tgt = (addr + 8 + 4 * off) & 0xFFFFFFFF
        return ("call" if w & (1 << 24) else ("cbranch" if cnd else "branch"), tgt, 0)
    if (w & 0x0FFFFFF0) == 0x012FFF10:  # bx rm
        if (w & 0xF) == 14:
            return ("cret" if cnd else "ret", None, 0)
        return ("indirect", None, 0)
    if (w & 0x0FFFFFF0) == 0x012FFF30:  # blx rm
        return ("indirect", None, 0)
    if (w >> 25) & 7 == 4:  # ldm/stm
        rn, load, wb, up = (w >> 16) & 0xF, (w >> 20) & 1, (w >> 21) & 1, (w >> 23) & 1
        n = bin(w & 0xFFFF).count("1")
        delta = 0
        if rn == 13 and wb:
            delta = 4 * n if up else -4 * n
        if load and w & (1 << 15):
            return ("cret" if cnd else "ret", None, delta)
        return ("fall", None, delta)
    if (w >> 26) & 3 == 1:  # ldr/str
        rd, rn, load = (w >> 12) & 0xF, (w >> 16) & 0xF, (w >> 20) & 1
        pre, up, wb = (w >> 24) & 1, (w >> 23) & 1, (w >> 21) & 1
        delta = 0
        if rn == 13 and (wb or not pre):
            if (w >> 25) & 1:
                return ("fall", None, None)  # register offset with writeback of sp
            delta = (w & 0xFFF) if up else -(w & 0xFFF)
        if load and rd == 15:
            if rn == 13 and not pre and up and (w & 0xFFF) == 4:  # pop {pc}
                return ("cret" if cnd else "ret", None, delta)
            return ("indirect", None, 0)
        return ("fall", None, delta)
    if (w >> 26) & 3 == 0 and not ((w >> 4) & 9 == 9 and not (w >> 25) & 1):  # data processing
        op, rd, rn = (w >> 21) & 0xF, (w >> 12) & 0xF, (w >> 16) & 0xF
        writes = op not in (8, 9, 10, 11)
        if (w & 0x0FFFFFFF) == 0x01A0F00E:  # mov pc, lr
            return ("cret" if cnd else "ret", None, 0)
        if writes and rd == 15:
            return ("indirect", None, 0)
        if writes and rd == 13:
            if rn == 13 and (w >> 25) & 1 and op in (2, 4):  # sub/add sp, sp, #imm
                v = _imm(w)
                return ("fall", None, -v if op == 2 else v)
            return ("fall", None, None)
    return ("fall", None, 0)


@dataclass
class Bound:
    instructions: int
    stack_bytes: int
    calls: set


class Analyzer:
    def __init__(self, image: Image, trips: dict[str, int]):
        self.img = image
        self.trips = trips
        self.memo: dict[int, Bound] = {}
        self.active: set[int] = set()
        self.entries = {a: n for n, a in image.functions.items()}

    def bound(self, name: str) -> Bound:
        if name not in self.img.functions:
            raise FirmwareError(name, "no such function in the image", "check the symbol")
        return self._fn(self.img.functions[name])

    def _fn(self, entry: int) -> Bound:
        if entry in self.memo:
            return self.memo[entry]
        name = self.entries.get(entry, hex(entry))
        if entry in self.active:
            raise FirmwareError(name, "is recursive", "no static bound for recursion")
        self.active.add(entry)
        succ: dict[int, list[int]] = {}
        weight: dict[int, int] = {}
        sp_delta: dict[int, int | None] = {}
        callee_stack: dict[int, int] = {}
        calls: set = set()
        todo, seen = [entry], set()
        while todo:
            a = todo.pop()
            if a in seen:
                continue
            seen.add(a)
            if a not in self.img.code:
                raise FirmwareError(name, f"jumps outside the code ({a:#x})", "check the image")
            kind, tgt, delta = decode(self.img.code[a], a)
            sp_delta[a] = delta
            weight[a] = 1
            nxt = []
            if kind == "indirect":
                raise FirmwareError(name, f"indirect branch at {a:#x}",
                                    "no static bound through a computed jump")
            if kind == "call" or (kind in ("branch", "cbranch") and tgt in self.entries
                                  and tgt != entry):
                b = self._fn(tgt)
                weight[a] += b.instructions
                callee_stack[a] = b.stack_bytes
                calls |= {self.entries.get(tgt, hex(tgt))} | b.calls
                if kind in ("call", "cbranch"):
                    nxt.append(a + 4)
            elif kind == "branch":
                nxt.append(tgt)
            elif kind == "cbranch":
                nxt += [tgt, a + 4]
            elif kind == "cret":
                nxt.append(a + 4)
            elif kind == "fall":
                nxt.append(a + 4)
            succ[a] = nxt
            todo += nxt
        # back edges by an iterative depth-first walk
        back, order, state = set(), [], {}
        stack = [(entry, iter(succ[entry]))]
        state[entry] = 1
        while stack:
            a, it = stack[-1]
            for b in it:
                if state.get(b) == 1:
                    back.add((a, b))
                elif b not in state:
                    state[b] = 1
                    stack.append((b, iter(succ[b])))
                    break
            else:
                state[a] = 2
                order.append(a)
                stack.pop()
        topo = order[::-1]
        dag = {a: [b for b in succ[a] if (a, b) not in back] for a in succ}

        def longest_from(src: int) -> dict[int, int]:
            dist = {src: weight[src]}
            for a in topo:
                if a in dist:
                    for b in dag[a]:
                        d = dist[a] + weight[b]
                        if d > dist.get(b, -1):
                            dist[b] = d
            return dist

        callee_of = {a: decode(self.img.code[a], a)[1] for a in succ
                     if decode(self.img.code[a], a)[0] == "call"}

        def loop_body(h: int, back_edges) -> set[int]:
            """The natural loop of header h: h and what reaches a back edge's source to h
            without passing h."""
            pred: dict[int, list[int]] = {}
            for a, bs in succ.items():
                for b in bs:
                    pred.setdefault(b, []).append(a)
            body, work = {h}, [t for t, hh in back_edges if hh == h]
            while work:
                a = work.pop()
                if a not in body:
                    body.add(a)
                    work += pred.get(a, [])
            return body

        total = max(longest_from(entry).values())
        if back:
            if name not in self.trips:
                raise FirmwareError(name, f"has {len(back)} loop(s) and no declared trip count",
                                    "declare it in the generator's loop_trips")
            heads: dict[int, int] = {}
            for t, h in back:  # each loop (header): its longest body
                heads[h] = max(heads.get(h, 0), longest_from(h).get(t, 0))
            declared = self.trips[name]
            declared = list(declared) if isinstance(declared, (list, tuple)) else [declared]
            # a count given as (n, callee) belongs to the one loop whose body calls callee
            for spec in [d for d in declared if isinstance(d, tuple)]:
                n, callee = spec
                tgt = self.img.functions.get(callee)
                mine = [h for h in heads if tgt is not None and any(
                    callee_of.get(a) == tgt for a in loop_body(h, back))]
                if len(mine) != 1:
                    raise FirmwareError(name, f"{len(mine)} loops call {callee}",
                                        "declare that count without the callee")
                total += n * heads.pop(mine[0])
                declared.remove(spec)
            declared = sorted(declared, reverse=True)
            bodies = sorted(heads.values(), reverse=True)
            if not bodies:
                bodies, declared = [0], declared
            if len(bodies) <= len(declared) and len({h for _, h in back}) == len(back):
                # whichever loop has which count, pairing the largest counts with the largest
                # bodies is the most any assignment can cost (rearrangement inequality)
                total += sum(n * b for n, b in zip(declared, bodies))
            else:  # loops split or with several back edges: every trip the longest body
                total += sum(declared) * bodies[0]
        del callee_of
        # stack: sp offsets along the DAG (each address has one offset on every path)
        off = {entry: 0}
        deepest = 0
        for a in topo:
            if a not in off:
                continue
            o = off[a]
            d = sp_delta[a]
            if a in callee_stack:
                deepest = max(deepest, -o + callee_stack[a])
            if d is None:
                o2 = None
            else:
                o2 = o + d
                deepest = max(deepest, -o2)
            for b in dag[a]:
                if o2 is None:
                    off.pop(b, None)
                    if decode(self.img.code[b], b)[0] not in ("ret", "cret", "fall"):
                        raise FirmwareError(name, f"unknown sp at {b:#x}", "check the prologue")
                    continue
                off.setdefault(b, o2)
        self.active.discard(entry)
        res = Bound(total, deepest, calls)
        self.memo[entry] = res
        return res
