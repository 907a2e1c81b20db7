"""`drone replay LOG.mcap [--rrd OUT.rrd] [--spawn]`: a Rerun recording of a flight log."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from drone.errors import LogError

NAME = "replay"
HELP = "build a Rerun recording (.rrd) of a flight log; --spawn opens the viewer"


def add_arguments(p) -> None:
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("--rrd", default=None, metavar="OUT.rrd",
                   help="recording to write (default: the log's name with .rrd)")
    p.add_argument("--spawn", action="store_true", help="open the Rerun viewer on it")


def rerun_binary() -> str:
    here = Path(sys.executable).parent / "rerun"
    found = str(here) if here.exists() else shutil.which("rerun")
    if not found:
        raise LogError("rerun", "viewer binary not found", "pip install rerun-sdk")
    return found


def run(args) -> int:
    from drone.outputs import output_file
    from drone.replay import default_rrd_path, replay

    rrd = output_file(args.rrd or default_rrd_path(args.log), "--rrd", suffixes=(".rrd",))
    res = replay(args.log, rrd)
    print(f"{res.rrd_path}: {res.parts} parts ({res.spinners} propellers spinning), "
          f"{res.samples} scope samples; read {res.read_s:.2f} s, converted {res.convert_s:.2f} s"
          + ("" if res.pose_topic == "/truth/pose" else
             f"; pose from {res.pose_topic} (the log has no ground truth)"))
    if args.spawn:
        subprocess.Popen([rerun_binary(), str(res.rrd_path)], start_new_session=True)
    else:
        print(f"open with: {rerun_binary()} {res.rrd_path}")
    return 0
