"""`drone model export` and `drone model info [--json]`."""

from __future__ import annotations

import argparse
import json

from drone.errors import ConfigError

NAME = "model"
HELP = "build the Rolling Spider MJCF from its parts, or print its mass properties"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="model_command", metavar="ACTION", required=True)
    exp = sub.add_parser("export", help="write rolling_spider.xml and scene.xml into the model folder")
    info = sub.add_parser("info", help="mass, CoM, inertia, hover command, thrust-to-weight")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    for p in (exp, info):
        p.add_argument("--folder", default=None, help="model folder (default models/rolling_spider)")
        p.add_argument("--wheels", action="store_true", help="with the two removable wheels")
        p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                       help="override a model parameter (repeatable)")


def _overrides(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ConfigError(f"--param {item}", "expected NAME=VALUE", "e.g. --param motor_tau_s=0.05")
        out[name.strip()] = value.strip()
    return out


def _load(args):
    from drone.model.drone_model import DEFAULT_FOLDER, DroneModel

    return DroneModel.load(args.folder or DEFAULT_FOLDER, wheels=args.wheels,
                           params=_overrides(args.param))


def run(args: argparse.Namespace) -> int:
    model = _load(args)
    if args.model_command == "export":
        from drone.model.export import export

        for path in export(model):
            print(f"wrote {path}")
        return 0
    info = model.info()
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"Rolling Spider model ({info['folder']}, wheels {'on' if info['wheels'] else 'off'})")
    print(f"  mass                 {info['mass_kg'] * 1e3:.2f} g")
    print("  CoM (FRD)            " + ", ".join(f"{c * 1e3:+.2f}" for c in info["com_m"]) + " mm")
    print("  inertia (FRD, kg m^2)")
    for row in info["inertia_kgm2"]:
        print("    " + "  ".join(f"{v: .4e}" for v in row))
    print(f"  hover command        {info['hover_command']:.1f} units "
          f"({info['hover_thrust_per_motor_n']:.4f} N per motor at {info['battery_v_nominal']} V)")
    print(f"  max thrust/weight    {info['max_thrust_to_weight']:.2f}")
    return 0
