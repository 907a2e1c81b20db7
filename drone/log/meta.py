"""What a log carries besides messages: the "drone" metadata record, channel metadata (units,
meaning) and the model attachments (MJCF and STL parts) that make a replay self-contained."""

from __future__ import annotations

import json
from pathlib import Path

from drone.errors import LogError
from drone.log.topics import LOG_SCHEMA_VERSION, Field, Topic

METADATA_NAME = "drone"
VERSION_KEY = "log_schema_version"
JSON_KEYS = "json_keys"  # comma-separated keys whose values are JSON, not plain strings

MEDIA_TYPES = {".xml": "application/xml", ".mjcf": "application/xml", ".stl": "model/stl",
               ".obj": "model/obj", ".csv": "text/csv", ".md": "text/markdown",
               ".json": "application/json", ".png": "image/png"}


def encode_metadata(metadata: dict) -> dict[str, str]:
    """Strings stay strings; anything else (numbers, dicts of gains, ...) is stored as JSON."""
    out: dict[str, str] = {}
    json_keys = []
    for key, value in metadata.items():
        key = str(key)
        if key in (VERSION_KEY, JSON_KEYS):
            raise LogError(f"metadata key {key!r}", "is reserved for the log format",
                           "rename it")
        if isinstance(value, str):
            out[key] = value
        else:
            try:
                out[key] = json.dumps(value, sort_keys=True, allow_nan=True)
            except TypeError as exc:
                raise LogError(f"metadata key {key!r}", f"value is not JSON-serialisable ({exc})",
                               "pass numbers, strings, lists or dicts") from None
            json_keys.append(key)
    out[VERSION_KEY] = str(LOG_SCHEMA_VERSION)
    out[JSON_KEYS] = ",".join(json_keys)
    return out


def decode_metadata(where: str | Path, raw: dict[str, str]) -> tuple[int, dict]:
    """(schema version, metadata as given to the recorder). Newer version -> LogError."""
    try:
        version = int(raw.get(VERSION_KEY, "0"))
    except ValueError:
        raise LogError(where, f"metadata {VERSION_KEY}={raw.get(VERSION_KEY)!r} is not a number"
                       ) from None
    if version > LOG_SCHEMA_VERSION:
        raise LogError(where, f"written with log schema version {version}, this reader knows "
                       f"up to {LOG_SCHEMA_VERSION}", "update the drone package")
    json_keys = {k for k in raw.get(JSON_KEYS, "").split(",") if k}
    out = {}
    for key, value in raw.items():
        if key in (VERSION_KEY, JSON_KEYS):
            continue
        out[key] = json.loads(value) if key in json_keys else value
    return version, out


def channel_metadata(topic: Topic) -> dict[str, str]:
    return {"description": topic.description, "kind": topic.kind,
            "fields": " ".join(f"{f.name}:{f.unit}" for f in topic.fields)}


def topic_from_channel(name: str, schema_name: str, meta: dict[str, str], fallback: Topic | None
                       ) -> Topic | None:
    """Rebuild a topic's declaration from its channel (so run-time topics read back by name)."""
    if "fields" in meta and "kind" in meta:
        fields = []
        for item in meta["fields"].split():
            fname, _, unit = item.partition(":")
            fields.append(Field(fname, unit))
        message = schema_name.removeprefix("drone.log.")
        return Topic(name, message, tuple(fields), meta.get("description", ""), meta["kind"])
    return fallback


def model_attachments(folder: str | Path, patterns=("*.xml", "**/*.stl", "**/*.STL")
                      ) -> list[tuple[str, bytes, str]]:
    """(name, data, media type) of a model folder's MJCF files and mesh parts, names relative to
    the folder ("rolling_spider.xml", "assets/frame.stl"), as FlightRecorder takes them."""
    folder = Path(folder)
    if not folder.is_dir():
        raise LogError(folder, "model folder not found", "give the folder holding the MJCF")
    seen: dict[str, Path] = {}
    for pattern in patterns:
        for p in sorted(folder.glob(pattern)):
            if p.is_file():
                seen.setdefault(p.relative_to(folder).as_posix(), p)
    if not any(name.endswith(".xml") for name in seen):
        raise LogError(folder, "no MJCF (.xml) file in the model folder",
                       "point at models/<name>/")
    return [(name, p.read_bytes(), MEDIA_TYPES.get(p.suffix.lower(), "application/octet-stream"))
            for name, p in sorted(seen.items())]
