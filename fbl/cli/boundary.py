"""``fbl boundary``: find the K_i stability boundary by bisection, with theory.

Bisection on K_i (candidates flown as one batch per round) with the growth-rate detector; the bracket widens
both ways, the kick is halved while flights at its ends clip their rotor speeds, and the bracket is confirmed
with flights twice as long (the horizon extended until the verdicts agree). Reports the Routh-Hurwitz,
sampled-data and linearised boundaries too.

The largest stable K_i, found by batched bisection, next to linear theory.

Parse -> :class:`BoundarySpec` -> :func:`run`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from fbl.analysis.bisection import check_rtol
from fbl.analysis.boundary import check_candidates, check_kick, check_max_duration
from fbl.cli import common
from fbl.cli.common import OutputSpec, emit_json, output_dir, progress_bar, scalar_gains
from fbl.control.compensation import COMPENSATIONS, CompensationName
from fbl.control.controller import Gains, check_yaw_ratio
from fbl.sim.budget import check_budget, flight_bytes
from fbl.sim.setup import FlightSetup
from trajectories.registry import TRAJECTORIES

if TYPE_CHECKING:
    from fbl.analysis.linear_engine import TabulatedTrajectory


@dataclass(frozen=True)
class BoundarySpec:
    """One bisection of ``fbl boundary`` (:func:`fbl.analysis.boundary.simulated_boundary`): the setup, the
    compensation, the ``gains`` (their K_i is not used: it is what is found), the bisection's relative tolerance,
    candidates per round, whether the kick may be halved (``lower_kick``), whether the bracket is confirmed with
    longer flights (``check_horizon``, up to ``max_duration`` [s]), whether a zero kick is accepted
    (``allow_zero_kick``), and yaw's loop bandwidth relative to roll/pitch (``yaw_ratio``: yaw flies r^2 K_p,
    r K_d, r^3 K_i; the boundary found is roll/pitch's K_i)."""

    setup: FlightSetup
    comp: str = CompensationName.CEL.value
    gains: Gains = field(default_factory=Gains)
    tolerance: float = 1e-3
    candidates: int = 8
    lower_kick: bool = True
    check_horizon: bool = True
    max_duration: float | None = None
    allow_zero_kick: bool = False
    yaw_ratio: float = 1.0
    output: OutputSpec = field(default_factory=OutputSpec)


def register(sub: Any) -> None:
    p = common.add_command(sub, __doc__, spec_from_args, run)
    p.add_argument("--comp", choices=tuple(COMPENSATIONS), default=BoundarySpec.comp, help="compensation")
    p.add_argument("--tolerance", type=float, default=BoundarySpec.tolerance,
                   help="relative tolerance of the bisection")
    p.add_argument("--candidates", type=int, default=BoundarySpec.candidates,
                   help="K_i values flown per bisection round")
    p.add_argument("--keep-kick", action="store_true",
                   help="do not halve the kick when flights at the bracket's ends clip their rotor speeds (the "
                        "result is then marked 'saturated' instead)")
    p.add_argument("--no-horizon-check", action="store_true",
                   help="do not confirm the bracket with flights twice as long (nor extend the horizon)")
    p.add_argument("--max-duration", type=float, default=None,
                   help="longest flight [s] the horizon check may use (default 16 x --duration)")
    p.add_argument("--allow-zero-kick", action="store_true",
                   help="accept --kick 0 0 0 (refused otherwise: without a kick a run started on the reference may "
                        "never leave its equilibrium, and every K_i looks stable)")
    common.add_gain_options(p)
    p.add_argument("--yaw-ratio", type=float, default=BoundarySpec.yaw_ratio, metavar="R",
                   help="yaw loop bandwidth relative to roll/pitch: yaw flies R^2 K_p, R K_d, R^3 K_i; the boundary "
                        "is roll/pitch's K_i (default 1)")
    common.add_flight_options(p, plant="analytic", duration=8.0, trajectories=TRAJECTORIES)
    common.add_output_options(p)


def spec_from_args(args: argparse.Namespace) -> BoundarySpec:
    """The :class:`BoundarySpec` of the parsed options (the bisection's and the horizon's checked here, under the
    options' names, before any flight)."""
    setup = common.setup_from_args(args)
    yaw_ratio = check_yaw_ratio(args.yaw_ratio, "--yaw-ratio")
    check_rtol(args.tolerance, "--tolerance")
    check_candidates(args.candidates, "--candidates")
    setup.detector.check_duration(setup.duration, "--duration")
    if not args.allow_zero_kick:
        check_kick(setup.kick, "--kick", "--allow-zero-kick")
    longest = check_max_duration(args.max_duration, setup.duration, "--max-duration")
    horizon = longest if not args.no_horizon_check else setup.duration
    check_budget("--candidates/--max-duration", f"{args.candidates} x {horizon:g} s",
                 flight_bytes(max(args.candidates, 2), horizon * setup.rate, windows=horizon / setup.detector.window),
                 "use fewer --candidates or a shorter --max-duration",
                 member_steps=args.candidates * horizon * setup.rate)
    return BoundarySpec(setup=setup, comp=args.comp, gains=common.gains_from_args(args), tolerance=args.tolerance,
                        candidates=args.candidates,
                        lower_kick=not args.keep_kick, check_horizon=not args.no_horizon_check,
                        max_duration=args.max_duration, allow_zero_kick=args.allow_zero_kick,
                        yaw_ratio=yaw_ratio, output=common.output_from_args(args))


def run(spec: BoundarySpec) -> int:
    """Bisect, compare with theory, write boundary.json and the dataset, report; returns the exit status."""
    from sweeps.boundary_study import NETCDF_FILE

    with output_dir(spec.output, "boundary") as out:  # made and checked writable before the flights
        common.netcdf_notice(spec.output, NETCDF_FILE)  # before the flights: boundary.nc needs xarray
        return _run(spec, out)


def _run(spec: BoundarySpec, out: Path | None) -> int:
    from fbl.analysis.boundary import simulated_boundary
    from fbl.io.results import provenance, staged_files, write_json
    from sweeps.boundary_study import RESULT_FILES, boundary_dataset, write_boundary_dataset

    setup, o, comp = spec.setup, spec.output, spec.comp
    g = scalar_gains(spec.gains)
    kp, kd, kp_pos, kd_pos = g["kp"], g["kd"], g["kp_pos"], g["kd_pos"]
    bar = progress_bar(o, None, "boundary", unit="round")  # on stderr, also with --json (a terminal only)

    def on_round(entry: dict) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{sum(entry['stable'])}/{len(entry['stable'])} stable at K_i "
                                f"{min(entry['ki']):.6g} .. {max(entry['ki']):.6g}")

    try:
        res = simulated_boundary(setup, comp, kp, kd, kp_pos, kd_pos, rtol=spec.tolerance,
                                 candidates=spec.candidates, on_round=on_round, lower_kick=spec.lower_kick,
                                 check_horizon=spec.check_horizon, max_duration=spec.max_duration,
                                 allow_zero_kick=spec.allow_zero_kick, yaw_ratio=spec.yaw_ratio)
    finally:
        if bar is not None:
            bar.close()
    th: dict[str, Any] = axis_theories(kp, kd, setup.rate, spec.yaw_ratio)
    lin_plant = linearized_plant(setup.plant_name)
    th |= linearized_theory(setup, comp, kp, kd, kp_pos, kd_pos, lin_plant, spec.yaw_ratio, res.ki_boundary)
    theory_name = "linearized" if th["linearized"] is not None else "sampled_axis"
    ref = th[theory_name]
    gap: float | None
    if ref > 0:
        gap = res.ki_boundary / ref - 1.0
    else:  # the theory has no stable K_i either: no gap if the simulation agrees, else none defined
        gap = 0.0 if res.ki_boundary == 0.0 else None
    obj = {"comp": comp, "kp": kp, "kd": kd, "ki_boundary": res.ki_boundary, "status": res.status,
           "tolerance": spec.tolerance, "theory": ref, "theories": th, "bracket": [res.ki_stable, res.ki_unstable],
           "relative_gap_to_theory": gap, "theory_name": theory_name,
           "theories_leave_out": theories_leave_out(setup.plant_name, setup.vehicle, lin_plant),
           "theory_plant": {"linearized": lin_plant}, "plant": setup.plant_name, "yaw_ratio": spec.yaw_ratio,
           "flights": res.flights,
           "kick_rad": list(res.kick), "saturated": res.saturated, "horizon_s": res.horizon,
           "horizon_checked_s": res.horizon_checked,
           "verdict": {"ki_stable": _verdict_at(res, res.ki_stable), "ki_unstable": _verdict_at(res, res.ki_unstable)}}
    written = []
    if out is not None:
        # all the files or none (Ctrl-C while writing leaves out as it was); the set replaced as a whole
        with staged_files(out, ("boundary.json", *RESULT_FILES)) as stage:
            names = [write_json(stage / "boundary.json", obj | {"history": res.history, "config": o.config,
                                                                "setup": setup.as_dict(),
                                                                "provenance": provenance()}).name]
            names += [p.name for p in write_boundary_dataset(boundary_dataset(res, setup, comp, kp, kd, kp_pos,
                                                                              kd_pos, th, o.config), stage)]
        written = [out / n for n in names]
    if o.json:
        emit_json(obj | {"out": str(out) if out else None, "files": [str(p) for p in written]})
    else:
        if res.status == "no stable K_i":
            print(f"{comp}: no stable K_i: unstable at every K_i flown, down to {res.ki_unstable:.6g} "
                  f"({res.flights} flights on the {setup.plant_name} plant); K_i boundary 0")
        else:
            print(f"{comp}: K_i boundary {res.ki_boundary:.6g} (bracket {res.ki_stable:.6g} .. "
                  f"{res.ki_unstable:.6g}, {res.flights} flights on the {setup.plant_name} plant)")
        print(f"  kick {res.kick[0]:g}, {res.kick[1]:g}, {res.kick[2]:g} rad; horizon {res.horizon:g} s"
              + (f", verdicts confirmed with {res.horizon_checked:g} s flights" if res.horizon_checked else ""))
        if res.status == "saturated":
            print("  WARNING: flights at the bracket's ends clipped their rotor speeds at the kick used: this is the "
                  "boundary of a saturating loop, not the small-signal boundary")
        elif res.status == "horizon not resolved":
            print("  WARNING: the verdicts near the boundary still changed at the longest horizon tried")
        lin = (f"{th['linearized']:.6g}" if th["linearized"] is not None
               else f"not computed ({th.get('linearized_error', 'no result')})")
        print(f"  theory: Routh-Hurwitz {th['routh_hurwitz']:.6g}, sampled axis loop {th['sampled_axis']:.6g}, "
              f"linearised closed loop ({lin_plant} plant) {lin}; the gap is to the {theory_name} theory")
        for name, left in obj["theories_leave_out"].items():
            if left:
                print(f"    {name} leaves out: " + "; ".join(left))
        if out is not None:
            print(f"wrote {out}/" + ", ".join(p.name for p in written))
    return 0


def linearized_theory(setup: Any, comp: str, kp: float, kd: float, kp_pos: float, kd_pos: float, lin_plant: str,
                      yaw_ratio: float, simulated: float) -> dict[str, Any]:
    """The linearised theory of the flight: at the relative equilibrium (hover, a helix flown along its tangent,
    :func:`fbl.analysis.theory.linear_boundary`) or, on a periodic reference, along its periodic orbit (Floquet:
    :func:`fbl.analysis.floquet.periodic_boundary`, its search started around the simulated boundary).  Keys
    ``linearized`` (None where it could not be computed, with ``linearized_error``) and ``linearized_method``;
    Floquet adds ``floquet`` (period in ticks, orbit residual, orbits solved)."""
    from fbl.analysis import theory
    from fbl.analysis.floquet import periodic_boundary
    from fbl.analysis.linear_engine import LoopSettings, is_relative_equilibrium

    reference = cast("TabulatedTrajectory", setup.trajectory)  # the registry's shapes tabulate their rows
    out: dict[str, Any] = {}
    try:
        if is_relative_equilibrium(reference, setup.sequence):
            out["linearized_method"] = "relative equilibrium"
            out["linearized"] = theory.linear_boundary(setup.vehicle, comp, reference, kp, kd, kp_pos, kd_pos,
                                                       setup.rate, setup.plant_step, setup.integrator,
                                                       setup.sequence, plant=lin_plant,
                                                       allocation=setup.allocation, yaw_ratio=yaw_ratio)
        else:
            out["linearized_method"] = "floquet"
            settings = LoopSettings(replace(setup, plant_name=lin_plant), yaw_ratio=yaw_ratio)
            kpkd = kp * kd
            bracket = (0.8 * simulated / kpkd, 1.25 * simulated / kpkd) if simulated > 0 else (0.05, 1.2)
            fb = periodic_boundary(settings, reference, comp, kp, kd, kp_pos, kd_pos, bracket=bracket)
            out["linearized"] = fb.pop("ki") if fb["status"] != "no upper bound" else None
            out["floquet"] = fb
    except Exception as exc:  # noqa: BLE001 - reported, not hidden
        out["linearized"] = None
        out["linearized_error"] = str(exc)
    return out


def axis_theories(kp: float, kd: float, rate: float, yaw_ratio: float = 1.0) -> dict[str, float]:
    """The single-axis boundaries in roll/pitch's K_i [1/s^3]: Routh-Hurwitz (K_p K_d) and the sampled axis loop
    (:func:`fbl.analysis.theory.sampled_boundary`).  With a yaw ratio r yaw's loop is the axis loop of r^2 K_p,
    r K_d at r^3 K_i, so the whole loop's is the smaller of roll/pitch's and yaw's divided by r^3 (Routh-Hurwitz's
    r^3 K_p K_d / r^3 is K_p K_d for every r)."""
    from fbl.analysis import theory

    sampled = theory.sampled_boundary(kp, kd, rate)
    if yaw_ratio != 1.0:
        sampled = min(sampled, theory.sampled_boundary(yaw_ratio ** 2 * kp, yaw_ratio * kd, rate) / yaw_ratio ** 3)
    return {"routh_hurwitz": theory.routh_hurwitz_boundary(kp, kd), "sampled_axis": sampled}


def linearized_plant(plant: str) -> str:
    """The plant the linearised theory models for a flight on ``plant``: the plant itself where the engine
    linearises it (:data:`fbl.analysis.linear_engine.LINEAR_PLANTS`), else (MuJoCo) ``analytic-rotors``, the same
    rigid-body and rotor physics in closed form."""
    from fbl.analysis.linear_engine import LINEAR_PLANTS

    return plant if plant in LINEAR_PLANTS else "analytic-rotors"


def theories_leave_out(plant: str, vehicle: Any, lin_plant: str) -> dict[str, list[str]]:
    """What each reported theory leaves out of the loop flown on ``plant`` (an empty list: it models it)."""
    from plants import ROTOR_DYNAMICS

    rotors = []
    if plant in ROTOR_DYNAMICS:
        if vehicle.motor_time_constant > 0:
            rotors.append(f"the motor lag ({1e3 * vehicle.motor_time_constant:g} ms)")
        if vehicle.rotor_inertia > 0:
            rotors.append("the rotor momentum and reaction torque")
    axis = ["the outer position loop", "the inversion's error and the coupling of the axes (one ideal axis)"]
    lin = [] if lin_plant == plant else [f"what the {plant} plant has beyond the {lin_plant} plant (linearised "
                                         "there instead)"]
    return {"routh_hurwitz": ["the sampling (continuous time)", *axis, *rotors], "sampled_axis": [*axis, *rotors],
            "linearized": lin}


def _verdict_at(res: Any, ki: float) -> str | None:
    """The verdict of the last flight at ``ki`` in the bisection's history (None if K_i was not flown)."""
    for entry in reversed(res.history):
        for k, v in zip(entry["ki"], entry["verdict"], strict=True):
            if k == ki:
                return v
    return None
