"""Camera frames in the log: PNG without a library (zlib), as foxglove.CompressedImage carries.

`encode_png(rgb)` writes an 8-bit RGB PNG (filter 0 on every row); `decode_png(data)` reads any
8-bit RGB or greyscale PNG without interlacing (the five row filters), which is every frame
`drone fly` logs. Foxglove's Image panel and Rerun show the same bytes.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

from drone.errors import LogError

_SIG = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (struct.pack(">I", len(data)) + kind + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))


def encode_png(rgb: np.ndarray, level: int = 6) -> bytes:
    """An (H, W, 3) uint8 image as PNG bytes."""
    img = np.ascontiguousarray(rgb, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] != 3:
        raise LogError("image", f"shape {img.shape} is not (H, W, 3)", "log RGB frames")
    h, w = img.shape[:2]
    raw = np.zeros((h, 1 + 3 * w), np.uint8)  # filter byte 0, then the row
    raw[:, 1:] = img.reshape(h, 3 * w)
    return (_SIG + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + _chunk(b"IDAT", zlib.compress(raw.tobytes(), level)) + _chunk(b"IEND", b""))


def decode_png(data: bytes) -> np.ndarray:
    """PNG bytes as an (H, W, 3) uint8 image (greyscale repeated on the three channels)."""
    where = "PNG image"
    if data[:8] != _SIG:
        raise LogError(where, "not a PNG (bad signature)", "give the bytes of a logged frame")
    pos, idat, hdr = 8, [], None
    while pos + 8 <= len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            hdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + n
    if hdr is None:
        raise LogError(where, "no IHDR chunk", "give the bytes of a logged frame")
    w, h, depth, ctype, _, _, interlace = hdr
    if depth != 8 or ctype not in (0, 2) or interlace:
        raise LogError(where, f"bit depth {depth}, colour type {ctype}, interlace {interlace}",
                       "only 8-bit RGB or grey, not interlaced, PNGs are read")
    ch = 3 if ctype == 2 else 1
    try:
        raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8)
    except zlib.error as exc:
        raise LogError(where, f"damaged image data ({exc})") from None
    stride = w * ch
    if raw.size != h * (stride + 1):
        raise LogError(where, f"{raw.size} bytes of image data for {w} x {h}", "")
    rows = raw.reshape(h, stride + 1)
    out = np.zeros((h, stride), np.int32)
    prev = np.zeros(stride, np.int32)
    for i in range(h):
        f, line = rows[i, 0], rows[i, 1:].astype(np.int32)
        if f == 0:
            cur = line
        elif f == 2:
            cur = (line + prev) & 255
        else:  # 1 (sub), 3 (average), 4 (Paeth) depend on the row's own left pixels
            cur = np.zeros(stride, np.int32)
            for j in range(stride):
                a = cur[j - ch] if j >= ch else 0
                b = prev[j]
                c = prev[j - ch] if j >= ch else 0
                if f == 1:
                    pred = a
                elif f == 3:
                    pred = (a + b) // 2
                elif f == 4:
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                else:
                    raise LogError(where, f"unknown row filter {f}", "")
                cur[j] = (line[j] + pred) & 255
        out[i] = cur
        prev = cur
    img = out.astype(np.uint8).reshape(h, w, ch)
    return np.repeat(img, 3, axis=2) if ch == 1 else img
