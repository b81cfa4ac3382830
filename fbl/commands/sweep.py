"""``fbl sweep``: stability over a K_i grid, or a K_p x K_i map, both compensations, theory on top.

The grid is cut into chunks of ``--chunk-size`` runs, each one batched flight;
they run here (each chunk already uses every core) or, with ``--scheduler
tcp://HOST:PORT``, as one Dask task each.  Each finished chunk is stored in
``OUT/chunks/``; ``--resume OUT`` recomputes only the chunks that are missing.
The result is ``OUT/stability.npz`` (a labelled dataset: :func:`fbl.dataset.load_dataset`)
and the charts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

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
from plants import PLANTS
from sweeps.distributed import DEFAULT_CHUNK_SIZE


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
    p.add_argument("--plants", nargs="+", default=None, choices=PLANTS,
                   help="sweep several plants (a dimension of the result) instead of --plant")
    add_flight_options(p, plant="analytic", duration=8.0)
    add_output_options(p)
    d = p.add_argument_group("chunks, Dask and resuming")
    d.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE,
                   help="runs per chunk: one batched flight, one Dask task, one checkpoint file")
    d.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the chunks as Dask tasks on this scheduler instead of here (needs the dask extra)")
    d.add_argument("--resume", type=Path, default=None, metavar="DIR",
                   help="continue the interrupted sweep in DIR (its --out): recompute only the missing chunks; "
                        "the other options must be those it was started with")
    p.set_defaults(func=run)


def _grid(name: str, spec) -> np.ndarray:
    lo, hi, n = spec
    if not (n >= 1 and float(n).is_integer() and 0 < lo <= hi):
        raise ParameterError(name, list(spec), "MIN MAX N with 0 < MIN <= MAX and an integer N >= 1")
    return np.linspace(lo, hi, int(n))


def run(args: argparse.Namespace) -> int:
    from sweeps.stability_map import DATASET_FILE, StabilityMap, stability_dataset, write_stability_dataset

    setup = setup_from_args(args)
    ki = _grid("--ki-range", args.ki_range)
    kp = _grid("--kp-range", args.kp_range) if args.kp_range is not None else np.array([args.kp])
    if args.chunk_size < 1:
        raise ParameterError("--chunk-size", args.chunk_size, "an integer >= 1")
    plants = tuple(args.plants) if args.plants else (args.plant,)
    if args.resume is not None:
        if args.no_files:
            raise ParameterError("--resume", str(args.resume), "a sweep directory, without --no-files")
        if args.out is not None and args.out.resolve() != args.resume.resolve():
            raise ParameterError("--out", str(args.out), f"the directory being resumed ({args.resume}) or nothing")
        if not args.resume.is_dir():
            raise ParameterError("--resume", str(args.resume), "the output directory of an interrupted sweep")
        args.out = args.resume
    out = output_dir(args, "sweep")
    checkpoint = out / "chunks" if out is not None else None
    n_ticks = int(round(setup.duration * setup.rate))
    n_chunks = len(plants) * -(-len(args.comps) * kp.size * ki.size // args.chunk_size)
    bar = progress_bar(args, n_chunks * n_ticks, "sweep")
    done = []
    try:
        ds = stability_dataset(setup, kp, ki, args.kd, tuple(args.comps), args.kp_pos, args.kd_pos, plants,
                               chunk_size=args.chunk_size, client=args.scheduler, checkpoint=checkpoint,
                               resume=args.resume is not None, on_chunk=lambda i, _: done.append(i),
                               progress=bar, config=config_of(args))
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        if checkpoint is not None:
            print(f"interrupted: {len(done)} chunk(s) finished in this run, stored in {checkpoint}; "
                  f"continue with the same options and --resume {out}", file=sys.stderr)
        else:
            print("interrupted (no output directory: nothing was stored)", file=sys.stderr)
        return 130
    if bar is not None:
        bar.close()
    if out is not None:
        write_stability_dataset(ds, out, setup)
    maps = {p: StabilityMap.from_dataset(ds, p, setup) for p in plants}
    run_info = ds.attrs["run"]
    if args.json:
        extra = {"out": str(out) if out else None, "dataset": str(out / DATASET_FILE) if out else None,
                 "chunks": {"total": ds.attrs["chunking"]["n_chunks"], "computed": run_info["chunks_computed"],
                            "reused": run_info["chunks_reused"]}, "scheduler": run_info["scheduler"]}
        if len(plants) == 1:
            emit_json(maps[plants[0]].as_dict() | extra)
        else:
            emit_json({"maps": {p: m.as_dict() for p, m in maps.items()}} | extra)
    else:
        for p, m in maps.items():
            b = m.boundary()
            for c, comp in enumerate(m.comps):
                for j, kpv in enumerate(m.kp):
                    print(f"{p + ' ' if len(plants) > 1 else ''}{comp:>4} K_p = {kpv:g}: largest stable K_i on "
                          f"the grid {b[c, j]:.6g} ({int(m.stable[c, j].sum())}/{m.ki.size} stable)")
        if run_info["chunks_reused"]:
            print(f"resumed: {run_info['chunks_reused']} chunk(s) reused, {run_info['chunks_computed']} computed")
        if out is not None:
            charts = "stability.png" if len(plants) == 1 else ", ".join(f"stability-{p}.png" for p in plants)
            print(f"wrote {out}/{DATASET_FILE}, {charts}")
    return 0
