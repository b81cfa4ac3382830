"""What the commands share: the option declarations (defaults from the library's dataclasses), the output
options, and how parsed options become the library's objects (:class:`FlightSetup`, a trajectory).

A command is parse -> spec -> run: its module turns the parsed options into a spec (a dataclass: the
library's objects plus what the command reports and writes, :class:`OutputSpec`) and its ``run(spec)``
runs the study and writes its files; ``run`` is a plain function, callable from Python with a spec.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fbl.cli.config import HelpFormatter
from fbl.control.controller import ALLOCATIONS, Gains
from fbl.dynamics import kinematics as kin
from fbl.dynamics.integrators import INTEGRATORS
from fbl.dynamics.vehicle import load_vehicle
from fbl.errors import FblError, ParameterError
from fbl.io.results import results_dir, to_jsonable, writable_dir
from fbl.sim.setup import STARTS as SETUP_STARTS
from fbl.sim.setup import FlightSetup
from fbl.sim.stability import DetectorSettings
from plants import PLANTS
from trajectories.registry import TrajectoryName, TrajectorySpec

Formatter = HelpFormatter

#: The vehicle every command flies unless told otherwise (a preset of :data:`fbl.dynamics.vehicle.PRESETS`).
DEFAULT_VEHICLE = "paper-x"

#: The trajectories the closed-loop commands offer (``fbl fly``: all of :data:`trajectories.registry.TRAJECTORIES`).
BASIC_TRAJECTORIES = (TrajectoryName.HELIX.value, TrajectoryName.HOVER.value)

#: How the initial state is chosen (:func:`fbl.sim.closed_loop.initial_state`).
STARTS = SETUP_STARTS


# ------------------------------------------------------------------------------ option declarations
def add_vehicle_option(g: Any, help: str = "preset name or vehicle .toml file") -> None:
    """``--vehicle`` (into a parser or an argument group)."""
    g.add_argument("--vehicle", default=DEFAULT_VEHICLE, help=help)


def add_rate_option(g: Any, help: str = "controller rate [Hz] (zero-order hold)") -> None:
    """``--rate``: the controller rate, :attr:`FlightSetup.rate` by default."""
    g.add_argument("--rate", type=float, default=FlightSetup.rate, help=help)


def add_trajectory_options(g: Any, *, choices: tuple[str, ...] = BASIC_TRAJECTORIES,
                           default: str = TrajectorySpec.name, help: str = "reference trajectory",
                           yaw: bool = True) -> None:
    """``--trajectory`` and the helix's ``--radius``, ``--helix-rate``, ``--climb`` (and ``--yaw``), with the
    defaults of :class:`trajectories.registry.TrajectorySpec`."""
    g.add_argument("--trajectory", choices=choices, default=default, help=help)
    g.add_argument("--radius", type=float, default=TrajectorySpec.radius, help="helix radius [m]")
    g.add_argument("--helix-rate", type=float, default=TrajectorySpec.rate, help="helix angular rate [rad/s]")
    g.add_argument("--climb", type=float, default=TrajectorySpec.climb, help="helix climb rate [m/s]")
    if yaw:
        g.add_argument("--yaw", default=TrajectorySpec.yaw,
                       help="'tangent' (heading along the path) or a constant heading [rad]")


def add_flight_options(p: argparse.ArgumentParser, *, plant: str = FlightSetup.plant_name, duration: float = 20.0,
                       trajectories: tuple[str, ...] = BASIC_TRAJECTORIES,
                       trajectory_help: str = "reference trajectory") -> None:
    """Vehicle, plant, trajectory, timing and detector options (defaults: :class:`FlightSetup`,
    :class:`~trajectories.registry.TrajectorySpec`, :class:`DetectorSettings`)."""
    g = p.add_argument_group("vehicle and plant")
    add_vehicle_option(g)
    g.add_argument("--plant", choices=PLANTS, default=plant,
                   help="analytic: the paper's N-E truth plant; analytic-rotors: N-E with rotor dynamics "
                        "(reaction torque, motor lag); mujoco: multibody simulation of the same vehicle")
    g.add_argument("--allocation", choices=("auto", *ALLOCATIONS), default=FlightSetup.allocation,
                   help="rotor allocation: static (w^2 = A^+ [T, M], the paper's), reaction (also inverts the "
                        "rotors' reaction torque and the motor lag's share of the yaw torque); auto: reaction on "
                        "the plants with rotor dynamics when J_r > 0, static otherwise")
    g.add_argument("--sequence", default=FlightSetup.sequence, help="Euler sequence of eta")
    add_rate_option(g)
    g.add_argument("--plant-step", type=float, default=FlightSetup.plant_step, help="plant integration step [s]")
    g.add_argument("--integrator", default=FlightSetup.integrator, help="plant integrator: " + ", ".join(INTEGRATORS))
    t = p.add_argument_group("trajectory")
    add_trajectory_options(t, choices=trajectories, help=trajectory_help)
    t.add_argument("--start", choices=STARTS, default=FlightSetup.start,
                   help="start on the reference (matched state) or at rest at its first point")
    t.add_argument("--kick", type=float, nargs=3, default=FlightSetup.kick, metavar=("DPHI", "DTHETA", "DPSI"),
                   help="initial attitude perturbation [rad] that excites the attitude modes")
    t.add_argument("--duration", type=float, default=duration, help="flight time [s]")
    d = p.add_argument_group("divergence detector")
    d.add_argument("--window", type=float, default=DetectorSettings.window, help="envelope window [s]")
    d.add_argument("--sigma-tol", type=float, default=DetectorSettings.sigma_tol,
                   help="growth rate [1/s] above which a run is unstable")
    d.add_argument("--error-bound", type=float, default=DetectorSettings.error_bound,
                   help="attitude error [rad] at which a run is stopped as diverged")
    d.add_argument("--amplitude", type=float, default=DetectorSettings.amplitude,
                   help="attitude-error envelope [rad] above which a run that does not decay is a limit cycle "
                        "(not stable)")
    d.add_argument("--decay-tol", type=float, default=DetectorSettings.decay_tol,
                   help="decay rate [1/s] a run above --amplitude must exceed to count as decaying")


def add_gain_options(p: argparse.ArgumentParser, *, ki: bool = False,
                     kp_help: str = "attitude K_p [1/s^2]") -> None:
    """``--kp``, ``--kd`` (``--ki``), ``--kp-pos``, ``--kd-pos`` with the defaults of :class:`Gains`."""
    g = p.add_argument_group("gains (paper's values unpublished; K_p K_d = 16000 fits its K_i)")
    g.add_argument("--kp", type=float, default=Gains.kp, help=kp_help)
    g.add_argument("--kd", type=float, default=Gains.kd, help="attitude K_d [1/s]")
    if ki:
        g.add_argument("--ki", type=float, default=Gains.ki, help="attitude K_i [1/s^3]")
    g.add_argument("--kp-pos", type=float, default=Gains.kp_pos, help="position K_p [1/s^2]")
    g.add_argument("--kd-pos", type=float, default=Gains.kd_pos, help="position K_d [1/s]")


def add_output_options(p: argparse.ArgumentParser) -> None:
    o = p.add_argument_group("output")
    o.add_argument("--out", type=Path, default=None,
                   help="directory for figures, CSV and JSON (default: a fresh results/<command>-<time> folder)")
    o.add_argument("--no-files", action="store_true", help="write no files (with --json, print only)")
    o.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    o.add_argument("--quiet", action="store_true", help="no progress bars")


# ------------------------------------------------------------------------------ options -> objects
def yaw_from_args(args: argparse.Namespace) -> str | float:
    """``--yaw``: ``'tangent'`` or a heading [rad]."""
    if args.yaw == "tangent":
        return "tangent"
    try:
        return float(args.yaw)
    except ValueError as exc:
        raise ParameterError("--yaw", args.yaw, "'tangent' or a heading in radians") from exc


def trajectory_spec_from_args(args: argparse.Namespace) -> TrajectorySpec:
    """``--trajectory`` with ``--radius``, ``--helix-rate``, ``--climb``, ``--yaw`` (a command without ``--yaw``,
    one that needs a relative equilibrium, gets the heading along the path)."""
    yaw = yaw_from_args(args) if hasattr(args, "yaw") else TrajectorySpec.yaw
    return TrajectorySpec(name=args.trajectory, radius=args.radius, rate=args.helix_rate, climb=args.climb, yaw=yaw)


def setup_from_args(args: argparse.Namespace) -> FlightSetup:
    """The FlightSetup the options describe (validated by the library)."""
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise ParameterError("--duration", args.duration, "a finite flight time > 0 s")
    if not (math.isfinite(args.rate) and args.rate > 0):  # before anything counts ticks (progress bars)
        raise ParameterError("--rate", args.rate, "a finite control rate > 0 Hz")
    vehicle, trajectory = load_vehicle(args.vehicle), trajectory_spec_from_args(args).build()
    try:  # the library checks every field; its errors are reported under the option's name
        return FlightSetup(
            vehicle=vehicle, trajectory=trajectory,
            duration=args.duration, plant_name=args.plant, rate=args.rate, plant_step=args.plant_step,
            integrator=args.integrator, sequence=kin.check_sequence(args.sequence), start=args.start,
            kick=tuple(args.kick),
            detector=DetectorSettings(window=args.window, sigma_tol=args.sigma_tol, error_bound=args.error_bound,
                                      amplitude=args.amplitude, decay_tol=args.decay_tol),
            allocation=getattr(args, "allocation", FlightSetup.allocation),
        )
    except ParameterError as exc:
        raise as_option(exc) from None


def as_option(exc: ParameterError) -> ParameterError:
    """The library's :class:`ParameterError` for a field (``sigma_tol``) renamed to its option (``--sigma-tol``)."""
    if exc.name.startswith("-") or not exc.name.replace("_", "").isalnum():
        return exc
    return ParameterError("--" + exc.name.replace("_", "-"), exc.value, exc.valid, exc.detail)


def config_of(args: argparse.Namespace) -> dict:
    """The merged configuration of a command, for the result files."""
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
            if k != "func" and not k.startswith("_")}


# ------------------------------------------------------------------------------ output
@dataclass(frozen=True)
class OutputSpec:
    """Where and how a command reports.

    ``out``: the output directory (None: a fresh ``results/<command>-<time>`` folder); ``no_files``: write
    none; ``json``: print exactly one JSON object on stdout; ``quiet``: no progress bars; ``config``: the
    configuration the result files record (the merged options of the command line).
    """

    out: Path | None = None
    no_files: bool = False
    json: bool = False
    quiet: bool = False
    config: dict = field(default_factory=dict)


def output_from_args(args: argparse.Namespace) -> OutputSpec:
    """``--out``, ``--no-files``, ``--json``, ``--quiet`` and the configuration (:func:`config_of`)."""
    return OutputSpec(out=args.out, no_files=args.no_files, json=args.json, quiet=args.quiet, config=config_of(args))


@contextmanager
def output_dir(output: OutputSpec, label: str) -> Iterator[Path | None]:
    """The command's output directory, made and checked writable on entry (enter it before the work starts).

    ``out`` or a fresh ``results/<label>-<time>`` folder; None with ``no_files``.  A directory that
    cannot be made or written raises :class:`ParameterError` naming ``--out``.  A directory made here is
    removed again, if still empty, when the work fails or is interrupted (a result error, Ctrl-C, a file
    that could not be read or written).
    """
    if output.no_files:
        yield None
        return
    if output.out is not None:
        existed = Path(output.out).is_dir()
        path = writable_dir(output.out, "--out")
    else:
        existed, path = False, results_dir("results", label)
    try:
        yield path
    except (FblError, KeyboardInterrupt, OSError):
        if not existed:
            try:
                path.rmdir()  # only succeeds if empty
            except OSError:
                pass
        raise


#: The gain options (dest names) every command checks as typed, before they are batched (:func:`check_gain_options`).
GAIN_OPTIONS = ("kp", "ki", "kd", "kp_pos", "kd_pos")


def check_gain_options(args: argparse.Namespace) -> None:
    """Each gain option the command has must be finite and >= 0 (the controller's range, :class:`Gains`); the
    error names the option and the values as typed (not the batch a command builds from them)."""
    for dest in GAIN_OPTIONS:
        value = getattr(args, dest, None)
        if value is None:
            continue
        values = value if isinstance(value, list | tuple) else [value]
        if not all(isinstance(v, int | float) and math.isfinite(v) and v >= 0 for v in values):
            raise ParameterError("--" + dest.replace("_", "-"), value, "finite gains >= 0")


def as_command(spec_from_args: Callable[[argparse.Namespace], Any], run: Callable[[Any], int]) -> Callable:
    """The argparse ``func`` of a command: parse -> spec -> run (the gain options checked first)."""

    def func(args: argparse.Namespace) -> int:
        check_gain_options(args)
        return run(spec_from_args(args))

    return func


COMPILING = "compiling kernels (first run only)"


def progress_bar(output: Any, total: int | None, desc: str, unit: str = "tick"):
    """A tqdm bar on stderr, or None with ``output.quiet`` (--quiet) or when stderr is not a terminal.

    ``--json`` keeps it: the bar goes to stderr, the JSON to stdout.  Until the first tick
    completes the bar says :data:`COMPILING` (numba compiles the kernels on a first run, which
    can take a minute) and shows no rate; its clock starts at the first tick.
    """
    if output.quiet or not sys.stderr.isatty():
        return None
    return TickBar(total=total, desc=desc, unit=unit)


class TickBar:
    """A tqdm bar whose description reads "compiling kernels" until the first update."""

    def __init__(self, total: int | None, desc: str, unit: str = "tick") -> None:
        from tqdm import tqdm

        self.desc = desc
        self.unit = unit
        self.started = False
        self.bar = tqdm(total=total, desc=f"{desc}: {COMPILING}", unit=unit, leave=False,
                        bar_format="{desc} {elapsed}")

    def update(self, n: int = 1) -> None:
        if not self.started:
            self.started = True
            from tqdm import tqdm

            total = self.bar.total
            self.bar.close()  # a fresh bar: its clock and rate start now, after the compilation
            fmt = None if total is not None else "{desc}: {n} {unit}(s) in {elapsed}{postfix}"  # no rate, no total
            self.bar = tqdm(total=total, desc=self.desc, unit=self.unit, leave=False, bar_format=fmt)
        self.bar.update(n)

    def close(self) -> None:
        self.bar.close()

    def __getattr__(self, name: str):
        return getattr(self.bar, name)


def emit_json(obj: object) -> None:
    print(json.dumps(to_jsonable(obj), allow_nan=False))
