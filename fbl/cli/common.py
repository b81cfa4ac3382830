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
import os
import re
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import Field, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from fbl.cli.config import CommandParser
from fbl.control.controller import ALLOCATIONS, Gains
from fbl.dynamics import kinematics as kin
from fbl.dynamics.integrators import INTEGRATORS
from fbl.dynamics.vehicle_toml import load_vehicle
from fbl.errors import FblError, ParameterError
from fbl.io.results import results_dir, to_jsonable, writable_dir
from fbl.sim.detector import DetectorSettings
from fbl.sim.setup import STARTS as SETUP_STARTS
from fbl.sim.setup import FlightSetup
from plants import PLANTS
from trajectories.registry import TrajectoryName, TrajectorySpec

#: The vehicle every command flies unless told otherwise (a preset of :data:`fbl.dynamics.presets.PRESETS`).
DEFAULT_VEHICLE = "paper-x"

#: The trajectories the closed-loop commands offer (``fbl fly``: all of :data:`trajectories.registry.TRAJECTORIES`).
BASIC_TRAJECTORIES = (TrajectoryName.HELIX.value, TrajectoryName.HOVER.value)

#: How the initial state is chosen (:func:`fbl.sim.closed_loop.initial_state`).
STARTS = SETUP_STARTS


# ------------------------------------------------------------------------------ options from dataclass fields
def dest_of(f: Field[Any]) -> str:
    """The dest of a dataclass field's option: its metadata's ``option`` where the option keeps a name the field
    no longer has (``FlightSetup.plant_name`` -> ``plant``, ``TrajectorySpec.name`` -> ``trajectory``), else the
    field's name."""
    return str(f.metadata.get("option", f.name))


def option_of(name: str) -> str:
    """The option of a dest: ``kp_pos`` -> ``--kp-pos``."""
    return "--" + name.replace("_", "-")


def field_help(f: Field[Any]) -> str:
    """A field's help text from its metadata: ``help``, then ``[unit]``, then ``note``."""
    m = f.metadata
    return (str(m.get("help", f.name)) + (f" [{m['unit']}]" if "unit" in m else "")
            + (f" {m['note']}" if "note" in m else ""))


def add_field_options(g: Any, cls: type, names: Sequence[str], *, defaults: dict[str, Any] | None = None,
                      helps: dict[str, str] | None = None, extra: dict[str, dict[str, Any]] | None = None) -> None:
    """One option per field ``names`` of the dataclass ``cls`` (into a parser or a group): ``--field-name``, its
    default the field's (or ``defaults[name]``), its help and unit the field's metadata (or ``helps[name]``), its
    type and number of values those of the default (a flag for a bool); ``extra[name]`` adds ``add_argument``
    arguments (``choices``, ``metavar``); the option is named by :func:`dest_of`."""
    by_name = {f.name: f for f in fields(cls)}
    for name in names:
        f = by_name[name]
        default = (defaults or {}).get(name, f.default)
        kwargs: dict[str, Any] = {"default": default, "help": (helps or {}).get(name) or field_help(f)}
        if isinstance(default, bool):
            kwargs["action"] = "store_true"
        elif isinstance(default, int | float):
            kwargs["type"] = type(default)
        elif isinstance(default, tuple):
            kwargs |= {"type": type(default[0]), "nargs": len(default)}
        more = dict((extra or {}).get(name, {}))
        g.add_argument(option_of(dest_of(f)), **(kwargs | more))


def values_of(args: argparse.Namespace, cls: type, names: Sequence[str] | None = None) -> dict[str, Any]:
    """The parsed values of the fields of ``cls`` that the command has options for (``names`` only, when given),
    by field name (each read from its option's dest, :func:`dest_of`)."""
    out = {}
    for f in fields(cls):
        dest = dest_of(f)
        if (names is None or f.name in names) and hasattr(args, dest):
            value = getattr(args, dest)
            out[f.name] = tuple(value) if isinstance(value, list) else value
    return out


def built(cls: type, **values: Any) -> Any:
    """``cls(**values)``, the library's :class:`ParameterError` for a field reported under its option's name."""
    try:
        return cls(**values)
    except ParameterError as exc:
        raise as_option(exc) from None


# ------------------------------------------------------------------------------ option declarations
#: The detector settings the flight commands have options for (:class:`DetectorSettings` fields).
DETECTOR_OPTIONS = ("window", "sigma_tol", "error_bound", "amplitude", "decay_tol")
#: Every gain (:class:`Gains` fields, in order): the gain options every command checks as typed, before they are
#: batched (:func:`check_gain_options`).
GAIN_OPTIONS = tuple(f.name for f in fields(Gains))
#: The gains but K_i (the options of the commands that find K_i, or fly several).
PD_GAINS = ("kp", "kd", "kp_pos", "kd_pos")


def add_vehicle_option(g: Any, help: str | None = None) -> None:
    """``--vehicle`` (into a parser or an argument group): :attr:`FlightSetup.vehicle`, default
    :data:`DEFAULT_VEHICLE`."""
    add_field_options(g, FlightSetup, ("vehicle",), defaults={"vehicle": DEFAULT_VEHICLE},
                      helps={"vehicle": help} if help else None)


def add_rate_option(g: Any) -> None:
    """``--rate``: the controller rate, :attr:`FlightSetup.rate` by default."""
    add_field_options(g, FlightSetup, ("rate",))


def add_trajectory_options(g: Any, *, choices: tuple[str, ...] = BASIC_TRAJECTORIES,
                           default: str = TrajectorySpec.name, help: str | None = None, yaw: bool = True,
                           helix: Sequence[str] = ("radius", "helix_rate", "climb", "peak_tilt")) -> None:
    """``--trajectory`` and the helix's ``--radius``, ``--helix-rate``, ``--climb``, ``--peak-tilt`` (and
    ``--yaw``): the fields of :class:`trajectories.registry.TrajectorySpec` with its defaults (``helix``: which of
    the helix's; no ``--trajectory`` when ``choices`` is empty: the helix)."""
    names = (("name",) if choices else ()) + tuple(helix) + (("yaw",) if yaw else ())
    add_field_options(g, TrajectorySpec, names, defaults={"name": default}, helps={"name": help} if help else None,
                      extra={"name": {"choices": choices}, "peak_tilt": {"type": float, "metavar": "DEG"}})


def add_flight_options(p: CommandParser, *, plant: str = FlightSetup.plant_name, duration: float = 20.0,
                       trajectories: tuple[str, ...] = BASIC_TRAJECTORIES,
                       trajectory_help: str | None = None) -> None:
    """Vehicle, plant, trajectory, timing and detector options: the fields of :class:`FlightSetup`,
    :class:`~trajectories.registry.TrajectorySpec` and :class:`DetectorSettings`, with their defaults."""
    g = p.group("vehicle and plant")
    add_vehicle_option(g)
    integrator = field_help(_field(FlightSetup, "integrator")) + ": " + ", ".join(INTEGRATORS)
    add_field_options(g, FlightSetup, ("plant_name", "allocation", "sequence", "rate", "plant_step", "integrator"),
                      defaults={"plant_name": plant}, helps={"integrator": integrator},
                      extra={"plant_name": {"choices": PLANTS},
                             "allocation": {"choices": ("auto", *ALLOCATIONS)}})
    t = p.group("trajectory")
    add_trajectory_options(t, choices=trajectories, help=trajectory_help)
    add_field_options(t, FlightSetup, ("start", "kick", "duration"), defaults={"duration": duration},
                      extra={"start": {"choices": STARTS}, "kick": {"metavar": ("DPHI", "DTHETA", "DPSI")}})
    add_field_options(p.group("divergence detector"), DetectorSettings, DETECTOR_OPTIONS)


def add_gain_options(p: CommandParser, names: Sequence[str] = PD_GAINS,
                     kp_help: str | None = None) -> None:
    """The gain options ``names`` (:class:`Gains` fields: ``--kp``, ``--kd``, ``--ki``, ``--kp-pos``,
    ``--kd-pos``) with its defaults."""
    g = p.group("gains (paper's values unpublished; K_p K_d = 16000 fits its K_i)")
    add_field_options(g, Gains, names, helps={"kp": kp_help} if kp_help else None)


def add_output_options(p: CommandParser) -> None:
    o = p.group("output")
    o.add_argument("--out", type=Path, default=None,
                   help="directory for figures, CSV and JSON (default: a fresh results/<command>-<time> folder)")
    o.add_argument("--no-files", action="store_true", help="write no files (with --json, print only)")
    o.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    o.add_argument("--quiet", action="store_true", help="no progress bars")


def add_scheduler_options(d: Any) -> None:
    """``--scheduler`` and ``--scheduler-file``: where a chunked command's chunks run (:func:`scheduler_from`)."""
    d.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the chunks as Dask tasks on this scheduler instead of here (needs the dask extra); "
                        "default: $DASK_SCHEDULER_ADDRESS if set, else here; 'local' runs here regardless")
    d.add_argument("--scheduler-file", type=Path, default=None, metavar="FILE.json",
                   help="the Dask scheduler's address from the file that 'dask scheduler --scheduler-file' "
                        "(or dask-jobqueue) wrote")


def scheduler_from(scheduler: str | None, scheduler_file: Path | None, quiet: bool, command: str) -> Any:
    """Where a chunked command's chunks run: None (here), a scheduler address, or a Dask Client from
    ``scheduler_file``; without either, ``$DASK_SCHEDULER_ADDRESS`` if set (said on stderr unless ``quiet``), and
    ``"local"`` runs them here regardless."""
    if scheduler_file is not None:
        if scheduler is not None:
            raise ParameterError("--scheduler-file", str(scheduler_file), "given without --scheduler")
        from sweeps.distributed import connect_scheduler_file

        return connect_scheduler_file(scheduler_file)
    if scheduler == "local":
        return None
    if scheduler is None and os.environ.get("DASK_SCHEDULER_ADDRESS"):
        address = os.environ["DASK_SCHEDULER_ADDRESS"]
        if not quiet:
            print(f"fbl {command}: note: running the chunks on the Dask scheduler {address} "
                  "(DASK_SCHEDULER_ADDRESS; --scheduler local runs them here)", file=sys.stderr)
        return address
    return scheduler


def _field(cls: type, name: str) -> Field[Any]:
    return next(f for f in fields(cls) if f.name == name)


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
    """``--trajectory`` with ``--radius``, ``--helix-rate``, ``--climb``, ``--yaw`` (the fields a command has no
    option for keep :class:`TrajectorySpec`'s defaults: a command without ``--yaw``, one that needs a relative
    equilibrium, gets the heading along the path; one without ``--trajectory`` the helix)."""
    values = values_of(args, TrajectorySpec)
    if "yaw" in values:
        values["yaw"] = yaw_from_args(args)
    return TrajectorySpec(**values)


def gains_from_args(args: argparse.Namespace, names: Sequence[str] = GAIN_OPTIONS) -> Gains:
    """The :class:`Gains` of the gain options ``names`` the command has (the others at their defaults)."""
    return built(Gains, **values_of(args, Gains, names))


def add_linear_plant_option(p: CommandParser, choices: Sequence[str] | None = None) -> None:
    """``--plant``: the plant a theory models and a check flies (``choices``, default
    :data:`fbl.analysis.linear_engine.LINEAR_PLANTS`), default None: the vehicle's own rotor physics, resolved by
    :func:`resolve_linear_plant`."""
    from fbl.analysis.linear_engine import LINEAR_PLANTS

    add_field_options(p, FlightSetup, ("plant_name",), defaults={"plant_name": None},
                      helps={"plant_name": "the plant modelled and flown: analytic-rotors, the vehicle's rotor "
                                           "states, motor lag and reaction torque; analytic, the paper's N-E plant "
                                           "(ideal motors); default: the vehicle's own rotor physics (analytic-rotors "
                                           "where it has a motor lag or rotor inertia)"},
                      extra={"plant_name": {"choices": tuple(choices or LINEAR_PLANTS)}})


def resolve_linear_plant(args: argparse.Namespace) -> None:
    """Set ``args.plant`` to the vehicle's own rotor physics where the user gave no ``--plant``."""
    from fbl.analysis.linear_engine import default_linear_plant

    if args.plant is None:
        args.plant = default_linear_plant(load_vehicle(args.vehicle))


def setup_from_args(args: argparse.Namespace, trajectory: TrajectorySpec | None = None) -> FlightSetup:
    """The FlightSetup the options describe (validated by the library, its errors under the options' names): the
    fields the command has options for, the others at their defaults; the reference ``trajectory`` (default: the
    one the options describe, :func:`trajectory_spec_from_args`)."""
    duration = getattr(args, "duration", FlightSetup.duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError("--duration", duration, "a finite flight time > 0 s")
    if not (math.isfinite(args.rate) and args.rate > 0):  # before anything counts ticks (progress bars)
        raise ParameterError("--rate", args.rate, "a finite control rate > 0 Hz")
    values = values_of(args, FlightSetup) | {"vehicle": load_vehicle(args.vehicle)}
    if "sequence" in values:
        values["sequence"] = kin.check_sequence(values["sequence"])
    detector = built(DetectorSettings, **values_of(args, DetectorSettings, DETECTOR_OPTIONS))
    traj = (trajectory or trajectory_spec_from_args(args)).build()
    return built(FlightSetup, **(values | {"trajectory": traj, "detector": detector}))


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
    """``--out``, ``--no-files``, ``--json``, ``--quiet`` and the configuration (:func:`config_of`); ``--out`` with
    ``--no-files`` is refused (every command: a directory given for files that will not be written)."""
    if args.no_files and args.out is not None:
        raise ParameterError("--out", str(args.out), "left out with --no-files (--no-files writes no files; "
                             "--out names where they go)")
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


def netcdf_notice(output: OutputSpec, name: str) -> bool:
    """Whether the command's netCDF copy ``name`` will be written; where it will not (xarray is not installed:
    :func:`fbl.io.dataset.netcdf_missing`) one line on stderr says so, before the work (not with ``--quiet``).
    Nothing is said when the command writes no files."""
    from fbl.io.dataset import netcdf_missing

    if output.no_files:
        return False
    why = netcdf_missing()
    if why is not None and not output.quiet:
        print(f"note: {name} will not be written: {why}; the .npz beside it holds the same dataset",
              file=sys.stderr, flush=True)
    return why is None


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


def as_command(spec_from_args: Callable[[argparse.Namespace], Any],
               run: Callable[[Any], int]) -> Callable[[argparse.Namespace], int]:
    """The argparse ``func`` of a command: parse -> spec -> run (the gain options checked first)."""

    def func(args: argparse.Namespace) -> int:
        check_gain_options(args)
        return run(spec_from_args(args))

    return func


def add_command(sub: Any, doc: str | None, spec_from_args: Callable[[argparse.Namespace], Any],
                run: Callable[[Any], int], *, help: str | None = None, description: str | None = None) -> CommandParser:
    r"""The parser of a command (a :class:`CommandParser` of the subparsers ``sub``) whose ``func`` is parse ->
    ``spec_from_args`` -> ``run`` (:func:`as_command`).

    Its module's docstring ``doc`` names it and says what it does, for ``--help``: it opens with
    ``\`\`fbl NAME\`\`: HELP.`` and its second paragraph is the description (``help`` and ``description``
    replace them).
    """
    paragraphs = [" ".join(part.split()) for part in (doc or "").split("\n\n")]
    head = re.match(r"``fbl (\S+)[^`]*``: (.*)", paragraphs[0])
    if head is None:
        raise ValueError(f"a command module's docstring opens with ``fbl NAME``: HELP, not {paragraphs[0]!r}")
    text = help or head.group(2).rstrip(".")
    about = description or (_plain(paragraphs[1]) if len(paragraphs) > 1 else text)
    p = sub.add_parser(head.group(1), help=text, description=about)
    p.set_defaults(func=as_command(spec_from_args, run))
    return p


def _plain(text: str) -> str:
    """reST markup as ``--help`` shows it: ``:role:`x``` and ````x```` as ``x``."""
    return re.sub(r"(?::\w+:)?``?([^`]+)``?", r"\1", text)


def scalar_gains(gains: Gains) -> dict[str, float]:
    """The five gains of a one-member :class:`Gains`, the same on every axis, as floats by name (what a study that
    takes scalar gains is given, and what a command reports)."""
    out = {}
    for name in GAIN_OPTIONS:
        arr = np.asarray(getattr(gains, name), dtype=float)
        if arr.size and not np.all(arr == arr.flat[0]):
            raise ParameterError(name, arr.tolist(), "one gain for every axis and batch member (a scalar)")
        out[name] = float(arr.flat[0])
    return out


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
