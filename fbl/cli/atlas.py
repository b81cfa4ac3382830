"""``fbl atlas``: E-L's penalty over the (K_p, K_d) plane and helix tilt, or a periodic path's peak tilt.

For every (tilt, K_p, K_d), the K_i boundary of E-L and of c-E-L from the sampled closed loop linearised at the
yaw-tangent helix's relative equilibrium (one batched linearisation), and the penalty 1 - K_i,EL / K_i,cEL.
With --trajectory lissajous|circle-fixed-heading|lemniscate and --peak-tilts, the same on that periodic path from
Floquet theory (the monodromy along the loop's periodic orbit), in chunks on local processes or Dask, resumable.
Default gain ranges from the vehicle's rotor authority, motor lag and the sampling.

E-L's penalty over a vehicle's whole (K_p, K_d) plane and helix tilt, from linear theory.

Parse -> :class:`AtlasSpec` -> :func:`run`.  The study is :mod:`sweeps.atlas`.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fbl.cli import common
from fbl.cli.common import OutputSpec, emit_json, output_dir, scalar_gains
from fbl.control.controller import ALLOCATIONS, Gains, check_yaw_ratio
from fbl.dynamics import kinematics as kin
from fbl.dynamics.integrators import INTEGRATORS
from fbl.errors import ParameterError
from fbl.sim.setup import FlightSetup
from trajectories.registry import TrajectorySpec

#: The plants the atlas linearises (:data:`fbl.analysis.linear_engine.LINEAR_PLANTS`).
ATLAS_PLANTS = ("analytic", "analytic-rotors")
#: The plant the atlas linearises by default.
DEFAULT_PLANT = "analytic-rotors"
#: The peak tilts [deg] of a periodic path's atlas by default.
DEFAULT_PEAK_TILTS = (10.0, 20.0, 30.0)
#: A periodic path's size [m] by default (the registry's radius; the helix's default is 5 m).
DEFAULT_PATH_SIZE = 1.0
#: The most cells one atlas may have (tilts x K_p x K_d x 2 compensations): each cell holds two (N, N) Jacobians
#: (~8 kB); 2^20 cells are ~9 GB.
MAX_CELLS = 1 << 20


@dataclass(frozen=True)
class AtlasSpec:
    """One atlas (:func:`sweeps.atlas.atlas`): the ``setup`` (vehicle, preset or .toml; plant, controller rate [Hz],
    plant step [s], integrator, Euler sequence; its reference the ``helix`` whose radius [m] and climb [m/s] every
    tilt's helix has), tilts [deg], the K_p and K_d grids as (min, max, n) log ranges (None: the vehicle's
    defaults), the position ``gains`` (K_p, K_i and K_d are the grids), the yaw-to-roll/pitch bandwidth ratio
    ``yaw_ratio`` [-], and ``verify`` cells checked by simulated bisection (``verify_duration`` [s] flights, draw
    ``seed``).  The allocation is ``setup.allocation``.  On a periodic ``trajectory`` the tilts are its peak tilts,
    ``helix.radius`` its size, and its chunks (``chunk_pairs`` gain pairs each) run on ``processes`` local processes
    or the Dask ``scheduler`` (``scheduler_file``), stored in OUT/chunks and reused with ``resume``."""

    setup: FlightSetup
    helix: TrajectorySpec = TrajectorySpec()
    tilts: tuple[float, ...] = (0.0, 15.0, 30.0, 45.0)
    kp_range: tuple[float, float, int] | None = None
    kd_range: tuple[float, float, int] | None = None
    gains: Gains = field(default_factory=Gains)
    verify: int = 0
    yaw_ratio: float = 1.0
    verify_duration: float = 8.0
    seed: int = 0
    formats: tuple[str, ...] = ("png",)
    output: OutputSpec = field(default_factory=OutputSpec)
    trajectory: str = "helix"
    processes: int = 1
    chunk_pairs: int | None = None
    scheduler: str | None = None
    scheduler_file: Path | None = None
    resume: bool = False
    jacobian_stride: int | None = None


def register(sub: Any) -> None:
    p = common.add_command(sub, __doc__, spec_from_args, run)
    common.add_vehicle_option(p)
    from sweeps.atlas_periodic import PERIODIC_PATHS

    p.add_argument("--trajectory", default="helix", choices=("helix", *PERIODIC_PATHS),
                   help="helix: the yaw-tangent helix (relative equilibria); or a periodic path whose tilt and "
                        "heading change along it (Floquet theory; its size is --radius, default "
                        f"{DEFAULT_PATH_SIZE:g} m)")
    p.add_argument("--tilts", type=float, nargs="+", default=None,
                   help=f"helix tilts [deg] (default {' '.join(f'{t:g}' for t in AtlasSpec.tilts)})")
    p.add_argument("--peak-tilts", type=float, nargs="+", default=None, metavar="DEG",
                   help="a periodic path's peak tilts [deg], each > 0 (default "
                        f"{' '.join(f'{t:g}' for t in DEFAULT_PEAK_TILTS)})")
    p.add_argument("--kp-range", type=float, nargs=3, default=None, metavar=("MIN", "MAX", "N"),
                   help="log-spaced K_p grid [1/s^2] (default: from the vehicle, said in the output; 32 points on the "
                        "helix, 16 on a periodic path)")
    p.add_argument("--kd-range", type=float, nargs=3, default=None, metavar=("MIN", "MAX", "N"),
                   help="log-spaced K_d grid [1/s] (default: from the vehicle)")
    common.add_field_options(p, FlightSetup, ("plant_name", "allocation"), defaults={"plant_name": DEFAULT_PLANT},
                             helps={"plant_name": "analytic-rotors: the vehicle's rotor states, motor lag and the "
                                                  "reaction allocation; analytic: the paper's N-E plant"},
                             extra={"plant_name": {"choices": ATLAS_PLANTS},
                                    "allocation": {"choices": ("auto", *ALLOCATIONS)}})
    p.add_argument("--yaw-ratio", type=float, default=1.0, metavar="R",
                   help="yaw loop bandwidth relative to roll/pitch: yaw flies R^2 K_p, R K_d, R^3 K_i (default 1: "
                        "the same gains on every axis)")
    common.add_trajectory_options(p, choices=(), helix=("radius", "climb"), yaw=False)
    p.set_defaults(radius=None)  # the helix's 5 m, a periodic path's DEFAULT_PATH_SIZE (spec_from_args)
    for action in p.options:
        if action.dest == "radius":
            action.help = (f"helix radius, or a periodic path's size (the registry's radius) [m] (default "
                           f"{TrajectorySpec.radius:g} on the helix, {DEFAULT_PATH_SIZE:g} on a path)")
    common.add_gain_options(p, ("kp_pos", "kd_pos"))
    common.add_rate_option(p)
    common.add_field_options(p, FlightSetup, ("plant_step", "integrator", "sequence"),
                             helps={"sequence": "Euler sequence: ZYX or ZXY (Tait-Bryan, first rotation about z)"},
                             extra={"integrator": {"choices": INTEGRATORS}})
    p.add_argument("--verify", type=int, default=0, metavar="N",
                   help="check N cells drawn across the atlas by simulated bisection (fbl boundary on the same "
                        "plant); the atlas must agree within 1 %%")
    p.add_argument("--verify-duration", type=float, default=AtlasSpec.verify_duration,
                   help="first flight horizon [s] of the simulated checks")
    p.add_argument("--seed", type=int, default=0, help="seed of the verification draw")
    p.add_argument("--pdf", action="store_true", help="also write the figure as PDF")
    common.add_output_options(p)
    d = p.group("a periodic path's chunks: processes, Dask and resuming")
    d.add_argument("--processes", type=int, default=None, metavar="N",
                   help="local processes the chunks run on (default: the CPU count; the Floquet engine uses one "
                        "core each)")
    d.add_argument("--chunk-pairs", type=int, default=None, metavar="M",
                   help="gain pairs per chunk (one peak tilt, both compensations; default 32)")
    d.add_argument("--jacobian-stride", type=int, default=None, metavar="S",
                   help="ticks between the tick Jacobians taken by finite differences, the others interpolated by "
                        "cubics (default 16; 1: every tick's, the exact ablation, about 2.5x slower)")
    common.add_scheduler_options(d)
    d.add_argument("--resume", action="store_true",
                   help="reuse the chunks already stored in OUT/chunks by the same configuration (an interrupted "
                        "run); needs --out")


def _range(name: str, r: list[float] | None) -> tuple[float, float, int] | None:
    if r is None:
        return None
    lo, hi, n = r
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
        raise ParameterError(name, f"{lo:g} {hi:g}", "0 < MIN <= MAX, finite")
    if not (float(n).is_integer() and 1 <= n <= 4096):
        raise ParameterError(name + " N", f"{n:g}", "a whole number of grid points in [1, 4096]")
    return float(lo), float(hi), int(n)


def spec_from_args(args: argparse.Namespace) -> AtlasSpec:
    """The :class:`AtlasSpec` of the parsed options (checked before any work)."""
    from fbl.analysis.penalty import check_peak_tilts_deg
    from sweeps.atlas import check_atlas_sequence
    from sweeps.atlas_periodic import PERIODIC_GRID
    from sweeps.tilt import check_tilts

    periodic = args.trajectory != "helix"
    tilts_name = "--peak-tilts" if periodic else "--tilts"
    if periodic and args.tilts is not None:
        raise ParameterError("--tilts", " ".join(f"{t:g}" for t in args.tilts),
                             f"--peak-tilts with --trajectory {args.trajectory} (--tilts are the helix's)")
    if not periodic and args.peak_tilts is not None:
        raise ParameterError("--peak-tilts", " ".join(f"{t:g}" for t in args.peak_tilts),
                             "--tilts on the helix, or a periodic --trajectory (lissajous, circle-fixed-heading, "
                             "lemniscate)")
    if periodic:
        tilts = list(DEFAULT_PEAK_TILTS) if args.peak_tilts is None else args.peak_tilts
        check_peak_tilts_deg("--peak-tilts", tilts)
    else:
        tilts = list(AtlasSpec.tilts) if args.tilts is None else args.tilts
        for name in ("processes", "chunk_pairs", "scheduler", "scheduler_file", "jacobian_stride"):
            if getattr(args, name) is not None:
                raise ParameterError("--" + name.replace("_", "-"), getattr(args, name),
                                     "a periodic --trajectory (the helix atlas is one batched linearisation)")
        if args.resume:
            raise ParameterError("--resume", True, "a periodic --trajectory (the helix atlas has no chunks)")
    if args.radius is None:
        args.radius = DEFAULT_PATH_SIZE if periodic else TrajectorySpec.radius
    check_tilts(tilts_name, tilts)
    kp_range, kd_range = _range("--kp-range", args.kp_range), _range("--kd-range", args.kd_range)
    n = PERIODIC_GRID if periodic else 32
    n_kp = kp_range[2] if kp_range else n
    n_kd = kd_range[2] if kd_range else n
    cells = len(tilts) * n_kp * n_kd * 2
    if cells > MAX_CELLS:
        raise ParameterError(f"{tilts_name} x --kp-range N x --kd-range N", cells,
                             f"at most {MAX_CELLS} cells (x 2 compensations); lower N or the number of tilts")
    for name, v in (("--radius", args.radius), ("--rate", args.rate), ("--plant-step", args.plant_step),
                    ("--verify-duration", args.verify_duration)):
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(name, v, "a finite value > 0")
    check_yaw_ratio(args.yaw_ratio, "--yaw-ratio")
    if not (0 <= args.verify <= 1000):
        raise ParameterError("--verify", args.verify, "a number of cells in [0, 1000]")
    processes = (os.cpu_count() or 1) if args.processes is None else args.processes
    if not 1 <= processes <= 256:
        raise ParameterError("--processes", processes, "a number of local processes in [1, 256]")
    if args.jacobian_stride is not None and not 1 <= args.jacobian_stride <= 1000:
        raise ParameterError("--jacobian-stride", args.jacobian_stride, "ticks in [1, 1000]")
    if args.chunk_pairs is not None and not 1 <= args.chunk_pairs <= 4096:
        raise ParameterError("--chunk-pairs", args.chunk_pairs, "gain pairs per chunk in [1, 4096]")
    if args.resume and (args.no_files or args.out is None):
        raise ParameterError("--resume", True, "--out DIR, the output directory of the run to resume (its chunks "
                             "are in DIR/chunks)")
    if args.resume and not (args.out / "chunks").is_dir():
        raise ParameterError("--resume", str(args.out), "an output directory holding chunks/ (an interrupted run "
                             "with the same options)")
    if args.scheduler_file is not None and args.scheduler is not None:
        raise ParameterError("--scheduler-file", str(args.scheduler_file), "given without --scheduler")
    helix = common.trajectory_spec_from_args(args)
    setup = common.setup_from_args(args, helix)
    if periodic:
        kin.check_body_axis(setup.sequence)
    else:
        check_atlas_sequence(setup.sequence)
    check_tilts(tilts_name, tilts, setup.vehicle)  # and below the tilt the vehicle's thrust can hold
    if periodic:  # and a path whose rotor demand the vehicle can meet (fbl.control.feasibility)
        from fbl.control.feasibility import check_flyable

        for t in tilts:
            check_flyable(setup.vehicle, TrajectorySpec(name=args.trajectory, radius=args.radius, peak_tilt=t),
                          setup.rate, setup.sequence, tilt_name="--peak-tilts")
    return AtlasSpec(setup=setup, helix=helix, tilts=tuple(tilts),
                     kp_range=kp_range, kd_range=kd_range, gains=common.gains_from_args(args), verify=args.verify,
                     yaw_ratio=float(args.yaw_ratio),
                     verify_duration=args.verify_duration, seed=args.seed,
                     formats=("png", "pdf") if args.pdf else ("png",), output=common.output_from_args(args),
                     trajectory=args.trajectory, processes=processes, chunk_pairs=args.chunk_pairs,
                     scheduler=args.scheduler, scheduler_file=args.scheduler_file, resume=bool(args.resume),
                     jacobian_stride=args.jacobian_stride)


def _grid(r: tuple[float, float, int] | None) -> np.ndarray | None:
    return None if r is None else np.geomspace(r[0], r[1], r[2])


def _fmt(p: float | None) -> str:
    return "   n/a" if p is None else f"{100 * p:5.1f}%"


def summary_of(a, ref, pub, ver) -> dict:
    """The JSON object the command prints and writes (summary.json)."""
    from sweeps.atlas import E_REF, coupled_rule, rotation_rule

    rule, coupled = rotation_rule(a), coupled_rule(a)
    per_tilt = []
    for t, tilt in enumerate(a.tilts_deg):
        pen = a.penalty[t][a.flyable[t]]
        per_tilt.append({"tilt_deg": float(tilt), "flyable_cells": int(a.flyable[t].sum()),
                         "penalty_min": float(pen.min()) if pen.size else None,
                         "penalty_median": float(np.median(pen)) if pen.size else None,
                         "penalty_max": float(pen.max()) if pen.size else None,
                         "el_no_stable_fraction": float(np.mean(pen >= 1.0)) if pen.size else None,
                         "max_flyable_kpkd": a.max_flyable_kpkd(t), "reference_tuning": ref[t],
                         "el_no_stable_where_pd_margin_below_tilt": None if np.isnan(rule[t]) else float(rule[t]),
                         "el_no_stable_where_coupled_pd_loop_unstable":
                             None if np.isnan(coupled[t]) else float(coupled[t])})
    return a.as_dict() | {"per_tilt": per_tilt, "published_tunings": pub, "e_ref_rad": E_REF,
                          "verification": None if ver is None else ver.as_dict()}


def _compute(spec: AtlasSpec, out: Path | None, g: dict):
    """The atlas of the spec; a periodic path's chunks stored in OUT/chunks as they finish."""
    from sweeps.atlas import atlas

    setup, o = spec.setup, spec.output
    args = (spec.tilts, _grid(spec.kp_range), _grid(spec.kd_range), setup.plant_name, spec.helix.radius,
            spec.helix.climb, g["kp_pos"], g["kd_pos"], setup.rate, setup.plant_step, setup.integrator,
            setup.sequence, setup.allocation)
    if spec.trajectory == "helix":
        return atlas(setup.vehicle, *args, yaw_ratio=spec.yaw_ratio)
    from sweeps.atlas_periodic import DEFAULT_CHUNK_PAIRS, PERIODIC_GRID

    checkpoint = None if out is None else out / "chunks"
    client = common.scheduler_from(spec.scheduler, spec.scheduler_file, o.quiet or o.json, "atlas")
    pairs = (spec.kp_range[2] if spec.kp_range else PERIODIC_GRID) * (spec.kd_range[2] if spec.kd_range
                                                                        else PERIODIC_GRID)
    bar = common.progress_bar(o, len(spec.tilts) * math.ceil(pairs / (spec.chunk_pairs or DEFAULT_CHUNK_PAIRS)),
                              f"atlas on the {spec.trajectory}", unit="chunk")
    try:  # Ctrl-C keeps the stored chunks (fbl.cli.app.interrupted_message says how to resume)
        return atlas(setup.vehicle, *args, yaw_ratio=spec.yaw_ratio, trajectory=spec.trajectory,
                     processes=spec.processes, client=client, checkpoint=checkpoint, resume=spec.resume,
                     chunk_pairs=spec.chunk_pairs, progress=bar, jacobian_stride=spec.jacobian_stride)
    finally:
        if bar is not None:
            bar.close()
        if hasattr(client, "close"):  # a Client made from --scheduler-file
            client.close()


def run(spec: AtlasSpec) -> int:
    """Compute the atlas, write it, report; returns the exit status (1 if a verification fails)."""
    from sweeps.atlas import published_penalties
    from sweeps.atlas_outputs import write_atlas
    from sweeps.atlas_tuning import reference_tuning
    from sweeps.atlas_verify import verify_cells

    t0 = time.perf_counter()
    o = spec.output
    setup, g = spec.setup, scalar_gains(spec.gains)
    vehicle = setup.vehicle
    with output_dir(o, "atlas") as out:
        common.netcdf_notice(o, "atlas.nc")  # before the work: the netCDF copy needs xarray
        a = _compute(spec, out, g)
        ref = reference_tuning(a)
        pub = published_penalties(a)
        ver = None
        if spec.verify:
            def show(row: dict) -> None:
                if not o.json and not o.quiet:
                    d = row["difference"]
                    print(f"  verify tilt {row['tilt_deg']:4.1f} K_p {row['kp']:9.4g} K_d {row['kd']:8.4g} "
                          f"{row['comp']:>3}: atlas {row['atlas']:10.5g}  simulated {row['simulated']:10.5g}  "
                          + (f"{100 * d:+6.2f}%" if d is not None else "") + ("" if row["status"] == "ok"
                                                                              else f" ({row['status']})"),
                          file=sys.stderr, flush=True)
                    if row.get("miss") and row["status"] != "saturated":
                        print(f"    miss: {row['miss']}", file=sys.stderr, flush=True)

            ver = verify_cells(a, spec.verify, spec.seed, spec.verify_duration, progress=show)
        summary = summary_of(a, ref, pub, ver) | {"command_wall_s": time.perf_counter() - t0}
        if out is not None:
            marks = [{"label": r["label"], "kp": r["kp"], "kd": r["kd"]} for r in pub]
            written = write_atlas(a, out, o.config, summary, marks, spec.formats, ref)
    if o.json:
        emit_json(summary | {"out": str(out) if out else None})
    else:
        print(f"{vehicle.name}: {a.tilts_deg.size} tilts x {a.kp.size} K_p x {a.kd.size} K_d x 2 compensations "
              f"on {a.settings.plant} in {a.wall_s:.1f} s (K_p {a.kp[0]:.4g}..{a.kp[-1]:.4g}, "
              f"K_d {a.kd[0]:.4g}..{a.kd[-1]:.4g})")
        print(" tilt [deg]  flyable  penalty min / median / max  E-L none  reference tuning (K_p/K_d: penalty)")
        for row in summary["per_tilt"]:
            r = row["reference_tuning"]
            rt = "none" if r is None else f"{r['kp']:.4g}/{r['kd']:.4g}: {_fmt(r['penalty'])}"
            none = "" if row["el_no_stable_fraction"] is None else f"{100 * row['el_no_stable_fraction']:5.1f}%"
            print(f"{row['tilt_deg']:10.1f}  {row['flyable_cells']:7d}  {_fmt(row['penalty_min'])} / "
                  f"{_fmt(row['penalty_median'])} / {_fmt(row['penalty_max'])}  {none:>8}  {rt}")
        for p in pub:
            cells = ", ".join(f"{x['tilt_deg']:g} deg: " + (_fmt(x["penalty"]).strip() if x["penalty"] is not None
                                                           else f"c-E-L {x['status_cel']}") for x in p["tilts"])
            print(f"published {p['label']} ({p['kp']:g}/{p['kd']:g}): {cells}")
        if ver is not None:
            print(f"verification: {sum(ver.agree)} of {len(ver.rows)} cells within {100 * ver.tolerance:g} % "
                  f"({ver.unconfirmed} with the simulation's horizon check unresolved)")
        if out is not None:
            print(f"wrote {out}/" + ", ".join(p.name for p in written))  # what was written (atlas.nc with xarray)
    return 0 if ver is None or ver.passed else 1
