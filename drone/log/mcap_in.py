"""Scan an MCAP file record by record, keeping every complete record, tolerant of truncation
and of damage.

The data section is walked from the start (the summary is not needed), so a file cut anywhere,
e.g. by a SIGKILL, yields everything complete before the cut. A damaged record (bad CRC, an
unknown opcode, a length running past the end) does not end the scan: it resynchronises on the
next record that validates (a chunk whose CRC matches, a schema, channel or metadata record
that parses exactly, ...) and notes the skipped bytes in `Contents.skipped`. Record contents are
parsed with the `mcap` library's record classes; chunk contents are indexed with numpy when the
chunk holds uniform message records (ours do) and walked record by record otherwise.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Header, Metadata, Schema
from mcap.writer import MCAP0_MAGIC

from drone.errors import LogError

_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQ")  # channel, sequence, log time
_CHUNK = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length


@dataclass
class ChunkData:
    """Decompressed records of one chunk and where its messages are."""

    data: bytes
    channel: np.ndarray  # u2, channel of each message
    log_ns: np.ndarray  # u8, log time of each message
    offset: np.ndarray  # i8, offset of each Message record in `data`
    length: np.ndarray  # i8, total length of each Message record (9-byte prefix included)


@dataclass
class Contents:
    path: Path
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    chunks: list[ChunkData] = field(default_factory=list)
    complete: bool = False  # DataEnd, footer and closing magic present
    stopped: str = ""  # why the scan stopped early ("" when the data section ended normally)
    kept_bytes: int = 0  # offset after the last complete record of the data section
    truncated_at: int | None = None  # file size, when the file ends inside the data section
    skipped: list[tuple[int, int, str]] = field(default_factory=list)  # damaged (start, end, why)
    lost_messages: int = 0  # messages of damaged chunks, from the message indexes that survive

    @property
    def intact(self) -> bool:
        """Complete and without damaged stretches: nothing of the file was lost."""
        return self.complete and not self.skipped

    @property
    def condition(self) -> str:
        """One word: complete, damaged, truncated or incomplete."""
        if self.skipped:
            return "damaged"
        if self.truncated_at is not None:
            return "truncated"
        return "complete" if self.complete else "incomplete"

    @property
    def state(self) -> str:
        """One line: what is wrong with the file ("" if intact), naming the fix."""
        parts = []
        if self.skipped:
            lost = sum(b - a for a, b, _ in self.skipped)
            first = self.skipped[0]
            msgs = f" (at least {self.lost_messages} messages)" if self.lost_messages else ""
            parts.append(f"DAMAGED: {len(self.skipped)} stretch(es), {lost} bytes{msgs} skipped, "
                         f"the first at bytes {first[0]}-{first[1]} ({first[2]})")
        if self.truncated_at is not None:
            parts.append(f"TRUNCATED at byte {self.truncated_at} ({self.stopped})")
        elif not self.complete:
            parts.append(f"INCOMPLETE ({self.stopped or 'no footer'})")
        return "; ".join(parts)


def _parse(cls, content) -> object:
    return cls.read(ReadDataStream(BytesIO(bytes(content))))


def _index_uniform(data: bytes) -> ChunkData | None:
    if len(data) < 9 + 22:
        return None
    op, ln = _REC.unpack_from(data, 0)
    size = 9 + ln
    if op != Opcode.MESSAGE or len(data) % size:
        return None
    n = len(data) // size
    dt = np.dtype({"names": ["op", "ln", "ch", "log"], "formats": ["u1", "<u8", "<u2", "<u8"],
                   "offsets": [0, 1, 9, 15], "itemsize": size})
    rec = np.frombuffer(data, dtype=dt)
    if not (np.all(rec["op"] == op) and np.all(rec["ln"] == ln)
            and np.all(rec["ch"] == rec["ch"][0])):
        return None
    return ChunkData(data, rec["ch"].astype(np.uint16), rec["log"].astype(np.uint64),
                     np.arange(n, dtype=np.int64) * size, np.full(n, size, dtype=np.int64))


def _index_walk(data: bytes, out: Contents) -> ChunkData:
    ch, log, off, length = [], [], [], []
    pos, end = 0, len(data)
    while pos + 9 <= end:
        op, ln = _REC.unpack_from(data, pos)
        if pos + 9 + ln > end:
            raise ValueError("record overruns its chunk")
        if op == Opcode.MESSAGE:
            c, _, t = _MSG.unpack_from(data, pos + 9)
            ch.append(c)
            log.append(t)
            off.append(pos)
            length.append(9 + ln)
        elif op == Opcode.SCHEMA:
            s = _parse(Schema, data[pos + 9:pos + 9 + ln])
            out.schemas[s.id] = s
        elif op == Opcode.CHANNEL:
            c = _parse(Channel, data[pos + 9:pos + 9 + ln])
            out.channels[c.id] = c
        pos += 9 + ln
    return ChunkData(data, np.array(ch, dtype=np.uint16), np.array(log, dtype=np.uint64),
                     np.array(off, dtype=np.int64), np.array(length, dtype=np.int64))


def _decompress(content: memoryview) -> bytes:
    t0, t1, usize, crc, clen = _CHUNK.unpack_from(content, 0)
    pos = _CHUNK.size
    compression = bytes(content[pos:pos + clen]).decode()
    pos += clen
    (dlen,) = struct.unpack_from("<Q", content, pos)
    pos += 8
    if pos + dlen > len(content):
        raise ValueError("chunk data overruns its record")
    raw = bytes(content[pos:pos + dlen])
    if compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(raw, max_output_size=usize)
    elif compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(raw)
    elif compression == "":
        data = raw
    else:
        raise ValueError(f"unknown compression {compression!r}")
    if len(data) != usize or (crc and zlib.crc32(data) != crc):
        raise ValueError("chunk CRC or size mismatch")
    return data


# Records a scan may resynchronise on after damage, each checked strictly by `_valid_at`. Not
# DataEnd (nine bytes that zero-filled data can imitate) nor the summary's records.
_RESYNC = {int(o) for o in (Opcode.HEADER, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.CHUNK,
                            Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT, Opcode.METADATA)}
_KNOWN = {int(o) for o in Opcode}
# record class, and the field that may not be empty (zeros parse as an empty record)
_ROUND_TRIP = {Opcode.HEADER: (Header, "library"), Opcode.SCHEMA: (Schema, "name"),
               Opcode.CHANNEL: (Channel, "topic"), Opcode.METADATA: (Metadata, "name"),
               Opcode.ATTACHMENT: (Attachment, "name")}
RESYNC_WINDOW = 1 << 20  # bytes examined per numpy pass while looking for the next record


def _valid_at(buf: bytes, pos: int, end: int) -> bool:
    """Whether a complete record that checks out starts at `pos`, followed by the end of the
    file or by the header of a record that fits in it (strict: used after damage)."""
    op, ln = _REC.unpack_from(buf, pos)
    nxt = pos + 9 + ln
    if op not in _RESYNC or nxt > end:
        return False
    if nxt < end:
        if nxt + 9 > end:
            return False
        op2, ln2 = _REC.unpack_from(buf, nxt)
        if op2 not in _KNOWN or nxt + 9 + ln2 > end:
            return False
    content = memoryview(buf)[pos + 9:nxt]
    try:
        if op == Opcode.CHUNK:
            if ln < _CHUNK.size + 8:
                return False
            clen = _CHUNK.unpack_from(content, 0)[4]
            if clen > 16:
                return False
            (dlen,) = struct.unpack_from("<Q", content, _CHUNK.size + clen)
            if _CHUNK.size + clen + 8 + dlen != ln:
                return False
            _decompress(content)  # size and CRC
            return True
        if op == Opcode.MESSAGE_INDEX:  # ours are never empty
            return ln > 6 and struct.unpack_from("<I", content, 2)[0] == ln - 6 \
                and (ln - 6) % 16 == 0
        cls, name = _ROUND_TRIP[op]
        record = _parse(cls, content)
        if not getattr(record, name):
            return False
        b = RecordBuilder()
        record.write(b)
        return b.end() == buf[pos:nxt]  # parses, and to exactly these bytes
    except Exception:  # noqa: BLE001 - anything that does not parse is not a record
        return False


def _resync(buf: bytes, start: int, end: int) -> int | None:
    """Offset of the next valid record at or after `start`, None if there is none."""
    pos = start
    while pos + 9 <= end:
        stop = min(end - 8, pos + RESYNC_WINDOW)
        window = np.frombuffer(buf, dtype=np.uint8, count=stop - pos, offset=pos)
        for i in np.flatnonzero((window >= 1) & (window <= 0x10)).tolist():
            if _valid_at(buf, pos + i, end):
                return pos + i
        pos = stop
    return None


def scan(path: str | Path) -> Contents:
    """Every complete, undamaged record of the file. Raises LogError if it is not an MCAP file
    at all."""
    path = Path(path)
    try:
        buf = path.read_bytes()
    except OSError as exc:
        raise LogError(path, f"cannot read: {exc.strerror}", "check the path") from None
    if not buf:
        raise LogError(path, "empty file, not an MCAP log",
                       "the flight wrote nothing; fly again")
    if buf[:8] != MCAP0_MAGIC:
        raise LogError(path, "not an MCAP file (bad magic bytes)", "give a .mcap flight log")
    out = Contents(path)
    view = memoryview(buf)
    pos, end = 8, len(buf)
    loose: list[bytes] = []
    orphan_index = False  # message indexes read now describe a chunk that was skipped
    while True:
        if pos + 9 > end:
            out.stopped = (f"the file ends at byte {end} inside a record header" if pos < end
                           else f"the file ends at byte {end} before the end of its data")
            out.truncated_at = end
            break
        op, ln = _REC.unpack_from(buf, pos)
        problem = ""
        if op not in _KNOWN:
            problem = f"unknown opcode 0x{op:02x}"
        elif pos + 9 + ln > end:
            problem = f"its length {ln} runs past the end of the file"
        else:
            content = view[pos + 9:pos + 9 + ln]
            try:
                if op == Opcode.CHUNK:
                    orphan_index = False
                    data = _decompress(content)
                    chunk = _index_uniform(data) or _index_walk(data, out)
                    out.chunks.append(chunk)
                elif op == Opcode.MESSAGE_INDEX:
                    if orphan_index:  # 2 B channel, 4 B length, 16 B per message
                        out.lost_messages += struct.unpack_from("<I", content, 2)[0] // 16
                elif op == Opcode.MESSAGE:
                    loose.append(bytes(view[pos:pos + 9 + ln]))
                elif op == Opcode.HEADER:
                    out.header = _parse(Header, content)
                elif op == Opcode.SCHEMA:
                    s = _parse(Schema, content)
                    out.schemas[s.id] = s
                elif op == Opcode.CHANNEL:
                    c = _parse(Channel, content)
                    out.channels[c.id] = c
                elif op == Opcode.METADATA:
                    out.metadata.append(_parse(Metadata, content))
                elif op == Opcode.ATTACHMENT:
                    a = _parse(Attachment, content)
                    (crc,) = struct.unpack_from("<I", content, len(content) - 4)
                    if crc and zlib.crc32(content[:-4]) != crc:
                        raise ValueError("attachment CRC mismatch")
                    out.attachments.append(a)
            except Exception as exc:  # noqa: BLE001 - a damaged record is skipped below
                problem = str(exc) or type(exc).__name__
        if problem:
            nxt = _resync(buf, pos + 1, end)
            if nxt is None:  # nothing valid follows: the file was cut (or is garbage) here
                out.stopped = f"record at byte {pos}: {problem}"
                out.truncated_at = end
                break
            out.skipped.append((pos, nxt, problem))
            orphan_index = True
            pos = nxt
            continue
        pos += 9 + ln
        out.kept_bytes = pos
        if op == Opcode.DATA_END:
            out.complete = buf[-8:] == MCAP0_MAGIC
            if not out.complete:  # the summary or footer is cut: every message is there
                out.stopped = "the summary after the data is cut; all data is intact"
                out.truncated_at = end
            break
    if loose:
        out.chunks.append(_index_walk(b"".join(loose), out))
    return out
