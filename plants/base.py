"""The plant contract shared by the analytic and MuJoCo plants.

A plant is a batch of B vehicles.  It is stepped by the closed loop with
rotor speeds held constant over each control period (zero-order hold) and is
observed in the generalized state ``q = [p, p_dot, eta, eta_dot]`` (B, 12):
inertial position [m] and velocity [m/s], Euler angles of the plant's
sequence [rad] and their rates [rad/s] (:data:`fbl.kernels.layout.Q_ETA` ...).

A plant may also offer to run inside the fused closed loop (:mod:`fbl.sim.fused`): a method
``fused_loop(period) -> FusedLoop | None`` that hands the loop its kernel and constants
(:class:`FusedLoop`), and ``set_model_state(x, time)`` that takes back the state the kernel advanced.
:func:`fbl.sim.closed_loop.fly` takes the fused path where a plant offers it (a plant without the
method, or returning None, is flown step by step); :class:`plants.analytic.AnalyticPlant` does.
A plant integrated with a fixed step says it as the attribute ``plant_step`` [s] (every plant of this
package does); the closed loop then checks that the control period is a whole number of them.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError, check_finite

__all__ = ["Plant", "FusedLoop", "PLANT_STEP_MAX", "reset_arguments"]

#: Largest accepted plant step [s] (every plant's; MuJoCo's ``opt.timestep``): multirotor attitude dynamics have
#: time scales of tens of ms; a step above 50 ms cannot resolve them.
PLANT_STEP_MAX = 0.05


def reset_arguments(vehicle: Vehicle, batch_size: int, q0: np.ndarray,
                    rotor_speeds: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(q0, w0)`` of the ``reset`` of a plant that simulates its rotors, validated and broadcast (read-only views).

    Parameters
    ----------
    vehicle : Vehicle
        The plant's vehicle (its rotor count n and hover speeds).
    batch_size : int
        B, the plant's current batch size.
    q0 : ndarray, shape (B, 12) or (12,)
        Generalized state [p, p_dot, eta, eta_dot] (m, m/s, rad, rad/s); (12,) is broadcast to every member.
    rotor_speeds : ndarray, shape (B, n) or (n,), optional
        Initial rotor speeds [rad/s]; default the hover speeds.

    Returns
    -------
    tuple of ndarray
        q0 (B, 12) and the rotor speeds w0 (B, n) [rad/s].

    Raises
    ------
    ParameterError
        Non-finite values or shapes that do not broadcast, naming ``q0`` or ``rotor_speeds``.
    """
    B, n = batch_size, vehicle.n_rotors
    q0 = check_finite("q0", q0)
    try:
        q0 = np.broadcast_to(q0, (B, 12))
    except ValueError as exc:
        raise ParameterError("q0", q0.shape, f"shape ({B}, 12): [p, p_dot, eta, eta_dot] per vehicle") from exc
    w0 = vehicle.hover_speeds() if rotor_speeds is None else check_finite("rotor_speeds", rotor_speeds)
    try:
        w0 = np.broadcast_to(w0, (B, n))
    except ValueError as exc:
        raise ParameterError("rotor_speeds", np.shape(w0), f"shape ({B}, {n}) or ({n},) [rad/s]") from exc
    return q0, w0


class FusedLoop(NamedTuple):
    """What a plant hands the fused closed loop (:func:`fbl.sim.fused.run_fused`) to be integrated inside it.

    run_block : the numba kernel that advances every live member through a block of ticks, with the signature
        of :func:`fbl.kernels.loop._run_block` (the plant integrated with its model and method between ticks)
    method : integrator code (index into :data:`fbl.kernels.integrate.INTEGRATORS`)
    model : model code of the plant's state (0 N-E, 1 E-L, 2 c-E-L, :data:`fbl.dynamics.models.MODEL_ID`)
    substeps : plant steps per control period
    rotors : None for a plant whose state is the model's 12 entries; for the analytic plant with rotor dynamics
        (:class:`plants.rotors.RotorPlant`, state (B, 12 + n) from its ``model_state``) the tuple
        ``(Ja, tau_r, u_max, ideal)`` of :func:`fbl.kernels.rotors._advance_rotor_k`
    """

    run_block: object
    method: int
    model: int
    substeps: int
    rotors: tuple | None = None


@runtime_checkable
class Plant(Protocol):
    """What the closed loop needs from a plant.

    Attributes
    ----------
    vehicle : Vehicle
        The parameters the plant was built from (the single source of truth).
    sequence : str
        Euler sequence of the observed eta.
    batch_size : int
        Number of vehicles B.
    time : float
        Simulated time [s] since :meth:`reset`.
    """

    vehicle: Vehicle
    sequence: str
    batch_size: int
    time: float

    def reset(self, q0: np.ndarray) -> None:
        """Set every vehicle's generalized state (B, 12) and the time to 0.

        Rotors start at the hover speed of the vehicle unless the plant says otherwise.

        Parameters
        ----------
        q0 : ndarray, shape (B, 12)
            Generalized state [p, p_dot, eta, eta_dot] (m, m/s, rad, rad/s).
        """

    def step(self, rotor_speeds: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` [s] holding ``rotor_speeds`` (B, n) [rad/s] constant.

        Parameters
        ----------
        rotor_speeds : ndarray, shape (B, n)
            Rotor-speed commands [rad/s], held over the step.
        dt : float
            The interval to advance [s] (a control period: a whole number of plant steps).
        """

    def observe(self) -> np.ndarray:
        """The generalized state q (B, 12)."""

    def keep(self, index: np.ndarray) -> None:
        """Go on with only the members ``index`` (positions in the current batch); ``batch_size`` shrinks.

        The closed loop drops runs that have diverged, so the survivors fly faster.

        Parameters
        ----------
        index : ndarray of int
            Positions in the current batch to keep.
        """
