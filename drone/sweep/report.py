"""Campaign results: the summary (deterministic: no wall times), a rich table, JSON and a PNG plot."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np

from drone.sweep.envelope import VARIATIONS

# The drawn value plotted against the outcome for each variation
PLOT_KEYS = {"mass": "mass_scale", "inertia": "inertia_scale", "thrust": "thrust_scale",
             "motor_tau": "motor_tau_factor", "imu": "imu_noise_factor", "battery": "battery_soc",
             "wind": "wind_sigma_m_s", "weak_motor": "weak_motor_factor",
             "sonar_dropout": "sonar_dropout_prob"}


def _stats(values: list[float]) -> dict:
    v = np.array([x for x in values if x is not None], dtype=float)
    if not len(v):
        return {"n": 0, "median": None, "p95": None, "max": None}
    return {"n": int(len(v)), "median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
            "max": float(np.max(v))}


def summarize(records: list[dict]) -> dict:
    """Success rate, exit statuses, altitude RMS error and max tilt of the flights that flew."""
    n = len(records)
    ok = sum(r["success"] for r in records)
    flown = [r for r in records if r["flew"] and r["exit_status"] == "completed"]
    refused = [r for r in records if r["expected_status"] == "battery_low_at_takeoff"]
    return {
        "flights": n,
        "successes": ok,
        "success_rate": ok / n if n else math.nan,
        "correct_refusals": sum(r["success"] for r in refused),
        "expected_refusals": len(refused),
        "exit_statuses": dict(sorted(Counter(r["exit_status"] for r in records).items())),
        "altitude_rms_error_m": _stats([r.get("altitude_rms_error_m") for r in flown]),
        "max_tilt_deg": _stats([None if r.get("max_tilt_flying_rad") is None
                                else math.degrees(r["max_tilt_flying_rad"]) for r in flown]),
        "failures": [{"index": r["index"], "exit_status": r["exit_status"],
                      "expected_status": r["expected_status"], "draws": r["draws"]}
                     for r in records if not r["success"]],
    }


def table(summary: dict, title: str = "sweep"):
    """A rich Table of the summary (same summary -> same table)."""
    from rich.table import Table

    t = Table(title=title)
    t.add_column("figure")
    t.add_column("value", justify="right")
    s = summary
    t.add_row("flights", str(s["flights"]))
    t.add_row("success rate", f"{100 * s['success_rate']:.1f} % ({s['successes']}/{s['flights']})")
    t.add_row("correct takeoff refusals (battery < 50 %)",
              f"{s['correct_refusals']}/{s['expected_refusals']}")
    for status, count in s["exit_statuses"].items():
        t.add_row(f"exit {status}", str(count))
    for key, label, unit, scale in (("altitude_rms_error_m", "hover altitude RMS error", "mm", 1000.0),
                                    ("max_tilt_deg", "max tilt flying", "deg", 1.0)):
        st = s[key]
        if st["n"]:
            t.add_row(f"{label} median / p95 / max ({unit})",
                      " / ".join(f"{st[k] * scale:.2f}" for k in ("median", "p95", "max")))
    t.add_row("failed flights", ", ".join(str(f["index"]) for f in s["failures"][:20]) or "none")
    return t


def write_json(path: str | Path, config: dict, summary: dict, records: list[dict],
               timing: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"config": config, "summary": summary, "timing": timing or {}, "flights": records}
    path.write_text(json.dumps(doc, indent=1, default=_default, allow_nan=False))
    return path


def _default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    return str(o)


def plot(path: str | Path, records: list[dict], vary: tuple[str, ...], title: str = "sweep") -> Path:
    """One panel per variation (drawn value vs hover altitude RMS error, failures in red) and
    a bar chart of the exit statuses."""
    from drone.extras import require

    matplotlib = require("matplotlib", "drone sweep", "the sweep's figure")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [v.name for v in VARIATIONS if v.name in vary]
    panels = len(names) + 1
    cols = min(panels, 4)
    rows = math.ceil(panels / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.2 * rows), squeeze=False)
    flat = axes.ravel()
    for ax, name in zip(flat, names):
        key = PLOT_KEYS[name]
        for good, colour, label in ((True, "tab:blue", "success"), (False, "tab:red", "failure")):
            sel = [r for r in records if r["success"] is good and r.get("altitude_rms_error_m")
                   is not None and key in r["draws"]]
            ax.scatter([r["draws"][key] for r in sel],
                       [1000 * r["altitude_rms_error_m"] for r in sel], s=10, c=colour,
                       label=label)
        ax.set_xlabel(key)
        ax.set_ylabel("altitude RMS error (mm)")
        ax.grid(alpha=0.3)
    ax = flat[len(names)]
    counts = Counter(r["exit_status"] for r in records)
    ax.bar(range(len(counts)), list(counts.values()), color="tab:gray")
    ax.set_xticks(range(len(counts)), list(counts.keys()), rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("flights")
    ax.set_title("exit statuses")
    for extra in flat[panels:]:
        extra.set_visible(False)
    if names:
        flat[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
