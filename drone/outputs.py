"""Output destinations, checked before the work that fills them starts (one check for every
command: `drone fly --log`, `plot -o`, `replay --rrd`, `sweep --out`, `firmware --out`,
`bench --json`).

    out = output_file(args.out, "-o", suffixes=(".png", ".pdf", ".svg"))
    folder = output_dir(args.out, "--out")

A destination is good when it is a regular file (or nothing yet) whose folder, or the nearest
folder above it that exists, can take a new file: the check creates and removes a probe file
there, which also catches read-only file systems and a root user's unwritable places that
permission bits do not show. Nothing is left behind and no folder is created.
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

from drone.errors import ConfigError


def _reason(exc: OSError) -> str:
    return (exc.strerror or type(exc).__name__).lower()


def _existing_ancestor(path: Path) -> Path:
    p = path.absolute()
    while not p.exists():
        p = p.parent
    return p


def _probe(folder: Path, where: str, shown: Path) -> None:
    """Create and remove a file in `folder` (an existing directory)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".drone-probe-", dir=folder)
    except OSError as exc:
        raise ConfigError(where, f"cannot write in {folder} ({_reason(exc)})",
                          f"choose a writable place for {shown}") from None
    os.close(fd)
    os.unlink(probe)


def output_file(path, where: str, *, suffixes: tuple[str, ...] = ()) -> Path:
    """`path` as a Path, if a file can be written there (see the module docstring); else a
    ConfigError at `where` (the option or keyword). `suffixes`: the allowed file endings."""
    p = Path(path)
    if p.is_dir():
        name = f"out{suffixes[0]}" if suffixes else "out"
        raise ConfigError(where, f"{p} is a folder", f"give a file path, e.g. {p / name}")
    if suffixes and p.suffix.lower() not in suffixes:
        raise ConfigError(where, f"{p} does not end in {' or '.join(suffixes)}",
                          f"give a file name such as {p.with_suffix(suffixes[0]).name}")
    if p.exists() or p.is_symlink():
        try:
            mode = p.stat().st_mode
        except OSError as exc:
            raise ConfigError(where, f"{p} is not readable ({_reason(exc)})",
                              "give another path") from None
        if not stat.S_ISREG(mode):
            raise ConfigError(where, f"{p} is not a regular file", "give a file path")
        try:  # open for append: checks the file is writable without touching its content
            with p.open("ab"):
                pass
        except OSError as exc:
            raise ConfigError(where, f"{p} is not writable ({_reason(exc)})",
                              "give a writable path") from None
    folder = _existing_ancestor(p.parent)
    if not folder.is_dir():
        raise ConfigError(where, f"{folder} is a file, not a folder", f"give another path for {p}")
    _probe(folder, where, p)
    return p


def output_dir(path, where: str) -> Path:
    """`path` as a Path, if it is a folder (or nothing yet) in which files can be written."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(where, f"{p} is a file, not a folder", "give a folder path")
    folder = _existing_ancestor(p)
    if not folder.is_dir():
        raise ConfigError(where, f"{folder} is a file, not a folder", f"give another path for {p}")
    _probe(folder, where, p)
    return p
