"""Stability checks for your own tests, one line each.

::

    from fbl.testing import assert_stable, assert_unstable, assert_ki_boundary
    from trajectories.shapes import Helix, Hover

    def test_corrected_compensation_tracks_the_helix():
        assert_stable("cel", ki=15.5e3, trajectory=Helix(5.0, 1.0, 0.5))

    def test_literature_compensation_is_unstable_there():
        assert_unstable("el", ki=15.5e3, trajectory=Helix(5.0, 1.0, 0.5))

    def test_hover_boundary_is_the_sampled_data_theory():
        assert_ki_boundary("cel", trajectory=Hover(), theory="sampled", within_percent=0.5)

Each function flies the closed loop (:func:`fbl.sim.closed_loop.fly`) and classifies
it with the package's growth-rate detector (:mod:`fbl.sim.stability`); a failed
assertion raises :class:`AssertionError` whose message says what was flown,
the growth rate of the attitude error (overall and per axis), where and why a
run diverged, and for a boundary the bracket found and its distance to the
theory.  Nothing here needs pytest; under pytest these frames are hidden from
the traceback.

What can be checked
-------------------
* ``compensation``: ``"el"``, ``"cel"``, ``"none"`` or your own callable
  ``comp(ctx, v) -> M`` (:mod:`fbl.control.compensation`), or a list of them (a batch);
  or pass a ready :class:`~fbl.control.controller.Controller` as ``controller=``.
* ``plant``: ``"analytic"`` (N-E truth), ``"mujoco"``, or any object with the
  :class:`plants.base.Plant` contract (batch size that of the controller).
* ``trajectory``: any object with ``__call__(t) -> Reference`` and
  ``batch_size`` (:mod:`trajectories.reference`); default the paper-like helix
  ``Helix(5, 1, 0.5)`` with the heading along the path.
* gains: a :class:`~fbl.control.controller.Gains` as ``gains=`` or the keywords
  ``kp, ki, kd, kp_pos, kd_pos`` (defaults those of :class:`~fbl.control.controller.Gains`).
* everything else of a :class:`~fbl.sim.setup.FlightSetup` as keywords
  (``duration``, ``rate``, ``plant_step``, ``integrator``, ``sequence``,
  ``start``, ``kick``, ``detector``), or a whole ``setup=``.

Defaults: the ``paper-x`` vehicle (assumed, see :func:`fbl.dynamics.vehicle.preset`), a
4 s flight at 1 kHz on the analytic plant.  Near a boundary the divergence is
slow (growth rates of 1e-3 1/s); a flight of a few seconds resolves a growth
rate of a few 1e-3 1/s, so check gains well away from the boundary with
:func:`assert_stable`, and the boundary itself with :func:`assert_ki_boundary`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from fbl.analysis import theory as _theory
from fbl.analysis.boundary import simulated_boundary
from fbl.control.controller import Controller, Gains
from fbl.dynamics.vehicle import Vehicle, load_vehicle
from fbl.errors import ParameterError
from fbl.sim.closed_loop import FlightResult, fly, initial_state
from fbl.sim.setup import FlightSetup
from fbl.sim.stability import growth_rate

__all__ = [
    "StabilityReport",
    "BoundaryReport",
    "check_stability",
    "assert_stable",
    "assert_unstable",
    "ki_boundary",
    "assert_ki_boundary",
    "THEORIES",
]

#: Theories :func:`assert_ki_boundary` compares with (or pass a number).
THEORIES = ("sampled", "routh-hurwitz", "linearized")

_AXES = ("phi", "theta", "psi")
_SETUP_FIELDS = ("duration", "rate", "plant_step", "integrator", "sequence", "start", "kick", "detector")


# ---------------------------------------------------------------- description
def _num(x: float) -> str:
    return f"{float(x):.6g}"


def _describe_value(v: object) -> str:
    if isinstance(v, np.ndarray):
        if v.size == 1:
            return _num(v.ravel()[0])
        if v.size <= 6 and np.issubdtype(v.dtype, np.number):
            return "[" + ", ".join(_num(x) for x in v.ravel()) + "]"
        return f"array{v.shape}"
    if isinstance(v, float):
        return _num(v)
    return repr(v)


def describe_trajectory(trajectory: object) -> str:
    """A one-line description of a trajectory object from its public attributes."""
    name = type(trajectory).__name__
    attrs = getattr(trajectory, "__dict__", {})
    parts = [f"{k}={_describe_value(v)}" for k, v in attrs.items() if not k.startswith("_") and k != "batch_size"]
    return f"{name}({', '.join(parts)})"


def _gain_text(g: np.ndarray) -> str:
    row = np.asarray(g)
    return _num(row[0]) if np.all(row == row[0]) else "(" + ", ".join(_num(x) for x in row) + ")"


def _member_gains(gains: Gains, i: int) -> str:
    full = gains.full(gains.batch_size)
    kp, ki, kd, kpp, kdp = (g[min(i, g.shape[0] - 1)] for g in full)
    return (f"K_p = {_gain_text(kp)}, K_i = {_gain_text(ki)}, K_d = {_gain_text(kd)}; "
            f"position K_p = {_gain_text(kpp)}, K_d = {_gain_text(kdp)}")


# -------------------------------------------------------------------- reports
@dataclass
class StabilityReport:
    """What :func:`check_stability` found, member by member (a batch of B flights).

    Attributes
    ----------
    stable : (B,) bool
    growth_rate : (B,) [1/s]: the detector's growth rate of the attitude error (NaN where it could not be fitted)
    axis_growth_rates : (B, 3) [1/s]: per axis phi, theta, psi
    result : FlightResult
        The flights themselves.
    lines : list of str
        The description of what was flown (controller, plant, trajectory).
    member_lines : list of str
        Per member, its gains and compensation.
    sigma_tol : float
        The detector's growth-rate tolerance [1/s].
    """

    stable: np.ndarray
    growth_rate: np.ndarray
    axis_growth_rates: np.ndarray
    result: FlightResult
    lines: list[str]
    member_lines: list[str] = field(default_factory=list)
    sigma_tol: float = 1e-3

    @property
    def undetermined(self) -> np.ndarray:
        """(B,) bool: runs that completed but were too short to fit a growth rate (neither stable nor unstable)."""
        return np.array([v == "undetermined" for v in self.result.verdict], bool)

    @property
    def unstable(self) -> np.ndarray:
        """(B,) bool: runs that diverged, whose attitude error grows, or that hold a limit cycle (not stable,
        and not undetermined)."""
        return ~self.stable & ~self.undetermined

    @property
    def all_stable(self) -> bool:
        """Whether every member is stable."""
        return bool(np.all(self.stable))

    @property
    def all_unstable(self) -> bool:
        """Whether every member is unstable (none stable or undetermined)."""
        return bool(np.all(self.unstable))

    def verdict(self, i: int = 0) -> str:
        """Multi-line account of member i: verdict, growth rates, divergence.

        Parameters
        ----------
        i : int, default 0
            The member.

        Returns
        -------
        str
        """
        r = self.result
        sig = self.growth_rate[i]
        ax = self.axis_growth_rates[i]
        rate = "could not be fitted (too few windows)" if not np.isfinite(sig) else f"{sig:+.4g} 1/s"
        per_axis = ", ".join(f"{n} " + ("n/a" if not np.isfinite(a) else f"{a:+.4g}") for n, a in zip(_AXES, ax,
                                                                                                    strict=True))
        if self.undetermined[i]:
            word = (f"UNDETERMINED (too short to fit a growth rate: fewer than 3 windows of {r.window:g} s; "
                    "fly longer)")
        elif r.verdict[i] == "limit cycle":
            word = "LIMIT CYCLE (not stable: a large attitude-error envelope that does not decay)"
        else:
            word = "stable" if self.stable[i] else "UNSTABLE"
        out = [f"verdict    : {word}",
               f"growth rate: {rate} (per axis: {per_axis}; unstable above {self.sigma_tol:g} 1/s)",
               f"max |e_eta|: {r.max_error[i]:.4g} rad over the run"]
        if r.status[i] != "completed":
            out.append(f"diverged   : {r.reason[i]}")
        else:
            out.append(f"completed  : t = {r.t_end[i]:.4g} s, final |e_eta| = {r.final_error[i]:.4g} rad")
        if r.clipped_ticks[i]:
            out.append(f"clipped    : rotor speeds clipped on {int(r.clipped_ticks[i])} control ticks")
        return "\n".join(out)

    def message(self, members: Sequence[int] | None = None) -> str:
        """What was flown and the account of each member (the assertion message of :func:`assert_stable`).

        Parameters
        ----------
        members : sequence of int, optional
            The members to account for (default all).

        Returns
        -------
        str
        """
        idx = range(len(self.stable)) if members is None else members
        parts = list(self.lines)
        for i in idx:
            head = self.member_lines[i] if self.member_lines else ""
            parts.append(("" if len(self.stable) == 1 else f"member {i}: ") + head)
            parts += ["  " + ln for ln in self.verdict(i).splitlines()]
        return "\n".join(parts)

    def __str__(self) -> str:
        return self.message()


@dataclass
class BoundaryReport:
    """What :func:`ki_boundary` found: the simulated boundary, its bracket and the theory it is compared with.

    Parameters
    ----------
    ki_boundary : float
        The simulated boundary [1/s^3] (:class:`fbl.analysis.boundary.BoundaryResult`).
    ki_stable, ki_unstable : float
        Its bracket [1/s^3].
    flights : int
        Flights flown.
    rtol : float
        The bisection's relative tolerance.
    theory : float or None
        The theory's boundary [1/s^3] (None: no comparison).
    theory_name : str
        What the theory is, in words (``"continuous Routh-Hurwitz K_p K_d"``, ``"the given value"``, ``"none"``).
    lines : list of str
        What was flown.
    history : list of dict
        The bisection's rounds.
    status : str, default "ok"
        As :attr:`fbl.analysis.boundary.BoundaryResult.status`.
    kick : tuple of float
        The initial attitude kick [rad] of the deciding flights.
    horizon : float
        The flight time [s] of the final bisection.
    horizon_checked : float or None
        The longer flight [s] that confirmed the bracket.
    """

    ki_boundary: float
    ki_stable: float
    ki_unstable: float
    flights: int
    rtol: float
    theory: float | None
    theory_name: str
    lines: list[str]
    history: list[dict]
    status: str = "ok"
    kick: tuple[float, ...] = (0.02, 0.02, 0.02)
    horizon: float = float("nan")
    horizon_checked: float | None = None

    @property
    def relative_gap(self) -> float | None:
        """``ki_boundary / theory - 1`` (None without a theory; 0 where both are 0, "no stable K_i")."""
        if self.theory is None:
            return None
        if self.theory == 0.0:
            return 0.0 if self.ki_boundary == 0.0 else float("inf")
        return self.ki_boundary / self.theory - 1.0

    def _bracket_rates(self) -> tuple[float | None, float | None]:
        lo = hi = None
        for entry in self.history:
            for k, s, g in zip(entry["ki"], entry["stable"], entry["growth_rate"], strict=True):
                if k == self.ki_stable and s:
                    lo = g
                if k == self.ki_unstable and not s:
                    hi = g
        return lo, hi

    def message(self) -> str:
        """The boundary, its bracket with the growth rates at its ends, and the theory (an assertion message)."""
        lo, hi = self._bracket_rates()

        def fmt(g: float | None) -> str:
            return "n/a" if g is None else f"{g:+.4g} 1/s"

        out = [f"K_i boundary : {_num(self.ki_boundary)} (stable at {_num(self.ki_stable)}, growth rate {fmt(lo)}; "
               f"unstable at {_num(self.ki_unstable)}, growth rate {fmt(hi)}; {self.flights} flights, "
               f"bisection rtol {self.rtol:g})",
               f"status       : {self.status}; kick {tuple(float(k) for k in self.kick)} rad; horizon "
               f"{self.horizon:g} s" + (f", confirmed with {self.horizon_checked:g} s flights"
                                        if self.horizon_checked else "")]
        if self.theory is not None:
            gap = 100.0 * self.relative_gap
            out.append(f"theory       : {self.theory_name} = {_num(self.theory)}; the boundary is "
                       f"{abs(gap):.3g} % {'above' if gap >= 0 else 'below'} it")
        return "\n".join(self.lines + out)

    def __str__(self) -> str:
        return self.message()


# ---------------------------------------------------------------------- setup
def _gains(gains: Gains | None, kp, ki, kd, kp_pos, kd_pos) -> Gains:
    given = {k: v for k, v in dict(kp=kp, ki=ki, kd=kd, kp_pos=kp_pos, kd_pos=kd_pos).items() if v is not None}
    if gains is not None:
        if given:
            raise ParameterError("gains", sorted(given), "either gains=Gains(...) or the gain keywords, not both")
        if not isinstance(gains, Gains):
            raise ParameterError("gains", gains, "an fbl.control.controller.Gains")
        return gains
    return Gains(**given)


def _setup(setup: FlightSetup | None, vehicle, trajectory, plant, options: dict) -> FlightSetup:
    unknown = sorted(set(options) - set(_SETUP_FIELDS))
    if unknown:
        raise ParameterError(unknown[0], options[unknown[0]], "one of the FlightSetup fields " + ", ".join(
            _SETUP_FIELDS))
    plant_name = plant if isinstance(plant, str) else "analytic"
    if setup is not None:
        if not isinstance(setup, FlightSetup):
            raise ParameterError("setup", setup, "an fbl.sim.setup.FlightSetup")
        changes = dict(options)
        if trajectory is not None:
            changes["trajectory"] = trajectory
        if isinstance(plant, str):
            changes["plant"] = plant
        return replace(setup, **changes) if changes else setup
    if trajectory is None:
        from trajectories.shapes import Helix

        trajectory = Helix(5.0, 1.0, 0.5)
    options = {"duration": 4.0, **options}
    return FlightSetup(vehicle=load_vehicle(vehicle), trajectory=trajectory, plant=plant_name, **options)


def _describe(setup: FlightSetup, controller: Controller, plant: object) -> list[str]:
    v: Vehicle = setup.vehicle
    if isinstance(plant, str):
        pl = {"analytic": "analytic (N-E truth)", "mujoco": "mujoco (multibody)",
              "mujoco-lumped": "mujoco (multibody, lumped rotors)"}.get(plant, plant)
        pl += f", {setup.integrator} step {setup.plant_step:g} s"
    else:
        pl = type(plant).__name__ + " (user plant)"
    comps = sorted(set(controller.compensation_names))
    return [
        f"controller : {', '.join(comps)} compensation at {controller.rate:g} Hz, Euler sequence {controller.sequence}",
        f"plant      : {pl}, vehicle '{v.name}'",
        f"trajectory : {describe_trajectory(setup.trajectory)}, {setup.duration:g} s from the {setup.start}"
        f" (kick {tuple(float(k) for k in setup.kick)} rad)",
    ]


# ---------------------------------------------------------------------- checks
def check_stability(compensation: object = "cel", *, gains: Gains | None = None, kp=None, ki=None, kd=None,
                    kp_pos=None, kd_pos=None, controller: Controller | None = None, plant: object = "analytic",
                    trajectory: object | None = None, vehicle: Vehicle | str = "paper-x",
                    setup: FlightSetup | None = None, **setup_options) -> StabilityReport:
    """Fly the closed loop and classify every member; returns a :class:`StabilityReport` (never raises on
    instability, only on invalid input with :class:`~fbl.errors.FblError`).

    Parameters
    ----------
    compensation : str, callable or sequence, default "cel"
        ``"el"``, ``"cel"``, ``"none"``, a compensation callable, or one per member.
    gains : Gains, optional
        The gains (batch B); or give them one by one:
    kp, ki, kd : float or array_like, optional
        Attitude K_p [1/s^2], K_i [1/s^3], K_d [1/s] (defaults of :class:`~fbl.control.controller.Gains`).
    kp_pos, kd_pos : float or array_like, optional
        Position K_p [1/s^2], K_d [1/s].
    controller : Controller, optional
        A whole controller instead of ``compensation`` and the gains (its vehicle, sequence and rate win).
    plant : str or Plant, default "analytic"
        A plant name (:data:`plants.PLANTS`) or a plant object with the :class:`plants.base.Plant` contract.
    trajectory : Trajectory, optional
        The reference; default ``Helix(5.0, 1.0, 0.5)``.
    vehicle : Vehicle or str, default "paper-x"
        A vehicle, preset name or TOML path.
    setup : FlightSetup, optional
        A whole setup instead (``trajectory``, ``plant`` and the options still override its fields).
    **setup_options
        Fields of :class:`~fbl.sim.setup.FlightSetup`: ``duration`` (default here 4 s), ``rate``, ``plant_step``,
        ``integrator``, ``sequence``, ``start``, ``kick``, ``detector``.

    Returns
    -------
    StabilityReport
    """
    fs = _setup(setup, vehicle, trajectory, plant, setup_options)
    if controller is None:
        g = _gains(gains, kp, ki, kd, kp_pos, kd_pos)
        n_comp = 1 if isinstance(compensation, str) or callable(compensation) else len(compensation)
        if g.batch_size == 1 and n_comp > 1:
            # one gain set for a batch of compensations: give every member its own copy (Controller.keep cannot
            # drop a diverged member of a batch whose gains are shared; see tests/test_properties.py)
            g = Gains(*g.full(n_comp))
        controller = Controller(fs.vehicle, g, compensation, fs.sequence, fs.rate)
    elif not isinstance(controller, Controller):
        raise ParameterError("controller", controller, "an fbl.control.controller.Controller")
    else:
        fs = replace(fs, vehicle=controller.vehicle, sequence=controller.sequence, rate=controller.rate)
    if isinstance(plant, str):
        from plants import make_plant

        plant_obj = make_plant(plant, fs.vehicle, controller.batch_size, fs.sequence, fs.plant_step, fs.integrator)
    else:
        plant_obj = plant
        for attr in ("reset", "step", "observe", "batch_size"):
            if not hasattr(plant_obj, attr):
                raise ParameterError("plant", plant, "'analytic', 'mujoco' or an object with the plants.base.Plant "
                                     f"contract (it has no {attr})")
    q0 = initial_state(fs.trajectory, fs.vehicle.mass, fs.vehicle.gravity, fs.sequence, fs.start, fs.kick)
    # described before the flight: fly() drops diverged members from the controller (Controller.keep)
    members = [_member_gains(controller.gains, i) + f"; {controller.compensation_names[i]}"
               for i in range(controller.batch_size)]
    lines = _describe(fs, controller, plant)
    res = fly(plant_obj, controller, fs.trajectory, fs.duration, q0, detector=fs.detector)
    axes = growth_rate(res.envelope, res.window, fs.detector.fit_from)
    return StabilityReport(np.asarray(res.stable, bool), np.asarray(res.growth_rate, float), axes, res,
                           lines, members, fs.detector.sigma_tol)


def assert_stable(compensation: object = "cel", **kwargs) -> StabilityReport:
    """Assert that every flight is stable (see :func:`check_stability` for the arguments); returns the report.

    A run too short to fit a growth rate (fewer than 3 detector windows) is undetermined and fails.

    Parameters
    ----------
    compensation : str, callable or sequence, default "cel"
        As :func:`check_stability`.
    **kwargs
        As :func:`check_stability`.

    Returns
    -------
    StabilityReport

    Examples
    --------
    >>> assert_stable("cel", ki=8e3)  # doctest: +SKIP
    """
    __tracebackhide__ = True
    rep = check_stability(compensation, **kwargs)
    if not rep.all_stable:
        bad = [int(i) for i in np.flatnonzero(~rep.stable)]
        word = "UNDETERMINED" if np.all(rep.undetermined[bad]) else "UNSTABLE"
        raise AssertionError("expected a stable closed loop, but "
                             + (f"{len(bad)} of {len(rep.stable)} flights are" if len(rep.stable) > 1 else "it is")
                             + f" {word}\n" + rep.message(bad))
    return rep


def assert_unstable(compensation: object = "cel", **kwargs) -> StabilityReport:
    """Assert that every flight is unstable (diverged, or a growth rate above the detector's tolerance); a run too
    short to fit a growth rate is undetermined and fails the assertion too.  Returns the report.

    Parameters
    ----------
    compensation : str, callable or sequence, default "cel"
        As :func:`check_stability`.
    **kwargs
        As :func:`check_stability`.

    Returns
    -------
    StabilityReport
    """
    __tracebackhide__ = True
    rep = check_stability(compensation, **kwargs)
    if not rep.all_unstable:
        good = [int(i) for i in np.flatnonzero(~rep.unstable)]
        word = "undetermined" if np.all(rep.undetermined[good]) else "stable"
        raise AssertionError("expected an unstable closed loop, but "
                             + (f"{len(good)} of {len(rep.stable)} flights are" if len(rep.stable) > 1 else "it is")
                             + f" {word}\n" + rep.message(good))
    return rep


def _theory_value(name: object, fs: FlightSetup, compensation: str, kp: float, kd: float, kp_pos: float,
                  kd_pos: float) -> tuple[float, str]:
    if isinstance(name, (int, float)) and not isinstance(name, bool):
        return float(name), "the given value"
    if name == "routh-hurwitz":
        return _theory.routh_hurwitz_boundary(kp, kd), "continuous Routh-Hurwitz K_p K_d"
    if name == "sampled":
        return (_theory.sampled_boundary(kp, kd, fs.rate),
                f"sampled-data axis loop at {fs.rate:g} Hz (exact inversion)")
    if name == "linearized":
        if not isinstance(compensation, str):
            raise ParameterError("theory", name, "'sampled', 'routh-hurwitz' or a number for a user compensation")
        return (_theory.linear_boundary(fs.vehicle, compensation, fs.trajectory, kp, kd, kp_pos, kd_pos, fs.rate,
                                        fs.plant_step, fs.integrator, fs.sequence),
                "linearised closed loop at the relative equilibrium")
    raise ParameterError("theory", name, "one of " + ", ".join(THEORIES) + " or a number")


def ki_boundary(compensation: str = "cel", *, kp: float = Gains.kp, kd: float = Gains.kd, kp_pos: float = Gains.kp_pos,
                kd_pos: float = Gains.kd_pos, plant: str = "analytic", trajectory: object | None = None,
                vehicle: Vehicle | str = "paper-x", setup: FlightSetup | None = None, theory: object = "sampled",
                rtol: float = 1e-3, bracket: tuple[float, float] | None = None, candidates: int = 8,
                **setup_options) -> BoundaryReport:
    """The simulated K_i boundary (:func:`fbl.analysis.boundary.simulated_boundary`) next to a theory
    (``"sampled"``, ``"routh-hurwitz"``, ``"linearized"``, a number, or None).

    Parameters
    ----------
    compensation : str, default "cel"
        ``"el"``, ``"cel"`` or ``"none"``.
    kp : float, default 400
        Attitude K_p [1/s^2].
    kd : float, default 40
        Attitude K_d [1/s].
    kp_pos : float, default 4
        Position K_p [1/s^2].
    kd_pos : float, default 4
        Position K_d [1/s].
    plant : str, default "analytic"
        A plant name (the bisection builds its own plants).
    trajectory : Trajectory, optional
        The reference; default ``Helix(5.0, 1.0, 0.5)``.
    vehicle : Vehicle or str, default "paper-x"
        A vehicle, preset name or TOML path.
    setup : FlightSetup, optional
        A whole setup instead.
    theory : str, float or None, default "sampled"
        ``"sampled"`` (:func:`fbl.analysis.theory.sampled_boundary`), ``"routh-hurwitz"`` (K_p K_d),
        ``"linearized"`` (:func:`fbl.analysis.theory.linear_boundary`), a number [1/s^3], or None.
    rtol : float, default 1e-3
        The bisection's relative tolerance.
    bracket : tuple of 2 float, optional
        Initial K_i bracket [1/s^3].
    candidates : int, default 8
        K_i values per round.
    **setup_options
        Fields of :class:`~fbl.sim.setup.FlightSetup` (``duration`` default here 4 s).

    Returns
    -------
    BoundaryReport
    """
    if not isinstance(plant, str):
        raise ParameterError("plant", plant, "'analytic' or 'mujoco' (the bisection builds its own plants)")
    fs = _setup(setup, vehicle, trajectory, plant, setup_options)
    th, th_name = (None, "none") if theory is None else _theory_value(theory, fs, compensation, kp, kd, kp_pos,
                                                                       kd_pos)
    res = simulated_boundary(fs, compensation, kp, kd, kp_pos, kd_pos, bracket=bracket, rtol=rtol,
                             candidates=candidates)
    ctrl = Controller(fs.vehicle, Gains(kp=kp, ki=0.0, kd=kd, kp_pos=kp_pos, kd_pos=kd_pos), compensation,
                      fs.sequence, fs.rate)
    lines = _describe(fs, ctrl, plant) + [f"gains      : K_p = {_num(kp)}, K_d = {_num(kd)}; position K_p = "
                                          f"{_num(kp_pos)}, K_d = {_num(kd_pos)}"]
    return BoundaryReport(res.ki_boundary, res.ki_stable, res.ki_unstable, res.flights, res.rtol, th, th_name,
                          lines, res.history, res.status, res.kick, res.horizon, res.horizon_checked)


def assert_ki_boundary(compensation: str = "cel", *, theory: object = "sampled", within_percent: float = 1.0,
                       rtol: float | None = None, **kwargs) -> BoundaryReport:
    """Assert that the simulated K_i boundary is within ``within_percent`` % of ``theory``; returns the report.

    ``rtol`` (the bisection's relative tolerance) defaults to a tenth of the
    allowance, clipped to [1e-4, 1e-2].  Other keywords as :func:`ki_boundary`.

    Parameters
    ----------
    compensation : str, default "cel"
        ``"el"``, ``"cel"`` or ``"none"``.
    theory : str or float, default "sampled"
        As :func:`ki_boundary`.
    within_percent : float, default 1
        The allowance [%] on ``ki_boundary / theory - 1``.
    rtol : float, optional
        The bisection's relative tolerance.
    **kwargs
        As :func:`ki_boundary`.

    Returns
    -------
    BoundaryReport
    """
    __tracebackhide__ = True
    within = float(within_percent)
    if not (np.isfinite(within) and within > 0):
        raise ParameterError("within_percent", within_percent, "a tolerance > 0 [%]")
    if theory is None:
        raise ParameterError("theory", theory, "one of " + ", ".join(THEORIES) + " or a number")
    if rtol is None:
        rtol = float(np.clip(within / 1000.0, 1e-4, 1e-2))
    rep = ki_boundary(compensation, theory=theory, rtol=rtol, **kwargs)
    gap = 100.0 * rep.relative_gap
    if not abs(gap) <= within:
        raise AssertionError(f"the K_i boundary is {abs(gap):.3g} % {'above' if gap >= 0 else 'below'} the theory, "
                             f"allowed within {within:g} %\n" + rep.message())
    return rep
