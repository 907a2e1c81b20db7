"""`drone reference-server`: RSE's keyboard reference-value server, for people without RSE's
tools: a drone (`drone fly --reference HOST:PORT`, or the real one) connects, each key sends
the new reference (drone.reference)."""

from __future__ import annotations

import sys

NAME = "reference-server"
HELP = ("serve live references to a flight from the keyboard, as RSE's ReferenceValueServer: "
        "w/s pitch, a/d roll (0.05 rad), j/l yaw (0.2 rad), i/k altitude 0.2 m, y/h 0.6 m, "
        "r level, e exit")


def add_arguments(p) -> None:
    from drone.reference import PORT

    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only; 0.0.0.0 "
                   "for a real drone on the network)")
    p.add_argument("--port", type=int, default=PORT, help=f"TCP port (default {PORT}, RSE's; 0: any free one, printed)")
    p.add_argument("--wait", type=float, default=60.0, metavar="S",
                   help="give up when no drone connects within S seconds (default 60)")


def _keys(stream):
    """Keys one at a time: raw (no Enter needed) from a terminal, else the stream's characters."""
    if not stream.isatty():
        while True:
            ch = stream.read(1)
            if not ch:
                return
            yield ch
    import termios
    import tty

    fd = stream.fileno()
    old = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        while True:
            ch = stream.read(1)
            if not ch:
                return
            yield ch
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


def run(args) -> int:
    from drone.errors import ConfigError
    from drone.reference import ReferenceServer

    if not 0 <= args.port < 65536:
        raise ConfigError("--port", f"{args.port} is not a TCP port",
                          "give 1..65535 (0: any free)")
    if not args.wait > 0:
        raise ConfigError("--wait", f"{args.wait} s is not a positive time", "e.g. --wait 60")
    server = ReferenceServer(args.host, args.port)
    try:
        host, port = server.address[:2]
        print(f"waiting for a drone on {host}:{port} (drone fly --reference {host}:{port})",
              flush=True)
        if not server.accept(args.wait):
            raise ConfigError("--wait", f"no drone connected within {args.wait:g} s",
                              "start the flight, or give a longer --wait")
        print("connected: w/s pitch, a/d roll, j/l yaw, i/k/y/h altitude, r level, e exit",
              flush=True)
        server.send(server.ref)
        for ch in _keys(sys.stdin):
            ref = server.key(ch)
            if ch in "wsadjlikyhre":
                print(f"run {ref.run} pitch {ref.pitch_rad:+.2f} roll {ref.roll_rad:+.2f} "
                      f"yaw {ref.yaw_rad:+.2f} rad, alt {ref.alt_m:.2f} m", flush=True)
            if ref.run == 0:
                break
        else:  # the input ended: stop the drone as 'e' would
            server.key("e")
    except (BrokenPipeError, ConnectionResetError):
        print("the drone closed the connection", flush=True)
    finally:
        server.close()
    return 0
