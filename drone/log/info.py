"""`drone log info`: topics, message counts, duration and metadata of a log, as text."""

from __future__ import annotations

import json
from pathlib import Path

from drone.log.reader import FlightLog, read_log


def describe(log: FlightLog) -> str:
    lines = [f"{log.path}: {log.condition}, log schema v{log.schema_version}, {log.library}"]
    if not log.complete:
        lines.append(log.stopped)  # one line: what is wrong, and `drone log recover`
    lines += [f"duration {log.duration_s:.3f} s (sim time), "
             f"{sum(log.count(t) for t in log.topics)} messages"]
    width = max((len(t) for t in log.topics), default=10)
    for name, cols in log.topics.items():
        n = log.count(name)
        decl = log.declarations.get(name)
        fields = ", ".join(f"{f.name} [{f.unit}]" if f.unit else f.name
                           for f in decl.fields) if decl else ""
        rate = ""
        if n > 1 and (decl is None or decl.kind != "events"):  # events come when they happen
            span = cols["t_s"][-1] - cols["t_s"][0]
            rate = f"{(n - 1) / span:7.1f} Hz" if span > 0 else ""
        lines.append(f"  {name:<{width}} {n:8d} msgs {rate:>10}  {fields}")
    lines.append("attachments: " + (", ".join(f"{n} ({len(d)} B, {m})"
                                              for n, d, m in log.attachments) or "none"))
    lines.append("metadata:")
    for key, value in log.metadata.items():
        text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
        if len(text) > 200:
            text = text[:197] + "..."
        lines.append(f"  {key}: {text}")
    return "\n".join(lines)


def info(path: str | Path) -> str:
    return describe(read_log(path))
