"""Rewrite every complete record of a truncated (or complete) log into a valid, indexed MCAP."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from drone import __version__
from drone.errors import LogError
from drone.log.mcap_in import scan
from drone.log.mcap_out import McapOut


@dataclass(frozen=True)
class Recovery:
    source: Path
    target: Path
    messages: int  # messages kept
    chunks: int  # complete chunks kept
    end_s: float  # log time of the last kept message
    was_complete: bool  # the source already had its summary and footer
    dropped_bytes: int  # bytes after the last complete record of the data section
    stopped: str  # why reading stopped, "" if the source was complete

    def summary(self) -> str:
        state = "complete" if self.was_complete else f"truncated: {self.stopped}"
        return (f"{self.source} ({state}) -> {self.target}: kept {self.messages} messages in "
                f"{self.chunks} chunks up to t = {self.end_s:.3f} s, dropped "
                f"{self.dropped_bytes} bytes")


def recover(source: str | Path, target: str | Path) -> Recovery:
    source, target = Path(source), Path(target)
    if source.resolve() == target.resolve():
        raise LogError(target, "is the file being recovered", "write to a new file")
    contents = scan(source)
    out = McapOut(target, f"drone {__version__} recover; was "
                  f"{contents.header.library if contents.header else 'unknown'}")
    for s in contents.schemas.values():
        out.add_schema(s.name, s.encoding, s.data, schema_id=s.id)
    for c in contents.channels.values():
        out.add_channel(c.topic, c.message_encoding, c.schema_id, c.metadata, channel_id=c.id)
    for m in contents.metadata:
        out.add_metadata(m.name, m.metadata)
    for a in contents.attachments:
        out.add_attachment(a.name, a.media_type, a.data, log_time=a.log_time)
    messages, end_ns = 0, 0
    for chunk in contents.chunks:
        out.add_chunk(chunk.data, chunk.channel, chunk.log_ns, chunk.offset)
        messages += len(chunk.log_ns)
        if len(chunk.log_ns):
            end_ns = max(end_ns, int(chunk.log_ns.max()))
    out.close()
    size = source.stat().st_size
    dropped = 0 if contents.complete else size - contents.kept_bytes
    return Recovery(source, target, messages, len(contents.chunks), end_ns / 1e9,
                    contents.complete, dropped, contents.stopped)
