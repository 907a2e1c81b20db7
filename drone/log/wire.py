"""Protobuf schemas and the vectorised wire encoding of MCAP message records.

Every message on a topic has one fixed byte layout, so a block of N messages is encoded (and
decoded) with numpy in one go rather than one Python call per message:

- a flat `drone.log.X` message of n doubles numbered 1..n is, in protobuf's wire format, the tag
  varint `(k << 3) | 1` followed by the little-endian double, for k = 1..n. All fields are always
  written (proto3 readers accept explicit zeros).
- foxglove.PoseInFrame / FrameTransform: nested messages of doubles plus a Timestamp whose two
  varints are written padded to 5 bytes (a valid, non-minimal varint encoding, which protobuf
  parsers accept), so that the size does not depend on the time.

An MCAP Message record is opcode 0x05, u64 length, u16 channel, u32 sequence, u64 log time,
u64 publish time, then the payload: 31 bytes of header before the payload.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drone.log.topics import Topic

RECORD_HEADER = 31  # bytes of an MCAP Message record before its payload
STAMP_BYTES = 5  # bytes of each padded Timestamp varint (seconds < 2**35)
_MESSAGE_OPCODE = 0x05


def _varint(v: int) -> bytes:
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        if v:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _double_tag(k: int) -> bytes:
    return _varint((k << 3) | 1)


def _len_field(k: int, payload: bytes) -> bytes:
    return _varint((k << 3) | 2) + _varint(len(payload)) + payload


@dataclass(frozen=True)
class Layout:
    """The fixed payload of one message: a template plus where the variable bytes go."""

    template: bytes  # payload with every value zero
    double_offsets: tuple[int, ...]  # payload offset of each field's 8 bytes, in field order
    stamp_offsets: tuple[int, ...] = ()  # payload offsets of the padded seconds and nanos varints

    @property
    def size(self) -> int:
        return len(self.template)

    def record_dtype(self) -> np.dtype:
        """numpy view of one whole MCAP Message record with this payload."""
        names = ["opcode", "length", "channel", "seq", "log", "pub"]
        formats = ["u1", "<u8", "<u2", "<u4", "<u8", "<u8"]
        offsets = [0, 1, 9, 11, 15, 23]
        for i, off in enumerate(self.double_offsets):
            names.append(f"v{i}")
            formats.append("<f8")
            offsets.append(RECORD_HEADER + off)
        for i, off in enumerate(self.stamp_offsets):
            names.append(f"s{i}")
            formats.append(("u1", (STAMP_BYTES,)))
            offsets.append(RECORD_HEADER + off)
        return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                         "itemsize": RECORD_HEADER + self.size})

    def const_mask(self) -> np.ndarray:
        """Payload bytes that never change (tags, lengths, frame names)."""
        mask = np.ones(self.size, dtype=bool)
        for off in self.double_offsets:
            mask[off:off + 8] = False
        for off in self.stamp_offsets:
            mask[off:off + STAMP_BYTES] = False
        return mask


def doubles_layout(n: int) -> Layout:
    parts, offsets, pos = [], [], 0
    for k in range(1, n + 1):
        tag = _double_tag(k)
        parts.append(tag + bytes(8))
        offsets.append(pos + len(tag))
        pos += len(tag) + 8
    return Layout(b"".join(parts), tuple(offsets))


def _padded_stamp() -> bytes:
    # Timestamp { int64 seconds = 1; int32 nanos = 2; } with 5-byte varints.
    pad = bytes([0x80] * (STAMP_BYTES - 1) + [0x00])
    return b"\x08" + pad + b"\x10" + pad


def _nested_doubles(n: int) -> bytes:
    return doubles_layout(n).template


def _pose_like(frame_fields: list[tuple[int, bytes]], vec_field: int, quat_field: int,
               nest_pose: bool) -> Layout:
    """Build PoseInFrame (nest_pose) or FrameTransform and find the variable bytes."""
    stamp = _padded_stamp()
    vec = _nested_doubles(3)  # Vector3 x, y, z
    quat = _nested_doubles(4)  # Quaternion x, y, z, w
    head = _len_field(1, stamp)
    for k, text in frame_fields:
        head += _len_field(k, text)
    if nest_pose:
        inner_vec = _len_field(1, vec)
        body = _len_field(3, inner_vec + _len_field(2, quat))
        vec_at = len(head) + (len(body) - len(inner_vec) - len(_len_field(2, quat))) + \
            (len(inner_vec) - len(vec))
        quat_at = len(head) + len(body) - len(quat)
    else:
        v = _len_field(vec_field, vec)
        q = _len_field(quat_field, quat)
        body = v + q
        vec_at = len(head) + len(v) - len(vec)
        quat_at = len(head) + len(body) - len(quat)
    template = head + body
    vo = [vec_at + 1 + 9 * i for i in range(3)]  # 1-byte tags before each double
    qo = [quat_at + 1 + 9 * i for i in range(4)]
    # Field order of the topic: x, y, z, qw, qx, qy, qz; protobuf Quaternion is x, y, z, w.
    offsets = (vo[0], vo[1], vo[2], qo[3], qo[0], qo[1], qo[2])
    s0 = len(_varint((1 << 3) | 2)) + len(_varint(len(stamp)))
    return Layout(template, offsets, (s0 + 1, s0 + 2 + STAMP_BYTES))


def layout_for(topic: Topic) -> Layout | None:
    """The fixed layout of a topic's messages; None for /events (variable-length text)."""
    if topic.kind == "doubles":
        return doubles_layout(len(topic.fields))
    if topic.kind == "pose":
        return _pose_like([(2, b"world")], 0, 0, nest_pose=True)
    if topic.kind == "tf":
        return _pose_like([(2, b"world"), (3, b"drone")], 4, 5, nest_pose=False)
    return None


def _padded_varints(v: np.ndarray) -> np.ndarray:
    out = np.empty((len(v), STAMP_BYTES), dtype=np.uint8)
    for i in range(STAMP_BYTES):
        byte = (v >> np.uint64(7 * i)) & np.uint64(0x7F)
        out[:, i] = byte | np.uint64(0x80 if i < STAMP_BYTES - 1 else 0)
    return out


def encode_records(layout: Layout, channel_id: int, seq0: int, t_ns: np.ndarray,
                   values: np.ndarray) -> bytes:
    """N MCAP Message records: t_ns (N,) uint64 log times, values (N, n) float64."""
    n = len(t_ns)
    header = bytes([_MESSAGE_OPCODE]) + (22 + layout.size).to_bytes(8, "little") + \
        channel_id.to_bytes(2, "little")
    one = header + bytes(RECORD_HEADER - len(header)) + layout.template
    buf = bytearray(one * n)
    rec = np.frombuffer(buf, dtype=layout.record_dtype())
    rec["seq"] = (np.arange(n, dtype=np.uint64) + seq0).astype(np.uint32)
    rec["log"] = t_ns
    rec["pub"] = t_ns
    for i in range(len(layout.double_offsets)):
        rec[f"v{i}"] = values[:, i]
    if layout.stamp_offsets:
        rec["s0"] = _padded_varints(t_ns // np.uint64(1_000_000_000))
        rec["s1"] = _padded_varints(t_ns % np.uint64(1_000_000_000))
    return bytes(buf)


def decode_records(layout: Layout, data) -> tuple[np.ndarray, np.ndarray] | None:
    """Inverse of encode_records on contiguous records: (t_ns, values) or None if any record
    does not have exactly this layout (then decode with protobuf instead)."""
    dt = layout.record_dtype()
    if len(data) % dt.itemsize:
        return None
    rec = np.frombuffer(data, dtype=dt)
    raw = np.frombuffer(data, dtype=np.uint8).reshape(len(rec), dt.itemsize)
    payload = raw[:, RECORD_HEADER:]
    mask = layout.const_mask()
    tmpl = np.frombuffer(layout.template, dtype=np.uint8)
    if not (np.all(rec["opcode"] == _MESSAGE_OPCODE)
            and np.all(rec["length"] == 22 + layout.size)
            and np.array_equal(payload[:, mask], np.broadcast_to(tmpl[mask],
                                                                 (len(rec), int(mask.sum()))))):
        return None
    values = np.empty((len(rec), len(layout.double_offsets)), dtype=np.float64)
    for i in range(len(layout.double_offsets)):
        values[:, i] = rec[f"v{i}"]
    return rec["log"].astype(np.uint64), values
