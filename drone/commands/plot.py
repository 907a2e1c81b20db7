"""`drone plot LOG.mcap [-o OUT.png]`: acceleration, gyro, height and motor commands."""

from __future__ import annotations

NAME = "plot"
HELP = "plot acceleration, gyro, height and motor commands of a flight log (PNG)"


def add_arguments(p) -> None:
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("-o", "--out", default=None, metavar="OUT.png",
                   help="figure to write (default: the log's name with .png)")


def run(args) -> int:
    from drone.outputs import output_file
    from drone.plot import SUFFIXES, default_out, plot

    out = output_file(args.out or default_out(args.log), "-o", suffixes=SUFFIXES)
    print(plot(args.log, out))
    return 0
