"""``fbl boundary``: the largest stable K_i, found by batched bisection, next to linear theory."""

from __future__ import annotations

import argparse

from fbl.commands.common import (
    Formatter,
    add_flight_options,
    add_gain_options,
    add_output_options,
    config_of,
    emit_json,
    output_dir,
    progress_bar,
    setup_from_args,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("boundary", help="find the K_i stability boundary by bisection, with theory",
                       formatter_class=Formatter,
                       description="Bisection on K_i (candidates flown as one batch per round) with the growth-rate "
                                   "detector; reports the Routh-Hurwitz, sampled-data and linearised boundaries too.")
    p.add_argument("--comp", choices=("el", "cel", "none"), default="cel", help="compensation")
    p.add_argument("--tolerance", type=float, default=1e-3, help="relative tolerance of the bisection")
    p.add_argument("--candidates", type=int, default=8, help="K_i values flown per bisection round")
    add_gain_options(p)
    add_flight_options(p, plant="analytic", duration=8.0)
    add_output_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fbl import theory
    from fbl.boundary import simulated_boundary
    from fbl.results import provenance, write_json

    setup = setup_from_args(args)
    out = output_dir(args, "boundary")  # made and checked writable before the flights
    from sweeps.boundary_study import boundary_dataset, write_boundary_dataset

    bar = progress_bar(args, None, "boundary", unit="round")  # on stderr, also with --json (a terminal only)

    def on_round(entry: dict) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{sum(entry['stable'])}/{len(entry['stable'])} stable at K_i "
                                f"{min(entry['ki']):.6g} .. {max(entry['ki']):.6g}")

    try:
        res = simulated_boundary(setup, args.comp, args.kp, args.kd, args.kp_pos, args.kd_pos,
                                 rtol=args.tolerance, candidates=args.candidates, on_round=on_round)
    finally:
        if bar is not None:
            bar.close()
    th = {"routh_hurwitz": theory.routh_hurwitz_boundary(args.kp, args.kd),
          "sampled_axis": theory.sampled_boundary(args.kp, args.kd, args.rate)}
    try:
        th["linearized"] = theory.linear_boundary(setup.vehicle, args.comp, setup.trajectory, args.kp, args.kd,
                                                  args.kp_pos, args.kd_pos, args.rate, args.plant_step,
                                                  args.integrator, setup.sequence)
    except Exception as exc:  # noqa: BLE001 - reported, not hidden
        th["linearized"] = None
        th["linearized_error"] = str(exc)
    ref = th["linearized"] if th["linearized"] is not None else th["sampled_axis"]
    obj = {"comp": args.comp, "kp": args.kp, "kd": args.kd, "ki_boundary": res.ki_boundary,
           "tolerance": args.tolerance, "theory": ref, "theories": th, "bracket": [res.ki_stable, res.ki_unstable],
           "relative_gap_to_theory": res.ki_boundary / ref - 1.0, "plant": args.plant, "flights": res.flights}
    written = []
    if out is not None:
        written = [write_json(out / "boundary.json", obj | {"history": res.history, "config": config_of(args),
                                                            "setup": setup.as_dict(), "provenance": provenance()})]
        written += write_boundary_dataset(boundary_dataset(res, setup, args.comp, args.kp, args.kd, args.kp_pos,
                                                           args.kd_pos, th, config_of(args)), out)
    if args.json:
        emit_json(obj | {"out": str(out) if out else None, "files": [str(p) for p in written]})
    else:
        print(f"{args.comp}: K_i boundary {res.ki_boundary:.6g} (bracket {res.ki_stable:.6g} .. {res.ki_unstable:.6g},"
              f" {res.flights} flights on the {args.plant} plant)")
        print(f"  theory: Routh-Hurwitz {th['routh_hurwitz']:.6g}, sampled axis loop {th['sampled_axis']:.6g}, "
              f"linearised closed loop {th['linearized']}")
        if out is not None:
            print(f"wrote {out}/" + ", ".join(p.name for p in written))
    return 0
