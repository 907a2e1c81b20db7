"""Build cache: the libraries built from generated or shipped C, built once per content.

Three users share this one mechanism: the firmware's host library and ARM926 image
(`cached_build(graph, arm)`), the double-precision flight software (`firmware_gen.f64`,
folder `f64/`) and the C flight-loop kernel (`drone.kernel`, folder `kernel/`). Each keys its
entry by `content_key` of everything the build depends on (emitted C, flags, toolchains and
this module's FORMAT), so a changed generator, graph or compiler gets a new entry and an
unchanged one is reused (`drone fly --controller-impl sil|pil` then starts in milliseconds
instead of compiling for a second). Entries live under `$XDG_CACHE_HOME/drone/firmware/`
(default `~/.cache/drone/firmware/`; `DRONE_FIRMWARE_CACHE` overrides the folder).

`build_once(entry, build)` is the mechanism:
  * an entry is built in a private temporary folder beside it and renamed into place in one
    step (`os.replace`): parallel test workers or flights never see a half-built entry, and
    when two build the same entry at once the first rename wins;
  * its completion marker (`DONE`, written last) records the SHA-256 of every file built, and
    every use checks them: an entry whose marker is missing or whose files are missing, empty
    or changed is rebuilt (with a one-line warning naming it), never loaded;
  * a cache folder that cannot be written (read-only, a file in the way, no permission, full)
    falls back to a private temporary folder for the rest of the run (worker processes share
    it), with one warning per run naming the remedy. A valid entry in a read-only cache is
    still used.
Warnings go to the `drone.cache` logger (stderr when logging is not configured).
"""

from __future__ import annotations

import atexit
import ctypes
import errno
import hashlib
import json
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Callable

from drone.errors import DroneError, FirmwareError
from firmware_gen.ir import GENERATOR_VERSION, Graph

ENV = "DRONE_FIRMWARE_CACHE"  # overrides the cache folder
FALLBACK_ENV = "DRONE_FIRMWARE_CACHE_FALLBACK"  # a parent's private folder, for its children
DONE = "complete"  # marker file written last inside an entry: JSON, see _seal
FORMAT = "3"  # layout of an entry and its marker (part of every key)
ABSENT = "does not exist"
log = logging.getLogger("drone.cache")

_REDIRECT: dict[Path, Path] = {}  # unusable cache folder -> its private stand-in (this process)
_PRIVATE: list[Path] = []  # this run's private fallback folder, made on first need
_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)  # build errors that mean "cannot write here"
_WARNED: set[str] = set()


def cache_root() -> Path:
    if os.environ.get(ENV):
        return Path(os.environ[ENV])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "drone" / "firmware"


def content_key(doc, length: int = 20) -> str:
    """The entry name's hash of `doc` (anything JSON: what the build depends on) and FORMAT."""
    text = json.dumps({"cache_format": FORMAT, "build": doc}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def _sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _seal(folder: Path, note: str) -> None:
    """Write the completion marker: FORMAT, `note` and the SHA-256 of every file in `folder`."""
    files = {p.relative_to(folder).as_posix(): _sha256(p)
             for p in sorted(folder.rglob("*")) if p.is_file()}
    (folder / DONE).write_text(json.dumps({"format": FORMAT, "note": note, "files": files},
                                          indent=1))


def check(entry: Path) -> str | None:
    """None when `entry` is complete and every file is the one built; else what is wrong."""
    if not entry.is_dir():
        return ABSENT if not os.path.lexists(entry) else "is not a folder"
    try:
        record = json.loads((entry / DONE).read_text())
    except FileNotFoundError:
        return f"has no completion marker ({DONE})"
    except OSError as exc:
        return f"has an unreadable completion marker ({exc.strerror or exc})"
    except ValueError:  # (entries before FORMAT 3 held a plain-text note)
        record = None
    files = record.get("files") if isinstance(record, dict) else None
    if not isinstance(files, dict) or not files or record.get("format") != FORMAT:
        return "has a completion marker of another format"
    for name, digest in files.items():
        path = entry / name
        try:
            if _sha256(path) == digest:
                continue
            problem = "is empty" if path.stat().st_size == 0 else "differs from the file built"
        except FileNotFoundError:
            problem = "is missing"
        except OSError as exc:
            problem = f"is unreadable ({exc.strerror or exc})"
        return f"has a damaged file: {name} {problem}"
    return None


def _warn_once(key: str, message: str) -> None:
    if key not in _WARNED:
        _WARNED.add(key)
        log.warning("drone: warning: %s", message)


def _private_root() -> Path:
    """This run's private folder: the parent process's (FALLBACK_ENV: worker processes reuse
    its builds, and the parent gave the notice), else a new one, deleted when this process
    exits and named in FALLBACK_ENV for its children."""
    if not _PRIVATE:
        inherited = os.environ.get(FALLBACK_ENV)
        if inherited and os.path.isdir(inherited):
            _PRIVATE.append(Path(inherited))
            _WARNED.add("fallback")
            return _PRIVATE[0]
        try:
            _PRIVATE.append(Path(tempfile.mkdtemp(prefix="drone-cache-")))
        except OSError as exc:
            raise FirmwareError(tempfile.gettempdir(), "neither the build cache nor a "
                                f"temporary folder can be written ({exc.strerror or exc})",
                                f"set {ENV} to a writable folder") from None
        atexit.register(shutil.rmtree, _PRIVATE[0], True)
        os.environ[FALLBACK_ENV] = str(_PRIVATE[0])
    return _PRIVATE[0]


def _fall_back(entry: Path, exc: OSError) -> Path:
    """The stand-in of `entry` in this process's private folder, from now on for its whole
    cache folder; warns once per process."""
    folder = entry.parent
    if _PRIVATE and folder.is_relative_to(_PRIVATE[0]):  # the stand-in failed too
        raise FirmwareError(str(folder), f"cannot be written ({exc.strerror or exc})",
                            f"set {ENV} to a writable folder with free space") from None
    if folder not in _REDIRECT:
        private = _private_root()
        _REDIRECT[folder] = private / folder.name
        _warn_once("fallback", f"the build cache {folder} cannot be written "
                   f"({exc.strerror or exc}); building in {private}, deleted when this run "
                   f"ends, so every run compiles again (set {ENV} to a writable folder)")
    return _REDIRECT[folder] / entry.name


def _place(tmp: Path, entry: Path) -> None:
    """Rename the built folder `tmp` to `entry` in one step; a damaged entry in the way is moved
    aside first; an intact one another process placed meanwhile is kept."""
    try:
        os.replace(tmp, entry)
        return
    except OSError:
        if check(entry) is None:  # another process renamed its copy first: use that one
            return
        if not os.path.lexists(entry):
            raise
    trash = Path(tempfile.mkdtemp(prefix=f".{entry.name}-damaged-", dir=entry.parent))
    try:
        os.replace(entry, trash / entry.name)
        try:
            os.replace(tmp, entry)
        except OSError:
            if check(entry) is not None:
                raise
    finally:
        shutil.rmtree(trash, ignore_errors=True)


def build_once(entry: Path, build: Callable[[Path], None], note: str = "") -> Path:
    """`entry` (a folder that `build(folder)` fills), checked and used when intact, otherwise
    built (again): in a temporary folder beside it, sealed (`DONE` records `note` and every
    file's SHA-256), then renamed into place. Returns the entry's path: `entry`, or its
    stand-in in a private temporary folder when `entry`'s folder cannot be written."""
    problem = check(entry)
    if problem is None:
        return entry
    if problem != ABSENT:
        _warn_once(f"damaged {entry}", f"the build cache entry {entry} {problem}; rebuilding it "
                   f"(if this repeats, delete {entry})")
    if entry.parent in _REDIRECT:  # its folder could not be written before in this process
        return build_once(_REDIRECT[entry.parent] / entry.name, build, note)
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{entry.name}-", dir=entry.parent))
    except OSError as exc:
        return build_once(_fall_back(entry, exc), build, note)
    try:
        try:
            build(tmp)
            _seal(tmp, note)
        except OSError as exc:
            if exc.errno not in _FULL:
                raise
            return build_once(_fall_back(entry, exc), build, note)
        try:
            _place(tmp, entry)
        except OSError as exc:
            return build_once(_fall_back(entry, exc), build, note)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return entry


def remedy(path: Path) -> str:
    """The fix for a library at `path` that does not load or lacks a function."""
    entry = Path(path).parent
    if (entry / DONE).is_file():
        return f"delete {entry}: the next run rebuilds it"
    return "rebuild it (`drone firmware --out DIR`)"


def load_library(path: Path, error: type[DroneError] = FirmwareError) -> ctypes.CDLL:
    """ctypes.CDLL(path); a library that does not load raises `error` naming the remedy."""
    try:
        return ctypes.CDLL(str(path))
    except OSError as exc:
        raise error(str(path), f"cannot load the library ({exc})", remedy(path)) from None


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


def file_hashes(files: dict[str, tuple[str, str]]) -> list:
    """[(file name, SHA-256 of its text)] of emitted files, for a `content_key`."""
    return sorted((name, hashlib.sha256(text.encode()).hexdigest())
                  for name, text in files.values())


def build_key(files: dict[str, tuple[str, str]], arm: bool) -> str:
    return content_key({"generator": GENERATOR_VERSION, "arm": arm,
                        "toolchains": _toolchains(arm), "files": file_hashes(files)})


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
