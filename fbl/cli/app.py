"""The ``fbl`` command line: one subcommand per study.

Each subcommand lives in its own module exposing ``register(subparsers)``, which adds its parser;
the module turns the parsed options into a spec (a dataclass, ``spec_from_args(args)``) and runs it
(``run(spec) -> int``, callable from Python with a spec): parse -> spec -> run.  ``func`` is the two
chained (:func:`fbl.cli.common.as_command`).  An output directory a command made is removed again,
if still empty, when the command fails or is interrupted (:func:`fbl.cli.common.output_dir`).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from fbl.cli.config import CommandParser, add_config_option, parse_args
from fbl.errors import FblError

#: Exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it).
INTERRUPTED = 130

#: Modules that register subcommands, in the order ``fbl --help`` lists them.
COMMAND_MODULES = [
    "fbl.cli.vehicle",
    "fbl.cli.equivalence",
    "fbl.cli.simulate",
    "fbl.cli.fig3",
    "fbl.cli.boundary",
    "fbl.cli.sweep",
    "fbl.cli.tilt",
    "fbl.cli.atlas",
    "fbl.cli.bench",
    "fbl.cli.fly",
    "fbl.cli.margins",
    "fbl.cli.robustness",
    "fbl.cli.warmup",
]


def build_parser() -> CommandParser:
    """The ``fbl`` parser: one subcommand per module of :data:`COMMAND_MODULES`, each with ``--config``."""
    parser = CommandParser(
        prog="fbl",
        description="Feedback-linearization control of multirotors: E-L versus corrected E-L (Martini et al. 2024).",
    )
    parser.add_argument("--version", action="version", version=_version_line())
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=CommandParser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    parser.commands = {name: command for name, command in sub.choices.items() if isinstance(command, CommandParser)}
    for command_parser in parser.commands.values():  # every command reads a TOML file (fbl.cli.config)
        add_config_option(command_parser)
    return parser


def _version_line() -> str:
    from fbl.io.results import build_info

    info = build_info()
    commit = f" (commit {info['commit'][:12]}{', modified' if info.get('dirty') else ''})" if info["commit"] else ""
    return f"fbl {info['version']}{commit}"


def interrupted_message(args: argparse.Namespace) -> str:
    """The one line printed when Ctrl-C stops a command: what was kept and how to continue.

    Commands that keep partial work (``fbl sweep``'s chunk files) print their own line and
    return :data:`INTERRUPTED`; every other command writes its files only at the end, each one
    atomically, so an interrupted run leaves no partial file and earlier results untouched.
    """
    out = getattr(args, "out", None) or getattr(args, "resume", None)
    where = f" in {out}" if out and Path(out).exists() else ""
    if args.command == "sweep" and out and (Path(out) / "chunks" / "manifest.json").exists():
        return (f"fbl sweep: interrupted: {out} holds a resumable checkpoint (the chunks finished so far, no partial "
                f"result file); continue with: fbl sweep --resume {out}")
    if args.command == "atlas" and out and (Path(out) / "chunks" / "manifest.json").exists():
        return (f"fbl atlas: interrupted: {out}/chunks holds the chunks finished so far (no partial result file); "
                f"continue with the same command and --resume --out {out}")
    return (f"fbl {args.command}: interrupted: nothing partial was kept{where} (result files are written whole, "
            "at the end; earlier results are untouched); run the same command again to redo it")


#: what a command prints on stderr when it first compiles a kernel (:mod:`fbl.cli.compile_notice`; not with --quiet)
COMPILE_NOTICE = ("fbl {command}: compiling the package's kernels for this machine (first run only, about a minute "
                  "on two cores; cached for later runs; `fbl warm-up` compiles them ahead)")


def _first_compile_notice(args: argparse.Namespace):
    """The context that prints :data:`COMPILE_NOTICE` once if the command compiles a kernel (a cold cache)."""
    from contextlib import nullcontext

    if getattr(args, "quiet", False) or args.command == "warm-up":  # warm-up reports its compilation itself
        return nullcontext()
    from fbl.cli.compile_notice import compile_notice

    def say() -> None:
        print(COMPILE_NOTICE.format(command=args.command), file=sys.stderr, flush=True)

    return compile_notice(say)


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status (0, 2 for an error, 130 for Ctrl-C).  No command writes over a file it
    read (:func:`fbl.io.reading.track_inputs`)."""
    from fbl.io.reading import track_inputs

    with track_inputs():
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    try:
        parser = build_parser()  # imports every command module: a Ctrl-C can land here too
        args = parse_args(parser, argv)  # argv with --config FILE.toml merged in (flags override the file)
    except KeyboardInterrupt:
        print("fbl: interrupted before any work started; nothing was written", file=sys.stderr)
        return INTERRUPTED
    try:
        with _first_compile_notice(args):
            return int(args.func(args) or 0)
    except FblError as exc:
        print(f"fbl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(interrupted_message(args), file=sys.stderr)
        return INTERRUPTED
    except OSError as exc:  # a file the command had to read or write (checked paths give FblError first)
        what = exc.strerror or str(exc)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"fbl {args.command}: error: {what}{where}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
