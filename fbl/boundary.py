"""The simulated stability boundary in K_i, by batched bisection.

Each round flies ``candidates`` values of K_i spread over the current bracket
in one batched simulation, classifies each with the growth-rate detector
(:mod:`fbl.stability`), and narrows the bracket to the gap between the
largest stable value below the smallest unstable one; the bracket shrinks by
a factor ``candidates + 1`` per round until its width is ``rtol`` of its lower end.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fbl import kinematics as kin
from fbl.controller import Controller, Gains
from fbl.errors import FblError, ParameterError, check_positive
from fbl.simulation import FlightResult, fly, initial_state
from fbl.stability import DetectorSettings
from fbl.vehicle import Vehicle
from trajectories.reference import Trajectory

__all__ = ["BoundaryResult", "FlightSetup", "simulated_boundary", "fly_gains"]


@dataclass(frozen=True)
class FlightSetup:
    """Everything but the gains that defines a closed-loop experiment.

    ``plant`` is ``"analytic"`` (N-E truth), ``"mujoco"`` or ``"mujoco-lumped"``
    (:data:`plants.PLANTS`); ``kick`` [rad] is
    added to the initial attitude so that a run started on a relative
    equilibrium still excites its attitude modes.
    """

    vehicle: Vehicle
    trajectory: Trajectory
    duration: float = 10.0
    plant: str = "analytic"
    rate: float = 1000.0
    plant_step: float = 1e-3
    integrator: str = "rk4"
    sequence: str = kin.DEFAULT_SEQUENCE
    start: str = "reference"
    kick: tuple[float, float, float] = (0.02, 0.02, 0.02)
    detector: DetectorSettings = field(default_factory=DetectorSettings)

    def __repr__(self) -> str:
        """What would be flown: vehicle, plant, trajectory, timing and detector, in one readable block."""
        traj = self.trajectory
        params = {k: v for k, v in vars(traj).items() if not k.startswith("_")} if hasattr(traj, "__dict__") else {}
        params = {k: (float(np.ravel(v)[0]) if isinstance(v, np.ndarray) and v.size == 1 else v)
                  for k, v in params.items() if k != "batch_size"}
        shown = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in params.items()
                          if isinstance(v, (int, float, str)) and not isinstance(v, bool))
        d = self.detector
        return (f"FlightSetup(vehicle {self.vehicle.name!r} ({self.vehicle.n_rotors} rotors, "
                f"{self.vehicle.mass:g} kg) on the {self.plant} plant,\n"
                f"  trajectory {type(traj).__name__}({shown}), start {self.start}, kick {tuple(self.kick)} rad,\n"
                f"  {self.duration:g} s at {self.rate:g} Hz control, plant step {self.plant_step:g} s "
                f"({self.integrator}), sequence {self.sequence},\n"
                f"  detector: window {d.window:g} s, sigma_tol {d.sigma_tol:g} 1/s, error bound {d.error_bound:g} rad)")

    def as_dict(self) -> dict:
        return {"vehicle": self.vehicle.name, "duration_s": self.duration, "plant": self.plant, "rate_hz": self.rate,
                "plant_step_s": self.plant_step, "integrator": self.integrator, "sequence": self.sequence,
                "start": self.start, "kick_rad": list(self.kick), "detector": self.detector.__dict__}


def fly_gains(setup: FlightSetup, gains: Gains, compensation: str | list, record: bool = False,
              record_every: int = 1, progress: object | None = None) -> FlightResult:
    """Fly one batch: gains (B) x compensation (1 or B) on ``setup``."""
    from plants import make_plant

    ctrl = Controller(setup.vehicle, gains, compensation, setup.sequence, setup.rate)
    plant = make_plant(setup.plant, setup.vehicle, ctrl.batch_size, setup.sequence, setup.plant_step,
                       setup.integrator)
    q0 = initial_state(setup.trajectory, setup.vehicle.mass, setup.vehicle.gravity, setup.sequence,
                       setup.start, setup.kick)
    return fly(plant, ctrl, setup.trajectory, setup.duration, q0, record=record, record_every=record_every,
               detector=setup.detector, progress=progress)


@dataclass
class BoundaryResult:
    """Largest stable K_i: ``ki_boundary`` is the bracket's midpoint, ``[ki_stable, ki_unstable]`` the bracket."""

    ki_boundary: float
    ki_stable: float
    ki_unstable: float
    rtol: float
    rounds: int
    flights: int
    history: list[dict]

    def as_dict(self) -> dict:
        return {"ki_boundary": self.ki_boundary, "ki_stable": self.ki_stable, "ki_unstable": self.ki_unstable,
                "tolerance": self.rtol, "rounds": self.rounds, "flights": self.flights}


def simulated_boundary(setup: FlightSetup, compensation: str, kp: float = 400.0, kd: float = 40.0,
                       kp_pos: float = 4.0, kd_pos: float = 4.0, bracket: tuple[float, float] | None = None,
                       rtol: float = 1e-3, candidates: int = 8,
                       on_round: Callable[[dict], None] | None = None) -> BoundaryResult:
    """Largest K_i for which the closed loop on ``setup`` is stable, to relative tolerance ``rtol``.

    ``bracket`` defaults to [0.25, 1.5] K_p K_d and is widened (upwards) if its
    top is still stable.
    """
    kp, kd = float(check_positive("kp", kp)), float(check_positive("kd", kd))
    rtol = float(check_positive("rtol", rtol))
    if not (isinstance(candidates, int) and candidates >= 1):
        raise ParameterError("candidates", candidates, "an integer >= 1")
    lo, hi = bracket if bracket is not None else (0.25 * kp * kd, 1.5 * kp * kd)
    history: list[dict] = []
    flights = 0

    def round_(kis: np.ndarray) -> np.ndarray:
        nonlocal flights
        res = fly_gains(setup, Gains(kp=kp, ki=kis, kd=kd, kp_pos=kp_pos, kd_pos=kd_pos), compensation)
        flights += kis.size
        entry = {"ki": kis.tolist(), "stable": res.stable.tolist(),
                 "growth_rate": [None if not np.isfinite(s) else float(s) for s in res.growth_rate]}
        history.append(entry)
        if on_round is not None:
            on_round(entry)
        return res.stable

    ends = round_(np.array([lo, hi]))
    if not ends[0]:
        raise FblError(f"{compensation}: the loop is unstable already at the bottom of the bracket K_i = {lo:g}")
    while ends[1]:
        lo, hi = hi, 2.0 * hi
        ends = round_(np.array([hi]))
        ends = np.array([True, ends[0]])
        if hi > 1e3 * kp * kd:
            raise FblError(f"{compensation}: no unstable K_i found up to {hi:g}")
    while hi - lo > rtol * lo:
        kis = np.linspace(lo, hi, candidates + 2)[1:-1]
        stable = round_(kis)
        grid = np.concatenate([[lo], kis, [hi]])
        ok = np.concatenate([[True], stable, [False]])
        first_bad = int(np.argmin(ok))  # first unstable in the grid
        lo, hi = grid[first_bad - 1], grid[first_bad]
    return BoundaryResult(0.5 * (lo + hi), float(lo), float(hi), rtol, len(history), flights, history)
