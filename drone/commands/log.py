"""`drone log info LOG.mcap`, `drone log recover BROKEN.mcap FIXED.mcap`,
`drone log import FILE.mat OUT.mcap` (a real RSE flight) and `drone log stats LOG.mcap`."""

from __future__ import annotations

NAME = "log"
HELP = ("inspect a flight log (info), rebuild a truncated one (recover), import a real flight "
        "(import) or print its hover statistics (stats)")


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    info = sub.add_parser("info", help="topics, message counts, duration and metadata")
    info.add_argument("log", metavar="LOG.mcap")
    rec = sub.add_parser("recover", help="rewrite every complete record of a truncated log "
                         "into a valid file")
    rec.add_argument("broken", metavar="BROKEN.mcap")
    rec.add_argument("fixed", metavar="FIXED.mcap")
    imp = sub.add_parser("import", help="convert a real flight's RSdata.mat (MIT "
                         "RollingSpiderEdu firmware) into a log with the simulator's topics")
    imp.add_argument("mat", metavar="FILE.mat")
    imp.add_argument("out", metavar="OUT.mcap")
    st = sub.add_parser("stats", help="steady-hover statistics of a log (real or simulated): "
                        "motors, IMU noise, attitude, sonar, acc-z spectrum, battery")
    st.add_argument("logs", metavar="LOG.mcap", nargs="+", help="one or more logs (a column each)")
    st.add_argument("--json", action="store_true", help="print JSON (an object per log)")


def run(args) -> int:
    if args.log_command == "info":
        from drone.log.info import info

        print(info(args.log))
        return 0
    if args.log_command == "import":
        from drone.log.rse_import import import_rse

        print(import_rse(args.mat, args.out).summary())
        return 0
    if args.log_command == "stats":
        import json
        from pathlib import Path

        from drone.fidelity import format_stats, hover_stats
        from drone.log.reader import read_log

        stats = [hover_stats(read_log(p)) for p in args.logs]
        if args.json:
            print(json.dumps(stats[0] if len(stats) == 1 else dict(zip(args.logs, stats)),
                             indent=2))
        else:
            print(format_stats(stats, [Path(p).stem for p in args.logs]))
        return 0
    from drone.log.recover import recover

    print(recover(args.broken, args.fixed).summary())
    return 0
