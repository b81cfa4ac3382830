"""What a closed-loop experiment is, apart from its gains: :class:`FlightSetup`, and :func:`fly_gains` to fly it.

Every command, sweep and study describes its flights with one :class:`FlightSetup` (vehicle, reference
trajectory, plant, timing, start, kick, detector, allocation) and flies a batch of gains with :func:`fly_gains`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from fbl.control.controller import ALLOCATIONS, Controller, Gains, resolve_allocation
from fbl.dynamics import kinematics as kin
from fbl.dynamics.integrators import INTEGRATORS
from fbl.dynamics.vehicle import Vehicle, load_vehicle
from fbl.errors import ParameterError, check_choice, check_finite
from fbl.sim.closed_loop import FlightResult, fly, initial_state
from fbl.sim.detector import DetectorSettings
from fbl.sim.fused import Progress
from trajectories.reference import Trajectory

__all__ = ["FlightSetup", "fly_gains", "check_rate", "STARTS"]

#: How the initial state is chosen (:func:`fbl.sim.closed_loop.initial_state`).
STARTS = ("reference", "rest")


def check_rate(rate: float, plant_step: float, name: str = "rate") -> None:
    """Refuse a control rate [Hz] whose period is not a whole number of plant steps [s] (what every plant
    requires, :func:`plants.analytic.substeps`), naming ``name`` and the fastest rate allowed.

    Parameters
    ----------
    rate : float
        Control rate [Hz].
    plant_step : float
        The plant's integration step [s].
    name : str, default "rate"
        The parameter (or option) the error names.
    """
    from plants.analytic import substeps

    try:
        substeps(1.0 / float(rate), float(plant_step))
    except (ParameterError, OverflowError, ZeroDivisionError, ValueError):
        raise ParameterError(name, rate, f"a control rate whose period is a whole number of plant steps of "
                             f"{plant_step:g} s (at most {1.0 / plant_step:g} Hz)") from None


@dataclass(frozen=True)
class FlightSetup:
    """Everything but the gains that defines a closed-loop experiment.

    Parameters
    ----------
    vehicle : Vehicle or str
        The vehicle (plant and controller model alike); a preset name or a vehicle .toml file is loaded
        (:func:`fbl.dynamics.vehicle.load_vehicle`).
    trajectory : Trajectory
        The reference (:mod:`trajectories`).
    duration : float, default 10
        Flight time [s].
    plant : str, default "analytic"
        ``"analytic"`` (the paper's N-E truth), ``"analytic-rotors"`` (N-E with rotor
        dynamics), ``"mujoco"`` or ``"mujoco-lumped"`` (:data:`plants.PLANTS`).
    rate : float, default 1000
        Control rate [Hz].
    plant_step : float, default 1e-3
        The plant's integration step [s].
    integrator : str, default "rk4"
        The plant's fixed-step method, fbl's lower-case id (:data:`fbl.dynamics.integrators.INTEGRATORS`;
        :func:`plants.make_plant` gives the MuJoCo plants MuJoCo's label for it).
    sequence : str, default "ZYX"
        Euler sequence of eta.
    start : {"reference", "rest"}
        Initial state (see :func:`fbl.sim.closed_loop.initial_state`).
    kick : tuple of 3 float, default (0.02, 0.02, 0.02)
        Added to the initial attitude [rad], so that a run started on a relative
        equilibrium still excites its attitude modes.
    detector : DetectorSettings
        The stability detector's settings.
    allocation : str, default "auto"
        The controller's (:data:`fbl.control.controller.ALLOCATIONS`) or ``"auto"``: ``reaction`` on a plant
        whose rotors carry momentum (:data:`plants.ROTOR_DYNAMICS`) when the vehicle has J_r > 0, ``static``
        otherwise (:attr:`allocation_mode`).
    """

    vehicle: Vehicle = field(metadata={"help": "preset name or vehicle .toml file"})
    trajectory: Trajectory = field(metadata={"help": "reference trajectory"})
    duration: float = field(default=10.0, metadata={"help": "flight time", "unit": "s"})
    plant: str = field(default="analytic", metadata={
        "help": "analytic: the paper's N-E truth plant; analytic-rotors: N-E with rotor dynamics (reaction torque, "
                "motor lag); mujoco: multibody simulation of the same vehicle"})
    rate: float = field(default=1000.0, metadata={"help": "controller rate", "unit": "Hz", "note": "(zero-order hold)"})
    plant_step: float = field(default=1e-3, metadata={"help": "plant integration step", "unit": "s"})
    integrator: str = field(default="rk4", metadata={"help": "plant integrator"})
    sequence: str = field(default=kin.DEFAULT_SEQUENCE, metadata={"help": "Euler sequence of eta"})
    start: str = field(default="reference", metadata={
        "help": "start on the reference (matched state) or at rest at its first point"})
    kick: tuple[float, float, float] = field(default=(0.02, 0.02, 0.02), metadata={
        "help": "initial attitude perturbation that excites the attitude modes", "unit": "rad"})
    detector: DetectorSettings = field(default_factory=DetectorSettings, metadata={"help": "divergence detector"})
    allocation: str = field(default="auto", metadata={
        "help": "rotor allocation: static (w^2 = A^+ [T, M], the paper's), reaction (also inverts the rotors' "
                "reaction torque and the motor lag's share of the yaw torque); auto: reaction on the plants with "
                "rotor dynamics when J_r > 0, static otherwise"})

    def __post_init__(self) -> None:
        """Check every field at construction (a bad one fails here, naming it, not later at fly time)."""
        from plants import PLANTS, ROTOR_DYNAMICS

        if isinstance(self.vehicle, str):  # a preset name or a vehicle .toml file
            object.__setattr__(self, "vehicle", load_vehicle(self.vehicle))
        if not isinstance(self.vehicle, Vehicle):
            raise ParameterError("vehicle", self.vehicle, "a fbl.dynamics.vehicle.Vehicle, a preset name or a "
                                 "vehicle .toml file")
        if not isinstance(self.trajectory, Trajectory):
            raise ParameterError("trajectory", self.trajectory, "a trajectory: an object with __call__(t) -> "
                                 "Reference and batch_size (trajectories.reference.Trajectory)")
        for name, valid in (("duration", "a finite flight time > 0 s"), ("rate", "a finite control rate > 0 Hz"),
                            ("plant_step", "a finite integration step > 0 s")):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value)
                                                                                      and float(value) > 0):
                raise ParameterError(name, value, valid)
        check_rate(self.rate, self.plant_step)
        check_choice("plant", self.plant, PLANTS)
        check_choice("integrator", self.integrator, tuple(INTEGRATORS))
        kin.check_sequence(self.sequence)
        check_choice("start", self.start, STARTS)
        kick = check_finite("kick", self.kick)
        if kick.shape != (3,):
            raise ParameterError("kick", self.kick, "3 angles [rad] (dphi, dtheta, dpsi)")
        if not isinstance(self.detector, DetectorSettings):
            raise ParameterError("detector", self.detector, "a fbl.sim.detector.DetectorSettings")
        check_choice("allocation", self.allocation, ("auto",) + ALLOCATIONS)
        if self.allocation == "reaction" and self.plant not in ROTOR_DYNAMICS:
            raise ParameterError("allocation", self.allocation, f"'static' or 'auto' on the {self.plant} plant, or a "
                                 f"plant with rotor dynamics ({', '.join(ROTOR_DYNAMICS)})",
                                 "the reaction allocation inverts the rotors' reaction torque and motor lag; this "
                                 "plant has no rotor states, so it would invert what is not there")

    @property
    def allocation_mode(self) -> str:
        """The controller's allocation with ``"auto"`` resolved (see the class docstring)."""
        from plants import ROTOR_DYNAMICS

        return resolve_allocation(self.allocation, self.plant in ROTOR_DYNAMICS, self.vehicle.rotor_inertia)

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
        """The setup as plain data (for a result file's configuration): the vehicle by name and with all its
        parameters, source and notes (:meth:`fbl.dynamics.vehicle.Vehicle.as_dict`)."""
        return {"vehicle": self.vehicle.name, "vehicle_parameters": self.vehicle.as_dict(),
                "duration_s": self.duration, "plant": self.plant, "rate_hz": self.rate,
                "plant_step_s": self.plant_step, "integrator": self.integrator, "sequence": self.sequence,
                "start": self.start, "kick_rad": list(self.kick), "detector": self.detector.__dict__,
                "allocation": self.allocation_mode}


def fly_gains(setup: FlightSetup, gains: Gains, compensation: str | list, record: bool = False,
              record_every: int = 1, progress: Progress | None = None) -> FlightResult:
    """Fly one batch: gains (B) x compensation (1 or B) on ``setup``.

    Parameters
    ----------
    setup : FlightSetup
        Vehicle, trajectory, plant and the rest of the experiment.
    gains : Gains
        Batch B (or 1).
    compensation : str or list of str
        ``"el"``, ``"cel"``, ``"none"`` or one per member.
    record : bool, default False
        Keep the time series.
    record_every : int, default 1
        Record every this many ticks.
    progress : Progress, optional
        Anything with ``update(n)``, told the ticks flown.

    Returns
    -------
    FlightResult
    """
    from plants import make_plant

    ctrl = Controller(setup.vehicle, gains, compensation, setup.sequence, setup.rate, allocation=setup.allocation)
    plant = make_plant(setup.plant, setup.vehicle, ctrl.batch_size, setup.sequence, setup.plant_step,
                       setup.integrator)
    q0 = initial_state(setup.trajectory, setup.vehicle.mass, setup.vehicle.gravity, setup.sequence,
                       setup.start, setup.kick)
    return fly(plant, ctrl, setup.trajectory, setup.duration, q0, record=record, record_every=record_every,
               detector=setup.detector, progress=progress)
