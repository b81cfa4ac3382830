"""The ``fbl`` command line: one subcommand per study.

Each subcommand lives in its own module exposing ``register(subparsers)``,
which adds its parser and sets ``func`` to a function ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from fbl.config import add_config_option, parse_args
from fbl.errors import FblError

#: Modules that register subcommands, in the order ``fbl --help`` lists them.
COMMAND_MODULES = [
    "fbl.commands.vehicle",
    "fbl.commands.equivalence",
    "fbl.commands.simulate",
    "fbl.commands.fig3",
    "fbl.commands.boundary",
    "fbl.commands.sweep",
    "fbl.commands.tilt",
    "fbl.commands.bench",
    "fbl.commands.fly",
    "fbl.commands.margins",
    "fbl.commands.robustness",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fbl",
        description="Feedback-linearization control of multirotors: E-L versus corrected E-L (Martini et al. 2024).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    for command_parser in sub.choices.values():  # every command reads a TOML file (fbl.config)
        add_config_option(command_parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parse_args(parser, argv)  # argv with --config FILE.toml merged in (flags override the file)
    try:
        return int(args.func(args) or 0)
    except FblError as exc:
        print(f"fbl {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
