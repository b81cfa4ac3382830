"""``fbl fig3``: paper Fig. 3: attitude error for three K_i, E-L vs c-E-L.

Fly the helix with E-L and c-E-L compensation at three K_i (one batch) and plot the attitude error as in the
paper's Fig. 3.

The paper's Fig. 3 grid (and Fig. 2) for E-L versus c-E-L compensation.

Parse -> :class:`Fig3Spec` -> :func:`run`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from typing import Any

from fbl.cli import common
from fbl.cli.common import PD_GAINS, OutputSpec, emit_json, output_dir, progress_bar, scalar_gains
from fbl.control.controller import Gains
from fbl.sim.setup import FlightSetup
from sweeps.fig3 import COMPS, PAPER_KI


@dataclass(frozen=True)
class Fig3Spec:
    """The Fig. 3 batch: ``setup``, the K_i values [1/s^3] flown (the paper's three) and the other ``gains`` (their
    K_i is not used: each of ``ki`` is flown); ``pdf``: the figures as PDF files too (PNG only by default)."""

    setup: FlightSetup
    ki: tuple[float, ...] = PAPER_KI
    gains: Gains = field(default_factory=Gains)
    output: OutputSpec = field(default_factory=OutputSpec)
    pdf: bool = False


def register(sub: Any) -> None:
    p = common.add_command(sub, __doc__, spec_from_args, run)
    p.add_argument("--ki", type=float, nargs="+", default=list(PAPER_KI), help="K_i values [1/s^3]")
    common.add_gain_options(p)
    common.add_flight_options(p, plant="mujoco", duration=20.0)
    common.add_output_options(p)
    p.add_argument("--pdf", action="store_true",
                   help="write fig3.pdf and fig2.pdf too (the figures are PNG files only by default)")


def spec_from_args(args: argparse.Namespace) -> Fig3Spec:
    """The :class:`Fig3Spec` of the parsed options."""
    return Fig3Spec(setup=common.setup_from_args(args), ki=tuple(args.ki), gains=common.gains_from_args(args, PD_GAINS),
                    output=common.output_from_args(args), pdf=args.pdf)


def run(spec: Fig3Spec) -> int:
    """Fly the batch, write fig3.png, fig2.png (and PDFs with ``pdf``), runs.csv, summary.json and report; returns
    the exit status."""
    from contextlib import nullcontext

    from sweeps.fig3 import run_fig3, write_fig3
    from sweeps.flight_plots import FigureWorker

    setup, o, g = spec.setup, spec.output, scalar_gains(spec.gains)
    formats = ("png", "pdf") if spec.pdf else ("png",)
    # made and checked writable before the flight; the figure worker gets matplotlib ready while the batch flies
    with output_dir(o, "fig3") as out, (FigureWorker() if out is not None else nullcontext()) as worker:
        n_ticks = int(round(setup.duration * setup.rate))
        bar = progress_bar(o, n_ticks, "fig3")
        result = run_fig3(setup, g["kp"], g["kd"], tuple(spec.ki), g["kp_pos"], g["kd_pos"], progress=bar)
        if bar is not None:
            bar.close()
        summary = result.summary()
        if out is not None:
            write_fig3(result, out, o.config, formats, worker)
    if o.json:
        emit_json({k: summary[k] for k in ("kp", "kd", "ki", "stable", "verdict", "saturated", "max_error_rad",
                                           "plant")}
                  | {"growth_rate_per_s": summary["growth_rate_per_s"], "out": str(out) if out else None})
    else:
        for c in COMPS:
            for ki, line in zip(summary["ki"], summary["summary"][c], strict=True):
                print(f"{c:>3}  K_i = {ki:>8g}: {line}")
        if out is not None:
            figs = ", ".join(f"{name}.{fmt}" for name in ("fig3", "fig2") for fmt in formats)
            print(f"wrote {out}/{figs}, runs.csv, summary.json")
    return 0
