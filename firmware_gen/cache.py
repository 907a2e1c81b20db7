"""Build cache: the host library (and ARM926 image) of a traced graph, built once per content.

`cached_build(graph, arm)` emits the C in memory and keys the build by a hash of every emitted
file, the compiler flags and the toolchains, so a changed generator, graph or compiler gets a
new entry and an unchanged one is reused (`drone fly --controller-impl sil|pil` then starts in
milliseconds instead of compiling for a second). Entries live under
`$XDG_CACHE_HOME/drone/firmware/` (default `~/.cache/drone/firmware/`; `DRONE_FIRMWARE_CACHE`
overrides the folder). An entry is built in a private temporary folder beside it and renamed
into place in one step (`os.replace`): parallel test workers or flights never see a half-built
entry, and when two build the same entry at once the first rename wins and the other's copy is
dropped.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Callable

from firmware_gen.ir import GENERATOR_VERSION, Graph

DONE = "complete"  # marker file written last inside an entry


def cache_root() -> Path:
    if os.environ.get("DRONE_FIRMWARE_CACHE"):
        return Path(os.environ["DRONE_FIRMWARE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "drone" / "firmware"


def _toolchains(arm: bool) -> dict:
    from firmware_gen import build

    cc = build.host_cc()
    try:
        version = subprocess.run(cc + ["--version"], capture_output=True, text=True,
                                 timeout=30).stdout.splitlines()[:1]
    except (OSError, subprocess.SubprocessError):
        version = []
    out = {"cc": cc, "cc_version": version, "warnings": build.WARNINGS}
    if arm:
        from importlib.metadata import PackageNotFoundError, version as pkg_version

        try:
            out["ziglang"] = pkg_version("ziglang")
        except PackageNotFoundError:
            out["ziglang"] = None
        out["arm_flags"] = build.ARM_FLAGS
        out["linker_script"] = build.LINKER_SCRIPT
    return out


def build_key(files: dict[str, tuple[str, str]], arm: bool) -> str:
    doc = {"generator": GENERATOR_VERSION, "arm": arm, "toolchains": _toolchains(arm),
           "files": sorted((name, hashlib.sha256(text.encode()).hexdigest())
                           for name, text in files.values())}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def build_once(entry: Path, build: Callable[[Path], None], note: str = "") -> Path:
    """`entry`, a folder that `build(folder)` fills, built once: into a private temporary
    folder beside it, then renamed into place in one step (`os.replace`), so parallel builders
    never see half an entry and the first rename wins. `DONE` (holding `note`) marks it."""
    if not (entry / DONE).is_file():
        entry.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{entry.name}-", dir=entry.parent))
        try:
            build(tmp)
            (tmp / DONE).write_text(note)
            try:
                os.replace(tmp, entry)
            except OSError:  # another process renamed its copy first: use that one
                if not (entry / DONE).is_file():
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return entry


def cached_build(graph: Graph, arm: bool = False, root: Path | None = None) -> dict:
    """Like `runtime.build_all(graph, dir, arm)`, in the cache; returns the same facts."""
    from firmware_gen.emit_c import CEmitter

    em = CEmitter(graph)
    files = em.files()
    root = Path(root) if root is not None else cache_root()
    entry = build_once(root / f"{graph.name}-{build_key(files, arm)}",
                       lambda tmp: _build(graph, files, tmp, arm), graph.hash() + "\n")
    return _facts(graph, files, entry, arm)


def _build(graph: Graph, files: dict[str, tuple[str, str]], out: Path, arm: bool) -> None:
    from firmware_gen import build

    for fname, text in files.values():
        (out / fname).write_text(text)
    build.build_host_library([out / files["source"][0], out / files["hook"][0]],
                             out / f"lib{graph.name}.so")
    if arm:
        build.build_arm(graph.name, out / files["source"][0], out)


def _facts(graph: Graph, files: dict[str, tuple[str, str]], entry: Path, arm: bool) -> dict:
    from firmware_gen import build

    res = {"paths": {kind: entry / fname for kind, (fname, _) in files.items()},
           "library": entry / f"lib{graph.name}.so", "cache_entry": entry}
    if arm:
        res["arm"] = build.load_arm(graph.name, entry)
    return res
