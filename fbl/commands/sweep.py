"""``fbl sweep``: stability over a K_i grid, or a K_p x K_i map, both compensations, theory on top."""

from __future__ import annotations

import argparse

import numpy as np

from fbl.commands.common import (
    Formatter,
    add_flight_options,
    add_output_options,
    config_of,
    emit_json,
    output_dir,
    progress_bar,
    setup_from_args,
)
from fbl.errors import ParameterError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="stability over a K_i grid or a K_p x K_i map (one batched flight)",
                       formatter_class=Formatter,
                       description="Every grid point and both compensations fly as one batch; each flight is "
                                   "classified by the growth-rate detector.")
    p.add_argument("--ki-range", type=float, nargs=3, default=(8e3, 20e3, 64), metavar=("MIN", "MAX", "N"),
                   help="K_i grid [1/s^3]")
    p.add_argument("--kp", type=float, default=400.0, help="attitude K_p (when no --kp-range)")
    p.add_argument("--kp-range", type=float, nargs=3, default=None, metavar=("MIN", "MAX", "N"),
                   help="K_p grid: makes a K_p x K_i map")
    p.add_argument("--kd", type=float, default=40.0, help="attitude K_d [1/s]")
    p.add_argument("--kp-pos", type=float, default=4.0, help="position K_p [1/s^2]")
    p.add_argument("--kd-pos", type=float, default=4.0, help="position K_d [1/s]")
    p.add_argument("--comps", nargs="+", default=["el", "cel"], choices=("el", "cel", "none"), help="compensations")
    add_flight_options(p, plant="analytic", duration=8.0)
    add_output_options(p)
    p.set_defaults(func=run)


def _grid(name: str, spec) -> np.ndarray:
    lo, hi, n = spec
    if not (n >= 1 and float(n).is_integer() and 0 < lo <= hi):
        raise ParameterError(name, list(spec), "MIN MAX N with 0 < MIN <= MAX and an integer N >= 1")
    return np.linspace(lo, hi, int(n))


def run(args: argparse.Namespace) -> int:
    from sweeps.stability_map import stability_map, write_stability_map

    setup = setup_from_args(args)
    ki = _grid("--ki-range", args.ki_range)
    kp = _grid("--kp-range", args.kp_range) if args.kp_range is not None else np.array([args.kp])
    bar = progress_bar(args, int(round(setup.duration * setup.rate)), "sweep")
    m = stability_map(setup, kp, ki, args.kd, tuple(args.comps), args.kp_pos, args.kd_pos, progress=bar)
    if bar is not None:
        bar.close()
    out = output_dir(args, "sweep")
    if out is not None:
        write_stability_map(m, out, config_of(args))
    b = m.boundary()
    if args.json:
        emit_json(m.as_dict() | {"out": str(out) if out else None})
    else:
        for c, comp in enumerate(m.comps):
            for p, kpv in enumerate(m.kp):
                print(f"{comp:>4} K_p = {kpv:g}: largest stable K_i on the grid {b[c, p]:.6g} "
                      f"({int(m.stable[c, p].sum())}/{m.ki.size} stable)")
        if out is not None:
            print(f"wrote {out}/stability.png, stability.json")
    return 0
