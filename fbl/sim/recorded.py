"""One closed-loop flight recorded in full: :class:`Flight` and :func:`fly_one`.

:func:`fly_one` flies a single configuration (a :class:`~fbl.sim.setup.FlightSetup`, gains, compensation) with
:meth:`FlightSetup.build <fbl.sim.setup.FlightSetup.build>`, recording every control tick, including the
commanded rotor speeds and, on a plant that simulates its rotors (``mujoco``, ``mujoco`` lumped excepted, and
``analytic-rotors``: those with ``rotor_speeds_actual``, :class:`plants.base.ReportsRotorSpeeds`), the rotors'
actual (servo-lagged) speeds.  Its files (plots, ``flight.csv``, ``summary.json``) are written by
:func:`sweeps.flight.write_flight`; its video by :mod:`sweeps.video`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from fbl.control.controller import Gains
from fbl.control.feasibility import reference_rows, rotor_demand
from fbl.errors import FblError, ParameterError
from fbl.io.results import to_jsonable
from fbl.sim.closed_loop import FlightResult
from fbl.sim.fused import Progress
from fbl.sim.setup import FlightSetup
from plants.base import Plant, PlantWrapper, ReportsRotorSpeeds, capability
from trajectories.reference import trajectory_name as name_of

#: The gains a flight records, by :class:`Gains` field (in order).
GAIN_NAMES = tuple(f.name for f in fields(Gains))

__all__ = ["Flight", "fly_one", "PHYSICAL_FACTOR"]

#: Without a ``max_rotor_speed``, commanded rotor speeds above this many times the hover speed are reported as
#: outside the physical range (thrust ~ omega^2: 9 x the hover thrust, far beyond any multirotor's motors).
PHYSICAL_FACTOR = 3.0


def _reports_rotor_speeds(plant: object) -> bool:
    """Whether ``plant`` reports its rotors' actual speeds: it has ``rotor_speeds_actual``
    (:class:`plants.base.ReportsRotorSpeeds`) and the method answers (a lumped MuJoCo plant has the method but no
    per-rotor speeds: it raises :class:`FblError`)."""
    reporting = capability(plant, ReportsRotorSpeeds)
    if reporting is None:
        return False
    try:
        reporting.rotor_speeds_actual()
    except FblError:
        return False
    return True


class _RecordingPlant(PlantWrapper):
    """A plant wrapper that records, at every ``step``, the commanded rotor speeds and (if the
    plant has ``rotor_speeds_actual``) the actual ones, both at the tick's start time.  It must see every step: it
    offers the wrapped plant's fixed step, rotor time constant, saturation and rotor-speed reports, not its
    whole-flight kernels (:class:`plants.base.PlantWrapper`)."""

    FORWARDS = ("FixedStep", "HasRotorTimeConstant", "ReportsSaturation", "ReportsRotorSpeeds")

    def __init__(self, plant: Plant) -> None:
        super().__init__(plant)
        self._speeds = capability(plant, ReportsRotorSpeeds)
        self.commanded: list[np.ndarray] = []
        self.actual: list[np.ndarray] | None = [] if self._speeds is not None else None

    def reset(self, q0: np.ndarray) -> None:
        self.commanded.clear()
        if self.actual is not None:
            self.actual.clear()
        self.plant.reset(q0)

    def step(self, rotor_speeds: np.ndarray, dt: float) -> None:
        self.commanded.append(np.array(rotor_speeds, dtype=float)[0])
        if self.actual is not None and self._speeds is not None:
            self.actual.append(np.array(self._speeds.rotor_speeds_actual(), dtype=float)[0])
        self.plant.step(rotor_speeds, dt)


@dataclass
class Flight:
    """One recorded flight.

    Attributes
    ----------
    setup : FlightSetup
    comp : str
        Compensation (``el``, ``cel``, ``inertia``).
    gains : dict
        ``kp, ki, kd, kp_pos, kd_pos``.
    trajectory_name : str
    result : FlightResult
        With ``t`` (K,) [s], ``e_eta`` (K, 1, 3) [rad], ``q`` (K, 1, 12), ``p_ref`` (K, 1, 3) [m] at every tick.
    w_cmd : (K - 1, n) [rad/s]
        Commanded rotor speeds of each tick (held until the next).
    w_act : (K - 1, n) [rad/s] or None
        The rotors' actual speeds at each tick's start (plants with ``rotor_speeds_actual`` only).
    """

    setup: FlightSetup
    comp: str
    gains: dict
    trajectory_name: str
    result: FlightResult
    w_cmd: np.ndarray
    w_act: np.ndarray | None

    @property
    def n_valid(self) -> int:
        """Number of recorded ticks up to the last finite state."""
        q = self.result.q
        if q is None:  # a Flight is made by fly_one, which records: a result without its series is not one
            raise FblError("the flight's result has no recorded states (fly with record=True)")
        ok = np.all(np.isfinite(q[:, 0, :]), axis=1)
        return int(np.argmin(ok)) if not ok.all() else int(ok.size)

    def rotor_speed_range(self) -> dict:
        """Whether the commanded rotor speeds stayed in a physical range: the vehicle's ``max_rotor_speed``, or
        without one :data:`PHYSICAL_FACTOR` x its largest hover speed (thrust ~ omega^2: 9 x the hover thrust).

        ``{"max_commanded_rad_s", "limit_rad_s", "limit", "within"}`` (``limit`` says where the number comes
        from); a verdict of a flight outside it is that of a vehicle that could not fly it.
        """
        v = self.setup.vehicle
        w = self.w_cmd[np.all(np.isfinite(self.w_cmd), axis=1)] if self.w_cmd.size else self.w_cmd
        peak = float(np.max(np.abs(w))) if w.size else float("nan")
        if v.max_rotor_speed is not None:
            limit, source = float(v.max_rotor_speed), f"max_rotor_speed of vehicle {v.name!r}"
        else:
            hover = float(np.max(v.hover_speeds()))
            limit = PHYSICAL_FACTOR * hover
            source = (f"{PHYSICAL_FACTOR:g} x the hover speed {hover:.6g} rad/s; vehicle {v.name!r} has no "
                      "max_rotor_speed")
        return {"max_commanded_rad_s": to_jsonable(peak), "limit_rad_s": limit, "limit": source,
                "within": bool(np.isfinite(peak) and peak <= limit)}

    def warnings(self) -> list[str]:
        """What the verdict does not say: commanded rotor speeds outside the physical range, and a reference whose
        flatness rotor speeds the controller clips (:func:`fbl.control.feasibility.rotor_demand`: then any
        clipping is the reference's, not the gains')."""
        out = []
        rs = self.rotor_speed_range()
        if not (rs["within"] or rs["max_commanded_rad_s"] is None):
            out.append(f"commanded rotor speeds reached {rs['max_commanded_rad_s']:.6g} rad/s, above "
                       f"{rs['limit_rad_s']:.6g} rad/s = {rs['limit']}: no real vehicle flies this, whatever the "
                       "verdict")
        rows = reference_rows(self.setup.trajectory, self.setup.rate) if hasattr(self.setup.trajectory,
                                                                                  "tabulate") else None
        if rows is not None and getattr(self.setup.trajectory, "batch_size", 1) == 1:
            demand = rotor_demand(self.setup.vehicle, rows, self.setup.sequence)
            if not demand.flyable:
                out.append(f"the reference is one the rotors cannot fly: {demand.describe(self.setup.vehicle)} "
                           "even on the reference itself (a larger or gentler path fits: "
                           "fbl.control.feasibility.check_flyable)")
        return out

    def summary(self) -> dict:
        """The JSON summary of the flight (verdict, errors, gains, plant, rotor-speed range and warnings)."""
        r = self.result
        return {"plant": self.setup.plant_name, "vehicle": self.setup.vehicle.name, "comp": self.comp,
                "trajectory": self.trajectory_name, "duration_s": self.setup.duration, **self.gains,
                "stable": bool(r.stable[0]), "growth_rate_per_s": to_jsonable(r.growth_rate[0]),
                "status": r.status[0], "reason": r.reason[0], "t_end_s": float(r.t_end[0]),
                "max_error_rad": float(r.max_error[0]), "final_error_rad": to_jsonable(r.final_error[0]),
                "clipped_ticks": int(r.clipped_ticks[0]), "saturated": bool(r.saturated[0]),
                "verdict": r.verdict[0], "summary": r.summary(0), "rotor_speeds": self.rotor_speed_range(),
                "warnings": self.warnings()}


def fly_one(setup: FlightSetup, comp: str, gains: Gains | None = None, trajectory_name: str | None = None,
            progress: Progress | None = None, **gain_values: float) -> Flight:
    """Fly one configuration on ``setup`` and record every tick (see :class:`Flight`).

    Parameters
    ----------
    setup : FlightSetup
        Vehicle, trajectory, plant and the rest of the experiment (:meth:`FlightSetup.build
        <fbl.sim.setup.FlightSetup.build>` makes the flight).
    comp : str
        Compensation (``el``, ``cel``, ``inertia``).
    gains : Gains, optional
        One set of gains (batch size 1); default :class:`~fbl.control.controller.Gains`.
    trajectory_name : str, optional
        The name the summary gives the trajectory; default the trajectory's own
        (:func:`trajectories.reference.trajectory_name`).
    progress : object, optional
        Anything with ``update(n)``, told the ticks flown.
    **gain_values : float
        Instead of ``gains``: the gains by name (``kp=400.0, ki=8e3, kd=40.0``; the others at their defaults), the
        spelling of the earlier five-float signature.

    Returns
    -------
    Flight
    """
    if gain_values:
        if gains is not None:
            raise ParameterError("gains", sorted(gain_values), "either gains= or the gains by name, not both")
        unknown = sorted(set(gain_values) - set(GAIN_NAMES))
        if unknown:
            raise ParameterError("gains", unknown, "gain names among " + ", ".join(GAIN_NAMES))
        gains = Gains(**{k: float(v) for k, v in gain_values.items()})
    gains = Gains() if gains is None else gains
    if gains.batch_size != 1:
        raise ParameterError("gains", gains.batch_size, "one set of gains (batch size 1)")
    built = setup.build(gains, comp)
    # a plant that reports its rotors' speeds is wrapped to record them too; the others (the analytic N-E plant,
    # so that the recorded flight runs in the fused kernel; a lumped MuJoCo plant) are not: fly() records the
    # commanded speeds itself
    recorder = _RecordingPlant(built.plant) if _reports_rotor_speeds(built.plant) else None
    res = (built if recorder is None else built._replace(plant=recorder)).fly(record=True, record_every=1,
                                                                              progress=progress)
    n = setup.vehicle.n_rotors
    if recorder is not None:
        w_cmd = np.array(recorder.commanded).reshape(-1, n)
        w_act = None if recorder.actual is None else np.array(recorder.actual).reshape(-1, n)
    else:  # the ticks whose commands were flown: up to the first that was not (the last tick, or a stop)
        if res.rotor_speeds is None:  # fly(record=True) records them
            raise FblError("the recorded flight has no rotor speeds")
        w = res.rotor_speeds[:, 0]
        flown = np.isfinite(w).all(axis=1)
        w_cmd, w_act = w[: int(np.argmin(flown)) if not flown.all() else len(w)], None
    name = trajectory_name if trajectory_name is not None else name_of(setup.trajectory)
    recorded = {name: float(a.flat[0]) if np.all(a == a.flat[0]) else a[0].tolist()  # a number where it is one
                for name, a in ((name, np.asarray(getattr(gains, name))) for name in GAIN_NAMES)}
    return Flight(setup, comp, recorded, name, res, w_cmd, w_act)
