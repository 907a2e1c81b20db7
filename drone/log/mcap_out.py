"""A minimal MCAP writer that takes whole pre-encoded chunks (the `mcap` library's `Writer` adds
one message per Python call, which is too slow for 100x-real-time flights).

Records are serialized with the `mcap` library's record classes; only the bulk parts (chunk
contents, message indexes) are built with numpy. The layout follows `mcap.writer.Writer`:
magic, Header, Schema/Channel/Metadata/Attachment records and Chunks each followed by their
Message Index records, DataEnd, then the summary (schemas, channels, statistics, chunk,
attachment and metadata indexes, summary offsets), Footer, magic.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
import struct
import zlib
from pathlib import Path

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd,
                          Footer, Header, Metadata, MetadataIndex, Schema, Statistics,
                          SummaryOffset)
from mcap.writer import MCAP0_MAGIC
from mcap.writer import __version__ as MCAP_VERSION

from drone.errors import LogError

ZSTD_LEVEL = 1  # fastest; on these records it also compresses as well as 3


class McapOut:
    """Append-only MCAP file; every `add_*` call leaves complete records in the OS's hands after
    `flush()`, so a killed process leaves a file whose complete records can be recovered.

    The file is locked (`flock`) while it is written: a second writer of the same path gets a
    LogError before it touches the file. The header is written and flushed at once, so a path
    that cannot take data (a full disk, /dev/full) fails here, before the flight starts. Any
    write error becomes a LogError; after one, nothing more is written (`close` only releases
    the file), so what was flushed before stays recoverable."""

    def __init__(self, path: str | Path, library: str) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # no O_TRUNC yet: truncating before the lock would wipe another writer's log
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666)
        except OSError as exc:
            raise LogError(self.path, f"cannot write the log: {exc.strerror}",
                           "choose a writable path") from None
        self._fd: int | None = fd
        self._regular = stat.S_ISREG(os.fstat(fd).st_mode)  # not /dev/null, /dev/full, a FIFO
        try:
            if self._regular:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                os.close(fd)
                raise LogError(self.path, "is being written by another flight right now",
                               "give this flight another --log path") from None
            # a file system without locks (ENOLCK, EOPNOTSUPP, ...): write unlocked
        self.failed: LogError | None = None  # the write error that stopped this file
        self._buf = bytearray()  # records not yet handed to the OS
        if self._regular:
            os.ftruncate(fd, 0)
        self._pos = 0
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._zstd = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
        self._raw(MCAP0_MAGIC)
        self._record(Header(profile="", library=f"{library}; mcap-python {MCAP_VERSION}"))
        # True while the file holds no flight data: a write error then removes it and names no
        # recovery; the owner clears it once data starts (FlightRecorder, after its set-up).
        self.opening = True
        try:
            self.flush()  # a path that takes no data fails now, not at the first flush
        except LogError:
            self.discard()
            raise

    def _raw(self, data: bytes) -> None:
        self._buf += data
        self._pos += len(data)

    def _sys_write(self, data: memoryview) -> int:
        """One write(2) of the file (a seam for tests that fill the disk)."""
        return os.write(self._fd, data)

    def _write_error(self, exc: OSError) -> LogError:
        full = exc.errno in (errno.ENOSPC, errno.EDQUOT)
        if self.opening:  # nothing of a flight is lost: the file is removed
            if full:
                return LogError(self.path, "no space left to write the log",
                                "free space or write it elsewhere")
            return LogError(self.path, f"cannot write the log: {exc.strerror}",
                            "choose a writable path")
        recover = f"`drone log recover {self.path} FIXED.mcap` keeps what was written"
        if full:
            return LogError(self.path, f"disk full after {self.written} bytes of the log",
                            f"free space, then {recover}")
        return LogError(self.path, f"writing the log failed after {self.written} bytes: "
                        f"{exc.strerror}", f"check the disk, then {recover}")

    @property
    def written(self) -> int:
        """Bytes handed to the OS so far."""
        return self._pos - len(self._buf)

    def _record(self, record) -> tuple[int, int]:
        b = RecordBuilder()
        record.write(b)
        data = b.end()
        start = self._pos
        self._raw(data)
        return start, len(data)

    def add_schema(self, name: str, encoding: str, data: bytes, schema_id: int = 0) -> int:
        sid = schema_id or max((s.id for s in self._schemas), default=0) + 1
        schema = Schema(id=sid, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._record(schema)
        return schema.id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str], channel_id: int = 0) -> int:
        cid = channel_id or max((c.id for c in self._channels), default=0) + 1
        channel = Channel(id=cid, topic=topic, schema_id=schema_id,
                          message_encoding=message_encoding, metadata=dict(metadata))
        self._channels.append(channel)
        self._counts[channel.id] = 0
        self._record(channel)
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        start, length = self._record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=start, length=length, name=name))

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0) -> None:
        att = Attachment(create_time=0, log_time=log_time, name=name, media_type=media_type,
                         data=bytes(data))
        start, length = self._record(att)
        self._attachment_indexes.append(AttachmentIndex(
            offset=start, length=length, create_time=0, log_time=log_time,
            data_size=len(att.data), name=name, media_type=media_type))

    def add_chunk(self, records: bytes, channel_ids: np.ndarray, log_ns: np.ndarray,
                  offsets: np.ndarray) -> None:
        """One compressed chunk of Message records. `channel_ids`, `log_ns`, `offsets` (offset of
        each record inside `records`) describe the messages, for the indexes and statistics."""
        if len(log_ns) == 0:
            return
        t0, t1 = int(log_ns.min()), int(log_ns.max())
        compressed = self._zstd.compress(records)
        chunk = Chunk(compression="zstd", data=compressed, message_start_time=t0,
                      message_end_time=t1, uncompressed_crc=zlib.crc32(records),
                      uncompressed_size=len(records))
        start, length = self._record(chunk)
        index_start = self._pos
        index_offsets: dict[int, int] = {}
        one = bool(np.all(channel_ids == channel_ids[0]))
        for cid in (channel_ids[:1] if one else np.unique(channel_ids)):
            sel = channel_ids == cid
            pairs = np.empty((int(sel.sum()), 2), dtype="<u8")
            pairs[:, 0] = log_ns[sel]
            pairs[:, 1] = offsets[sel]
            body = pairs.tobytes()
            index_offsets[int(cid)] = self._pos
            self._raw(struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + len(body), int(cid),
                                  len(body)) + body)
            self._counts[int(cid)] = self._counts.get(int(cid), 0) + int(sel.sum())
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=start,
            chunk_length=length, message_index_offsets=index_offsets,
            message_index_length=self._pos - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(records)))
        self._start_ns = t0 if self._start_ns is None else min(self._start_ns, t0)
        self._end_ns = max(self._end_ns, t1)

    def flush(self) -> None:
        """Hand every complete record to the OS (survives SIGKILL; not fsync). Raises the
        LogError of a failed write (and keeps raising it: the file takes nothing more)."""
        if self.failed is not None:
            raise self.failed
        data, self._buf = self._buf, bytearray()
        view, done = memoryview(data), 0
        try:
            while done < len(data):
                done += self._sys_write(view[done:])
        except OSError as exc:
            self._buf = data[done:]  # never written (the file takes nothing more)
            self.failed = self._write_error(exc)
            raise self.failed from None

    def discard(self) -> None:
        """Stop without writing anything more and remove the file (a path that failed at open,
        or a recovered file that could not be finished)."""
        self._release()
        if self._regular:
            self.path.unlink(missing_ok=True)

    def _release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # also drops the lock
            self._fd = None

    @property
    def closed(self) -> bool:
        return self._fd is None

    def close(self) -> Path:
        """Write DataEnd, the summary and the footer. After a write error only releases the
        file (what was flushed stays for `drone log recover`) and raises nothing new."""
        if self._fd is None:
            return self.path
        if self.failed is not None:
            self._release()
            return self.path
        self._record(DataEnd(data_section_crc=0))
        summary_start = self._pos
        b = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records) -> None:
            g0 = b.count
            for r in records:
                r.write(b)
            if b.count > g0:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + g0,
                                             group_length=b.count - g0))

        stats = Statistics(
            attachment_count=len(self._attachment_indexes), channel_count=len(self._channels),
            channel_message_counts=dict(self._counts), chunk_count=len(self._chunk_indexes),
            message_count=sum(self._counts.values()), message_end_time=self._end_ns,
            message_start_time=self._start_ns or 0, metadata_count=len(self._metadata_indexes),
            schema_count=len(self._schemas))
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + b.count
        for o in offsets:
            o.write(b)
        summary = b.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start), crc)
        self._raw(summary)
        self._record(Footer(summary_start=summary_start, summary_offset_start=offset_start,
                            summary_crc=crc))
        self._raw(MCAP0_MAGIC)
        try:
            self.flush()
        finally:
            self._release()
        return self.path
