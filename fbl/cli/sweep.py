"""``fbl sweep``: stability over a K_i grid or a K_p x K_i map (one batched flight).

Every grid point and both compensations fly as one batch; each flight is classified by the growth-rate detector.

Stability over a K_i grid, or a K_p x K_i map, both compensations, theory on top.

The grid is cut into chunks of ``--chunk-size`` runs, each one batched flight
(default :data:`DEFAULT_CHUNK_SIZE` on the analytic plant, :data:`MUJOCO_CHUNK_SIZE`
when a MuJoCo plant is swept, so that Ctrl-C loses little work); they run here
(each chunk already uses every core) or as one Dask task each, on the scheduler
given by ``--scheduler tcp://HOST:PORT``, ``--scheduler-file FILE`` (what
``dask scheduler --scheduler-file`` and dask-jobqueue write) or the
``DASK_SCHEDULER_ADDRESS`` environment variable (``--scheduler local`` ignores
it).  Each finished chunk is stored in ``OUT/chunks/`` and the options in
``OUT/options.json``; ``--resume OUT`` alone continues with the stored options
(options given beside it replace the stored ones, and the checkpoint refuses a
change that alters the results) and recomputes only the chunks that are missing.
The result is ``OUT/stability.npz`` (a labelled dataset: :func:`fbl.io.dataset.load_dataset`),
``OUT/stability.nc`` (the same for xarray, when installed), ``OUT/runs.csv`` (one row per
run) and the charts.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fbl.cli import common
from fbl.cli.common import OutputSpec, emit_json, output_dir, progress_bar
from fbl.control.compensation import compensation_names
from fbl.errors import ParameterError
from fbl.io.results import write_json
from fbl.sim.budget import MAX_GRID_POINTS, check_budget, sweep_bytes
from plants import PLANTS
from sweeps.distributed import DEFAULT_CHUNK_SIZE, MANIFEST
from sweeps.stability_map import SweepSpec

#: Default runs per chunk when a MuJoCo plant is swept, so that Ctrl-C loses one chunk of seconds, not the whole
#: sweep.  Measured here (fly_gains, 1 s flights, 2 shared cores): a chunk costs about 0.35 s CPU per simulated
#: second plus 0.013 s per run, so 128 runs keep the fixed cost near 15 % (64: about 30 %); raise it on a big
#: machine (docs/dask.md).
MUJOCO_CHUNK_SIZE = 128
OPTIONS_FILE = "options.json"
#: Options not restored by --resume: where and how this run goes, not what it computes.
_NOT_RESTORED = {"out", "resume", "no_files", "json", "quiet", "scheduler", "scheduler_file", "config", "command"}
_DEFAULTS: dict = {}


@dataclass(frozen=True)
class SweepCommandSpec:
    """One ``fbl sweep``: the ``grid`` (a :class:`sweeps.stability_map.SweepSpec`: setup, K_p and K_i grids, the
    other gains, compensations, plants, runs per chunk, MuJoCo rotor model), whether every run flies the whole
    horizon, where the chunks run (``scheduler``: None here, an address or ``local``; or the Dask scheduler's
    file ``scheduler_file``), and ``resume``: continue the interrupted sweep in the output directory."""

    grid: SweepSpec
    full_horizon: bool = False
    scheduler: str | None = None
    scheduler_file: Path | None = None
    resume: bool = False
    output: OutputSpec = field(default_factory=OutputSpec)


def register(sub: Any) -> None:
    p = common.add_command(sub, __doc__, spec_from_args, run)
    p.add_argument("--ki-range", type=float, nargs=3, default=(8e3, 20e3, 64), metavar=("MIN", "MAX", "N"),
                   help="K_i grid [1/s^3]")
    p.add_argument("--kp-range", type=float, nargs=3, default=None, metavar=("MIN", "MAX", "N"),
                   help="K_p grid: makes a K_p x K_i map")
    common.add_gain_options(p, kp_help="attitude K_p [1/s^2] (when no --kp-range)")
    p.add_argument("--comps", nargs="+", default=list(SweepSpec.comps), choices=compensation_names(),
                   help="compensations")
    p.add_argument("--plants", nargs="+", default=None, choices=PLANTS,
                   help="sweep several plants (a dimension of the result) instead of --plant")
    common.add_flight_options(p, plant="analytic", duration=8.0)
    e = p.group("work per run")
    e.add_argument("--full-horizon", action="store_true",
                   help="fly every run the whole duration (default: a run stops once its verdict is certain, "
                        "fbl.sim.detector.early_decision; the verdicts are the same)")
    e.add_argument("--per-rotor", action="store_true",
                   help="MuJoCo: one spinning body per rotor (default: the lumped-rotor model, the same dynamics "
                        "for identical rotors, about 20 %% cheaper)")
    common.add_output_options(p)
    d = p.group("chunks, Dask and resuming")
    d.add_argument("--chunk-size", type=int, default=None,
                   help="runs per chunk: one batched flight, one Dask task, one checkpoint file (default "
                        f"{DEFAULT_CHUNK_SIZE}, or {MUJOCO_CHUNK_SIZE} when a MuJoCo plant is swept)")
    common.add_scheduler_options(d)
    d.add_argument("--resume", type=Path, default=None, metavar="DIR",
                   help="continue the interrupted sweep in DIR (its --out) with the options stored there; "
                        "recompute only the missing chunks")
    _DEFAULTS.update({k: v for k, v in vars(p.parse_args([])).items() if k not in _NOT_RESTORED and k != "func"})


def _grid(name: str, spec) -> np.ndarray:
    lo, hi, n = spec
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi and np.isfinite(n) and float(n).is_integer()
            and 1 <= n <= MAX_GRID_POINTS):
        raise ParameterError(name, list(spec), f"MIN MAX N with finite 0 < MIN <= MAX and an integer N in "
                             f"[1, {MAX_GRID_POINTS:g}]")
    return np.linspace(lo, hi, int(n))


def check_sweep_budget(grid: SweepSpec) -> None:
    """Refuse, before any flight, a sweep whose results and flying chunk cannot fit in memory
    (:func:`fbl.sim.budget.check_budget`), naming the grid options and how to shrink it."""
    s = grid.setup
    windows = s.duration / s.detector.window + 1.0  # floats: a huge --duration overflows no integer
    ticks = s.duration * s.rate
    runs = len(grid.plants) * grid.runs_per_plant
    check_budget("--ki-range/--kp-range", f"{runs:g} runs of {s.duration:g} s",
                 sweep_bytes(runs, grid.chunk_size, ticks, windows),
                 "use fewer grid points (N), compensations or plants, a shorter --duration or a smaller --chunk-size",
                 member_steps=float(runs) * ticks)


def restore_options(args: argparse.Namespace) -> list[str]:
    """``--resume DIR``: options left at their defaults take the values stored in ``DIR/options.json``.

    Returns the names of the options restored.  A sweep started before options were stored needs its
    options repeated (the checkpoint's manifest still refuses a different configuration).
    """
    path = args.resume / OPTIONS_FILE
    if not path.is_file():
        return []
    try:
        stored = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ParameterError("--resume", str(args.resume), f"a sweep directory with a readable {OPTIONS_FILE}",
                             str(exc)) from None
    if not isinstance(stored, dict):
        raise ParameterError("--resume", str(args.resume), f"a sweep directory whose {OPTIONS_FILE} is an object")
    restored = []
    for key, value in stored.items():
        if key in _NOT_RESTORED or key not in _DEFAULTS or not hasattr(args, key):
            continue
        if _same(getattr(args, key), _DEFAULTS[key]) and not _same(getattr(args, key), value):
            setattr(args, key, value)
            restored.append(key)
    return restored


def _same(a, b) -> bool:
    def norm(v):
        return [float(x) if isinstance(x, int) and not isinstance(x, bool) else x for x in v] \
            if isinstance(v, (list, tuple)) else v

    return norm(a) == norm(b)


def scheduler_of(spec: SweepCommandSpec) -> Any:
    """Where the chunks run: None (here), an address, or a Dask Client from ``scheduler_file``
    (:func:`fbl.cli.common.scheduler_from`)."""
    return common.scheduler_from(spec.scheduler, spec.scheduler_file, spec.output.quiet, "sweep")


def spec_from_args(args: argparse.Namespace) -> SweepCommandSpec:
    """The :class:`SweepCommandSpec` of the parsed options; with ``--resume DIR`` the options stored there fill in
    those left at their defaults (:func:`restore_options`), and the configuration recorded is the one resumed."""
    args = argparse.Namespace(**vars(args))  # restored options and the resolved chunk size go into a copy
    if args.resume is not None:
        if args.no_files:
            raise ParameterError("--resume", str(args.resume), "a sweep directory, without --no-files")
        if args.out is not None and args.out.resolve() != args.resume.resolve():
            raise ParameterError("--out", str(args.out), f"the directory being resumed ({args.resume}) or nothing")
        if not args.resume.is_dir():
            raise ParameterError("--resume", str(args.resume), "the output directory of an interrupted sweep")
        restore_options(args)
        args.out = args.resume
    if args.plants and args.plant != _DEFAULTS.get("plant", args.plant) and args.plant not in args.plants:
        raise ParameterError("--plant", args.plant, f"left out when --plants is given (--plants "
                             f"{' '.join(args.plants)} is what is flown), or one of them")
    setup = common.setup_from_args(args)
    setup.detector.check_duration(setup.duration, "--duration")
    ki = _grid("--ki-range", args.ki_range)
    kp = _grid("--kp-range", args.kp_range) if args.kp_range is not None else np.array([args.kp])
    plants = tuple(args.plants) if args.plants else (args.plant,)
    if args.chunk_size is None:
        args.chunk_size = MUJOCO_CHUNK_SIZE if any(p.startswith("mujoco") for p in plants) else DEFAULT_CHUNK_SIZE
    if args.chunk_size < 1:
        raise ParameterError("--chunk-size", args.chunk_size, "an integer >= 1")
    grid = SweepSpec(setup, kp, ki, args.kd, tuple(args.comps), plants, args.kp_pos, args.kd_pos, args.chunk_size,
                     lumped=not args.per_rotor)
    check_sweep_budget(grid)
    return SweepCommandSpec(grid=grid, full_horizon=args.full_horizon, scheduler=args.scheduler,
                            scheduler_file=args.scheduler_file, resume=args.resume is not None,
                            output=common.output_from_args(args))


def _write_results(ds, out: Path, setup) -> list[Path] | None:
    """Write the dataset and charts all-or-nothing (:func:`fbl.io.results.staged_files`); None when Ctrl-C
    stopped the writing (then nothing of it is kept, and the message says how to finish from the checkpoint)."""
    from fbl.io.results import staged_files
    from sweeps.stability_map import DATASET_FILE, NETCDF_FILE, RUNS_FILE, write_stability_dataset

    try:  # the dataset's files replaced as a whole (no stability.nc of an earlier run beside a new .npz)
        with staged_files(out, (DATASET_FILE, NETCDF_FILE, RUNS_FILE)) as stage:
            names = [p.name for p in write_stability_dataset(ds, stage, setup)]
    except KeyboardInterrupt:
        print(f"fbl sweep: interrupted while writing the result files: none of them was kept ({out} holds what it "
              f"held before); every chunk is stored in {out / 'chunks'}; write the results, flying nothing again, "
              f"with: fbl sweep --resume {out}", file=sys.stderr)
        return None
    return [out / n for n in names]


def run(spec: SweepCommandSpec) -> int:
    """Fly the sweep in chunks (resuming from the checkpoint), write the dataset and charts, report; returns the
    exit status (130 when interrupted, with what was kept)."""
    from sweeps.stability_map import DATASET_FILE, NETCDF_FILE, StabilityMap, stability_dataset

    if spec.resume and (spec.output.no_files or spec.output.out is None):
        raise ParameterError("resume", True, "a sweep with an output directory (out) to resume")
    g, o = spec.grid, spec.output
    setup, plants = g.setup, g.plants
    with output_dir(o, "sweep") as out:
        common.netcdf_notice(o, NETCDF_FILE)  # before the flights: stability.nc needs xarray
        checkpoint = out / "chunks" if out is not None else None
        if out is not None and not spec.resume and not (out / "chunks" / MANIFEST).exists():
            write_json(out / OPTIONS_FILE, {k: v for k, v in o.config.items() if k not in _NOT_RESTORED})
        # --resume of a sweep stopped before its checkpoint was opened (options stored, no manifest): start it
        resume = spec.resume and checkpoint is not None and (checkpoint / MANIFEST).exists()
        client = scheduler_of(spec)
        bar = progress_bar(o, g.n_chunks * g.n_ticks, "sweep")
        done = []
        try:
            ds = stability_dataset(setup, g.kp, g.ki, g.kd, g.comps, g.kp_pos, g.kd_pos, plants,
                                   chunk_size=g.chunk_size, client=client, checkpoint=checkpoint,
                                   resume=resume, on_chunk=lambda i, _: done.append(i),
                                   progress=bar, config=o.config, early=not spec.full_horizon, lumped=g.lumped)
        except KeyboardInterrupt:
            if bar is not None:
                bar.close()
            if checkpoint is not None and (checkpoint / MANIFEST).exists():
                print(f"fbl sweep: interrupted: kept {len(done)} chunk(s) finished in this run in {checkpoint}; "
                      f"continue with: fbl sweep --resume {out}", file=sys.stderr)
            elif checkpoint is not None:  # stopped before the checkpoint was opened: --resume starts it afresh
                print(f"fbl sweep: interrupted before the first chunk: nothing was flown, {out} holds only "
                      f"{OPTIONS_FILE}; start it with: fbl sweep --resume {out} (or run the same command again)",
                      file=sys.stderr)
            else:
                print("fbl sweep: interrupted: nothing was kept (--no-files); run the same command again",
                      file=sys.stderr)
            return 130
        finally:
            if hasattr(client, "close"):  # a Client made from --scheduler-file
                client.close()
        if bar is not None:
            bar.close()
        written = _write_results(ds, out, setup) if out is not None else []
        if written is None:
            return 130
    maps = {p: StabilityMap.from_dataset(ds, p, setup) for p in plants}
    run_info = ds.attrs["run"]
    if o.json:
        extra = {"out": str(out) if out else None, "dataset": str(out / DATASET_FILE) if out else None,
                 "files": [str(p) for p in written],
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
                    largest = (f"largest stable K_i on the grid {b[c, j]:.6g}" if np.isfinite(b[c, j])
                               else f"no stable K_i on the grid (K_i {m.ki[0]:g} .. {m.ki[-1]:g})")
                    print(f"{p + ' ' if len(plants) > 1 else ''}{comp:>4} K_p = {kpv:g}: {largest} "
                          f"({int(m.stable[c, j].sum())}/{m.ki.size} stable)")
        if run_info["chunks_reused"]:
            print(f"resumed: {run_info['chunks_reused']} chunk(s) reused, {run_info['chunks_computed']} computed")
        if out is not None:
            names = [p.name for p in written if p.suffix != ".pdf"]
            print(f"wrote {out}/{names[0]}, " + ", ".join(names[1:]) + " (+ PDF)")
    return 0
