"""Read a flight log (complete or truncated) into numpy arrays.

`read(path)` -> {topic: {"t_s": ..., field: ...}}; `read_log(path)` -> FlightLog with the
metadata, attachments and counts too. Messages in our fixed layout decode in bulk; anything else
(another writer's canonical protobuf) decodes through the protobuf library and the file's schema.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drone.errors import LogError
from drone.log import schemas, wire
from drone.log.mcap_in import Contents, scan
from drone.log.meta import METADATA_NAME, decode_metadata, topic_from_channel
from drone.log.topics import TOPICS, Topic


@dataclass
class FlightLog:
    path: Path
    topics: dict[str, dict[str, np.ndarray]]  # "t_s" (s) plus each field
    declarations: dict[str, Topic]  # field names and units of each topic
    metadata: dict  # as given to FlightRecorder
    schema_version: int
    attachments: list[tuple[str, bytes, str]]  # (name, data, media_type)
    complete: bool  # False: truncated or damaged (read every complete, undamaged record)
    stopped: str  # what is wrong with the file, one line naming the fix; "" if complete
    library: str = ""
    condition: str = "complete"  # complete | damaged | truncated | incomplete
    extra: dict[str, dict[str, str]] = field(default_factory=dict)  # other metadata records

    def count(self, topic: str) -> int:
        return len(self.topics.get(topic, {}).get("t_s", ()))

    @property
    def duration_s(self) -> float:
        ends = [c["t_s"][-1] for c in self.topics.values() if len(c["t_s"])]
        starts = [c["t_s"][0] for c in self.topics.values() if len(c["t_s"])]
        return float(max(ends) - min(starts)) if ends else 0.0

    def require(self, topics, needed_by: str) -> None:
        """LogError naming the file and the first topic without messages."""
        for name in topics:
            if self.count(name) == 0:
                raise LogError(self.path, f"no messages on {name}, which {needed_by} needs",
                               "record it in the flight loop"
                               + ("" if self.complete else f"; the log is {self.condition}"))


def _decode_topic(topic: Topic, cls, pieces: list[tuple[bytes, np.ndarray, np.ndarray]]):
    """pieces: (chunk data, record offsets, record lengths) -> (t_ns, values)."""
    layout = wire.layout_for(topic)
    ts, vals = [], []
    for data, off, length in pieces:
        if len(off) == 0:
            continue
        contiguous = np.all(length == length[0]) and np.all(np.diff(off) == length[0]) \
            if len(off) > 1 else True
        blob = data[off[0]:off[-1] + length[-1]] if contiguous else \
            b"".join(data[o:o + n] for o, n in zip(off.tolist(), length.tolist()))
        got = wire.decode_records(layout, blob) if layout is not None else None
        if got is None:  # not our layout: one message at a time through protobuf
            t, v = [], []
            for o, n in zip(off.tolist(), length.tolist()):
                rec = data[o:o + n]
                t.append(int.from_bytes(rec[15:23], "little"))
                v.append(schemas.decode_generic(cls, topic, rec[wire.RECORD_HEADER:]))
            got = np.array(t, dtype=np.uint64), np.array(v, dtype=np.float64).reshape(
                len(t), len(topic.fields))
        ts.append(got[0])
        vals.append(got[1])
    if not ts:
        return np.empty(0, dtype=np.uint64), np.empty((0, len(topic.fields)))
    t_ns, values = np.concatenate(ts), np.concatenate(vals)
    order = np.argsort(t_ns, kind="stable")
    return t_ns[order], values[order]


def _columns(topic: Topic, t_ns: np.ndarray, values: np.ndarray) -> dict[str, np.ndarray]:
    cols = {"t_s": t_ns.astype(np.float64) / 1e9}
    for i, name in enumerate(topic.field_names):
        cols[name] = values[:, i].copy()
    return cols


def _events(cls, pieces) -> dict[str, np.ndarray]:
    rows = []
    for data, off, length in pieces:
        for o, n in zip(off.tolist(), length.tolist()):
            rec = data[o:o + n]
            level, text = schemas.decode_event(cls, rec[wire.RECORD_HEADER:])
            rows.append((int.from_bytes(rec[15:23], "little"), level, text))
    rows.sort(key=lambda r: r[0])
    return {"t_s": np.array([r[0] / 1e9 for r in rows], dtype=np.float64),
            "level": np.array([r[1] for r in rows], dtype=object),
            "text": np.array([r[2] for r in rows], dtype=object)}


def _images(cls, pieces) -> dict[str, np.ndarray]:
    """An image topic: "t_s", "format" ("png") and "data" (the compressed bytes;
    drone.log.images.decode_png gives the (H, W, 3) pixels)."""
    from drone.log.writer import image_columns

    frames = []
    for data, off, length in pieces:
        for o, n in zip(off.tolist(), length.tolist()):
            rec = data[o:o + n]
            fmt, img = schemas.decode_image(cls, rec[wire.RECORD_HEADER:])
            frames.append((int.from_bytes(rec[15:23], "little") / 1e9, fmt, img))
    return image_columns(frames)


def _state(contents: Contents) -> str:
    if contents.intact:
        return ""
    return (f"{contents.state}; `drone log recover {contents.path} FIXED.mcap` rebuilds a "
            "valid file of everything readable")


def decode_contents(contents: Contents) -> FlightLog:
    path = contents.path
    raw_meta = next((m.metadata for m in contents.metadata if m.name == METADATA_NAME), None)
    if raw_meta is None:
        raise LogError(path, f"no '{METADATA_NAME}' metadata record: not a drone flight log"
                       + ("" if contents.intact else f" ({_state(contents)})"),
                       "give a log written by `drone fly`")
    version, metadata = decode_metadata(path, raw_meta)
    pieces: dict[int, list] = {}
    for chunk in contents.chunks:
        for cid in np.unique(chunk.channel):
            sel = chunk.channel == cid
            pieces.setdefault(int(cid), []).append((chunk.data, chunk.offset[sel],
                                                    chunk.length[sel]))
    topics, decls = {}, {}
    for cid, ch in sorted(contents.channels.items()):
        schema = contents.schemas.get(ch.schema_id)
        if schema is None or schema.encoding != "protobuf" or ch.message_encoding != "protobuf":
            continue
        topic = topic_from_channel(ch.topic, schema.name, ch.metadata, TOPICS.get(ch.topic))
        if topic is None:
            continue
        try:
            cls = schemas.message_class(schema.name, schema.data)
        except Exception as exc:  # noqa: BLE001 - a broken schema is a broken log
            raise LogError(path, f"schema {schema.name} of {ch.topic} is unreadable ({exc})"
                           ) from None
        decls[ch.topic] = topic
        if topic.kind == "events":
            topics[ch.topic] = _events(cls, pieces.get(cid, []))
        elif topic.kind == "image":
            topics[ch.topic] = _images(cls, pieces.get(cid, []))
        else:
            topics[ch.topic] = _columns(topic, *_decode_topic(topic, cls, pieces.get(cid, [])))
    extra = {m.name: dict(m.metadata) for m in contents.metadata if m.name != METADATA_NAME}
    return FlightLog(path=path, topics=topics, declarations=decls, metadata=metadata,
                     schema_version=version,
                     attachments=[(a.name, a.data, a.media_type) for a in contents.attachments],
                     complete=contents.intact, stopped=_state(contents),
                     library=contents.header.library if contents.header else "", extra=extra,
                     condition=contents.condition)


def read_log(path: str | Path) -> FlightLog:
    """The whole log: arrays, declarations, metadata, attachments. Truncated logs read up to the
    last complete record (`complete` is then False)."""
    return decode_contents(scan(path))


def read(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Every topic as numpy arrays: "t_s" (s, sim time) plus one array per field."""
    return read_log(path).topics
