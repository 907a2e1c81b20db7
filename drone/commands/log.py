"""`drone log info LOG.mcap` and `drone log recover BROKEN.mcap FIXED.mcap`."""

from __future__ import annotations

NAME = "log"
HELP = "inspect a flight log (info) or rebuild a truncated one (recover)"


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    info = sub.add_parser("info", help="topics, message counts, duration and metadata")
    info.add_argument("log", metavar="LOG.mcap")
    rec = sub.add_parser("recover", help="rewrite every complete record of a truncated log "
                         "into a valid file")
    rec.add_argument("broken", metavar="BROKEN.mcap")
    rec.add_argument("fixed", metavar="FIXED.mcap")


def run(args) -> int:
    if args.log_command == "info":
        from drone.log.info import info

        print(info(args.log))
        return 0
    from drone.log.recover import recover

    print(recover(args.broken, args.fixed).summary())
    return 0
