"""Rewrite every complete, undamaged record of a truncated or damaged log into a valid, indexed
MCAP: metadata, attachments, schemas, channels and every chunk that checks out (the scan
resynchronises after a damaged stretch, see `drone.log.mcap_in`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from drone import __version__
from drone.errors import LogError
from drone.log.mcap_in import scan
from drone.log.mcap_out import McapOut
from drone.log.meta import METADATA_NAME


@dataclass(frozen=True)
class Recovery:
    source: Path
    target: Path
    messages: int  # messages kept
    chunks: int  # complete chunks kept
    end_s: float  # log time of the last kept message
    was_complete: bool  # the source was complete and undamaged
    dropped_bytes: int  # bytes of the source's data section not kept (damaged or cut)
    stopped: str  # what was wrong with the source, "" if it was intact
    skipped: list = field(default_factory=list)  # (start, end, why) of each damaged stretch
    has_metadata: bool = True  # the source's drone metadata record survived
    lost_messages: int = 0  # messages of the damaged chunks, as far as their indexes tell

    def summary(self) -> str:
        state = "complete" if self.was_complete else self.stopped
        text = (f"{self.source} ({state}) -> {self.target}: kept {self.messages} messages in "
                f"{self.chunks} chunks up to t = {self.end_s:.3f} s, dropped "
                f"{self.dropped_bytes} bytes")
        if self.skipped:
            where = [f"bytes {a}-{b}" for a, b, _ in self.skipped[:5]]
            if len(self.skipped) > 5:
                where.append("...")
            lost = f"; at least {self.lost_messages} messages lost" if self.lost_messages else ""
            text += f" ({len(self.skipped)} damaged stretch(es) skipped: {', '.join(where)}{lost})"
        if not self.has_metadata:
            text += f"; the '{METADATA_NAME}' metadata record was lost, so `drone log info` " \
                    "and replay will not accept the result"
        return text


def recover(source: str | Path, target: str | Path) -> Recovery:
    """Rebuild `source` into `target`. LogError (and no `target`) when nothing is salvageable."""
    source, target = Path(source), Path(target)
    if source.resolve() == target.resolve():
        raise LogError(target, "is the file being recovered", "write to a new file")
    contents = scan(source)
    messages = sum(len(c.log_ns) for c in contents.chunks)
    if messages == 0:
        raise LogError(source, "nothing could be recovered: no complete message survives"
                       + (f" ({contents.state})" if contents.state else ""),
                       "the flight wrote no data before it stopped; fly again")
    was = contents.header.library if contents.header else "unknown"
    out = McapOut(target, f"drone {__version__} recover; was {was.split('; mcap-python')[0]}")
    try:
        for s in contents.schemas.values():
            out.add_schema(s.name, s.encoding, s.data, schema_id=s.id)
        for c in contents.channels.values():
            out.add_channel(c.topic, c.message_encoding, c.schema_id, c.metadata, channel_id=c.id)
        for m in contents.metadata:
            out.add_metadata(m.name, m.metadata)
        for a in contents.attachments:
            out.add_attachment(a.name, a.media_type, a.data, log_time=a.log_time)
        end_ns = 0
        for chunk in contents.chunks:
            out.add_chunk(chunk.data, chunk.channel, chunk.log_ns, chunk.offset)
            out.flush()
            if len(chunk.log_ns):
                end_ns = max(end_ns, int(chunk.log_ns.max()))
        out.close()
    except BaseException:
        out.discard()  # no partial recovered file
        raise
    size = source.stat().st_size
    if contents.complete:
        dropped = sum(b - a for a, b, _ in contents.skipped)
    else:
        dropped = size - contents.kept_bytes + sum(b - a for a, b, _ in contents.skipped)
    return Recovery(source, target, messages, len(contents.chunks), end_ns / 1e9,
                    contents.intact, dropped, contents.state, list(contents.skipped),
                    any(m.name == METADATA_NAME for m in contents.metadata),
                    contents.lost_messages)
