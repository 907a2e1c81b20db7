"""Loading and checking the STL parts.

MuJoCo reads only binary STL, and trimesh returns an empty or broken mesh without raising for
several bad files, so every part is checked here before it is used: present, non-empty, binary
(an ASCII STL is refused with the command that converts it — nothing is converted silently),
of the length its triangle count implies, with finite vertices, watertight, and with outward
normals (positive volume). Each failure raises `ModelError` naming the file.
"""

from __future__ import annotations

import hashlib
import io
import struct
from pathlib import Path

import numpy as np
import trimesh

from drone.errors import ModelError

_HEADER = 80
_TRI = 50  # bytes per triangle record


def _is_text(data: bytes) -> bool:
    sample = data[:4096]
    printable = sum(32 <= b < 127 or b in (9, 10, 13) for b in sample)
    return printable == len(sample)


def check_binary_stl(path: Path, data: bytes) -> int:
    """Raise ModelError unless `data` is a well-formed binary STL; return its triangle count.

    A binary STL is recognised by its length (84 + 50 n bytes), not by its header, because
    some exporters start binary headers with "solid" too."""
    if len(data) == 0:
        raise ModelError(path, "STL file is empty", "export the part again")
    n = struct.unpack_from("<I", data, _HEADER)[0] if len(data) >= _HEADER + 4 else -1
    expected = _HEADER + 4 + _TRI * n
    if n > 0 and len(data) == expected:
        return n
    head = data[:512].lstrip().lower()
    if head.startswith(b"solid") and (b"facet" in data[:4096].lower() or b"endsolid" in data.lower()):
        raise ModelError(path, "ASCII STL (MuJoCo reads only binary STL)",
                         "convert it: python -c \"import trimesh,sys; "
                         "trimesh.load(sys.argv[1]).export(sys.argv[1])\" " + str(path))
    if _is_text(data):
        raise ModelError(path, "not an STL file (it is text, and not ASCII STL)",
                         "export the part as binary STL")
    if n < 0:
        raise ModelError(path, f"STL file is truncated ({len(data)} bytes, less than a header)",
                         "export the part again")
    if n == 0:
        raise ModelError(path, "STL file has no triangles", "export the part again")
    if len(data) < expected:
        raise ModelError(path, f"STL file is truncated: header says {n} triangles "
                         f"({expected} bytes) but the file has {len(data)} bytes",
                         "export the part again")
    raise ModelError(path, f"not an STL file ({len(data)} bytes do not match a binary STL "
                     f"with {n} triangles)", "export the part as binary STL")


_PARTS: dict[tuple[str, bytes], trimesh.Trimesh] = {}  # (path, content digest) -> checked mesh


def load_part(path: str | Path) -> trimesh.Trimesh:
    """Load and check one binary STL part (metres). Raises ModelError for any bad file.
    A part already loaded with the same bytes comes from an in-process cache (a copy: callers
    may change theirs), so campaigns do not parse the same STL for every flight."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(path, "STL part not found",
                         "run `python models/rolling_spider/make_parts.py` or copy the part there")
    data = path.read_bytes()
    key = (str(path.resolve()), hashlib.sha256(data).digest())
    if key in _PARTS:
        return _PARTS[key].copy()
    mesh = _load_checked(path, data)
    _PARTS[key] = mesh
    return mesh.copy()


def _load_checked(path: Path, data: bytes) -> trimesh.Trimesh:
    check_binary_stl(path, data)
    try:
        mesh = trimesh.load(io.BytesIO(data), file_type="stl", force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for corrupt input
        raise ModelError(path, f"trimesh cannot read the STL ({exc})", "export the part again") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ModelError(path, "STL holds no usable triangles", "export the part again")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ModelError(path, "STL has non-finite vertex coordinates", "export the part again")
    if not mesh.is_watertight:
        raise ModelError(path, "mesh is not watertight (open edges), so it has no volume or inertia",
                         "close the holes in CAD, or repair it (e.g. trimesh.repair.fill_holes)")
    volume = float(mesh.volume)
    if volume < 0:
        raise ModelError(path, f"mesh is inside-out (volume {volume:.3g} m^3 < 0)",
                         "flip its normals (trimesh: mesh.invert()) and export again")
    if volume <= 1e-12:
        raise ModelError(path, f"mesh volume {volume:.3g} m^3 is too small; is it in metres?",
                         "export in metres")
    return mesh
