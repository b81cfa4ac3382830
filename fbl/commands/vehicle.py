"""``fbl vehicle NAME``: print a preset (or a TOML file, validated) in the package's TOML form."""

from __future__ import annotations

import argparse

from fbl.vehicle import PRESETS, load_vehicle


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("vehicle", help="print a vehicle preset as TOML",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter,
                       description="Print a vehicle in TOML. Presets: " + ", ".join(PRESETS) + ".")
    p.add_argument("name", nargs="?", default="paper-x", help="preset name or .toml file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(load_vehicle(args.name).to_toml(), end="")
    return 0
