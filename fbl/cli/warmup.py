"""``fbl warm-up``: compile the main commands' kernels for this machine ahead, so their first run is a warm one.

Numba compiles the package's kernels on their first call and caches the machine code beside the sources; a
command's first run on a machine (or after an update) pays that compilation, about a minute per plant on two
cores (:mod:`fbl.cli.compile_notice` says so when it happens).  This command pays it once, at install time: it runs
each main command on a tiny problem (a few ticks, a 2 x 2 atlas), which compiles the same kernels with the same
argument types as a full run, and reports the time each took.  A step whose kernels are cached already takes
seconds.

Parse -> :class:`WarmUpSpec` -> :func:`run`.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import time
from dataclasses import dataclass
from typing import Any

from fbl.cli.common import add_command, emit_json
from fbl.errors import ParameterError

_TINY = ["--no-files", "--quiet", "--json"]
#: the steps: name -> (what it compiles, the command line of its tiny run)
STEPS: dict[str, tuple[str, list[str]]] = {
    "fig3": ("fbl fig3 on the MuJoCo plant (the compiled MuJoCo loop)", ["fig3", "--duration", "0.05", *_TINY]),
    "fig3-analytic": ("fbl fig3 --plant analytic (the fused loop's default copy: RK4, N-E, ZYX)",
                      ["fig3", "--plant", "analytic", "--duration", "0.05", *_TINY]),
    "fly": ("fbl fly (one flight, in the calling thread)", ["fly", "--duration", "0.05", *_TINY]),
    "atlas": ("fbl atlas (linear theory, tuning and the simulated checks)",
              ["atlas", "--kp-range", "300", "400", "2", "--kd-range", "30", "40", "2", "--tilts", "15",
               "--verify-duration", "0.2", *_TINY]),
    "margins": ("fbl margins", ["margins", *_TINY]),
    "atlas-path": ("fbl atlas --trajectory (the Floquet engine's compiled pass over a period)",
                   ["atlas", "--trajectory", "lissajous", "--peak-tilts", "20", "--radius", "0.3", "--kp-range", "300",
                    "400", "2", "--kd-range", "30", "40", "2", "--processes", "1", *_TINY]),
}


@dataclass(frozen=True)
class WarmUpSpec:
    """The steps to run (names of :data:`STEPS`, in that order); ``json``: one JSON object of their times."""

    steps: tuple[str, ...] = tuple(STEPS)
    json: bool = False
    quiet: bool = False


def register(sub: Any) -> None:
    p = add_command(sub, __doc__, spec_from_args, run)
    p.add_argument("--only", nargs="+", metavar="STEP", default=None,
                   help="run only these steps (default: all): " + ", ".join(STEPS))
    p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="print nothing but the JSON (with --json)")


def spec_from_args(args: argparse.Namespace) -> WarmUpSpec:
    """The :class:`WarmUpSpec` of the parsed options."""
    steps = tuple(args.only) if args.only else tuple(STEPS)
    for name in steps:
        if name not in STEPS:
            raise ParameterError("--only", name, "one of " + ", ".join(STEPS))
    return WarmUpSpec(steps=tuple(dict.fromkeys(steps)), json=args.json, quiet=args.quiet)


def run_step(argv: list[str]) -> int:
    """Run one step's command line in this process, its stdout discarded; its exit status (its errors on stderr).
    A Ctrl-C stops the whole warm-up (the caches written so far are kept: each kernel's is written whole)."""
    from fbl.cli.app import main

    with contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    if rc == 130:  # the step's own Ctrl-C handler answered: stop here as any command does
        raise KeyboardInterrupt
    return rc


def run(spec: WarmUpSpec) -> int:
    """Run each step's tiny command; returns 0, or 2 if a step failed (its error is printed)."""
    from fbl.cli.compile_notice import compile_notice

    report: dict[str, dict[str, float | int]] = {}
    status = 0
    for name in spec.steps:
        what, argv = STEPS[name]
        if not spec.quiet and not spec.json:
            print(f"{name}: {what} ...", end=" ", flush=True)
        t0 = time.perf_counter()
        with compile_notice(lambda: None) as compiled:
            rc = run_step(argv)
        wall = time.perf_counter() - t0
        report[name] = {"wall_s": round(wall, 2), "kernels_compiled": compiled.count, "exit_status": rc}
        if rc != 0:
            status = 2
        if not spec.quiet and not spec.json:
            done = f"compiled {compiled.count} kernels" if compiled.count else "already compiled"
            print(f"{done} in {wall:.1f} s" + ("" if rc == 0 else f" (exit status {rc})"), flush=True)
    if spec.json:
        emit_json({"steps": report, "wall_s": round(sum(r["wall_s"] for r in report.values()), 2)})
    elif status:
        print("fbl warm-up: a step failed (its error is above)", file=sys.stderr)
    return status
