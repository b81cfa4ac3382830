"""E-L's penalty: the fraction of c-E-L's stable K_i range that compensating with the literature model loses.

``penalty = 1 - K_i,EL / K_i,cEL``, both K_i boundaries from the sampled closed loop linearised at the
yaw-tangent helix's relative equilibrium of the given tilt (:mod:`fbl.analysis.linear_engine`), for a batch of
(K_p, K_d) at a batch of tilts in one linearisation.  0: E-L costs nothing; 1: E-L has no stable K_i where c-E-L
has some; negative: E-L's error happens to widen the range.  Where c-E-L itself has no stable K_i > 0 there is
nothing to lose and the penalty is NaN (a named status, not a number).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fbl.analysis.linear_engine import LINEAR_PLANTS, STATUS_OK, Group, LoopSettings, ki_boundaries, linearize_groups
from fbl.control.compensation import CompensationName
from fbl.control.controller import Gains
from fbl.control.feasibility import check_flyable
from fbl.dynamics import kinematics as kin
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError, check_choice, check_finite
from trajectories.registry import TrajectorySpec
from trajectories.shapes import Helix, helix_rate_for_tilt

__all__ = ["periodic_el_penalty", "check_peak_tilts_deg",
           "COMPS", "Penalty", "el_penalty", "penalty_of", "check_tilts_deg", "max_tilt_deg"]

#: The two compensations compared, in the order of the last axis of :attr:`Penalty.ki`.
COMPS = (CompensationName.EL.value, CompensationName.CEL.value)


def max_tilt_deg(vehicle: Vehicle | None) -> float:
    """The largest helix tilt [deg] the vehicle's thrust can hold: ``acos(m g / T_max)``, T_max the thrust with every
    rotor at ``max_rotor_speed`` (a level helix of tilt theta needs ``T = m g / cos(theta)``); 90 without a
    speed limit (or without a vehicle).  At it every rotor is at its limit: no torque is left, the allocation clips
    and the tick map has no equilibrium to linearise about.

    Parameters
    ----------
    vehicle : Vehicle or None
        The vehicle.

    Returns
    -------
    float
    """
    tw = None if vehicle is None else vehicle.thrust_to_weight()
    return 90.0 if tw is None else float(np.degrees(np.arccos(min(1.0, 1.0 / tw))))


def check_tilts_deg(name: str, tilts: object, vehicle: Vehicle | None = None, top: float = 90.0,
                    why: str = "") -> np.ndarray:
    """``tilts`` [deg] as a 1-D float array of distinct tilts, each in [0, 90) and below the largest tilt the
    vehicle's thrust can hold (:func:`max_tilt_deg`); else :class:`ParameterError` naming ``name``.  The tilt
    rule the atlas, the penalty and the margins share.

    Parameters
    ----------
    name : str
        The parameter's name in the message.
    tilts : float or array_like
        Helix tilts [deg].
    vehicle : Vehicle, optional
        The vehicle whose thrust limit bounds the tilts (none: [0, 90)).
    top : float, default 90
        A lower bound than 90 deg of an analysis that cannot go further (``fbl margins``: 60), its reason ``why``.
    why : str, default ""
        Why ``top``.
    """
    arr = np.atleast_1d(check_finite(name, tilts)).astype(float)
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(name, tilts, "a 1-D list of at least one tilt [deg]")
    if top < 90 and np.any((arr < 0) | (arr > top)):
        raise ParameterError(name, float(arr[(arr < 0) | (arr > top)][0]), f"helix tilts in [0, {top:g}] deg", why)
    bad = (arr < 0) | (arr >= 90)
    if np.any(bad):
        raise ParameterError(name, float(arr[bad][0]), "helix tilts in [0, 90) deg (tilt = atan(r W^2 / g))")
    top = max_tilt_deg(vehicle)
    if vehicle is not None and np.any(arr >= top):
        raise ParameterError(name, float(arr[arr >= top][0]), f"helix tilts in [0, {top:.4g}) deg",
                             f"{vehicle.name}'s thrust at max_rotor_speed (thrust/weight "
                             f"{vehicle.thrust_to_weight():.4g}) holds a level helix up to {top:.4g} deg: beyond it "
                             "the rotors cannot carry m g / cos(tilt)")
    values, counts = np.unique(arr, return_counts=True)
    if np.any(counts > 1):
        raise ParameterError(name, float(values[counts > 1][0]), "distinct tilts [deg] (this one is given twice)")
    return arr


def check_peak_tilts_deg(name: str, tilts: object, vehicle: Vehicle | None = None) -> np.ndarray:
    """A periodic path's peak tilts [deg]: :func:`check_tilts_deg`'s rule, and each > 0 (a path that moves; at 0
    it is hover); else :class:`ParameterError` naming ``name``.  The rule the periodic penalty, the periodic atlas
    and its command share.

    Parameters
    ----------
    name, tilts, vehicle
        As :func:`check_tilts_deg` takes them, ``tilts`` the peak tilts [deg].
    """
    arr = check_tilts_deg(name, tilts, vehicle)
    if np.any(arr <= 0):
        raise ParameterError(name, float(arr[arr <= 0][0]), "peak tilts in (0, 90) deg (a path that moves; at 0 it "
                             "is hover: the helix's tilt 0, fbl.analysis.penalty.el_penalty)")
    return arr


def penalty_of(ki: np.ndarray, status: np.ndarray) -> np.ndarray:
    """``1 - K_i,EL / K_i,cEL`` over the leading axes of ``ki`` (..., 2) [E-L, c-E-L]; NaN where c-E-L's ``status``
    is not ok (no stable K_i: nothing to lose).  1 where only E-L has none (its boundary is 0).

    Parameters
    ----------
    ki : ndarray, shape (..., 2)
        K_i boundaries [1/s^3] of E-L and c-E-L.
    status : ndarray of str, shape (..., 2)
        Their statuses (:data:`fbl.analysis.linear_engine.STATUSES`).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        p = 1.0 - ki[..., 0] / ki[..., 1]
    return np.where(status[..., 1] == STATUS_OK, p, np.nan)


@dataclass
class Penalty:
    """Both boundaries and E-L's penalty at M gain pairs and T tilts.

    Parameters
    ----------
    tilts_deg : ndarray, shape (T,)
        Helix tilts [deg].
    kp, kd : ndarray, shape (M,)
        The gain pairs [1/s^2], [1/s].
    ki : ndarray, shape (T, M, 2)
        K_i boundary [1/s^3] of E-L (last index 0) and c-E-L (1); 0 where there is none.
    status : ndarray of str, shape (T, M, 2)
        Each boundary's status (:data:`fbl.analysis.linear_engine.STATUSES`).
    settings : LoopSettings
        Vehicle, plant and timing.
    radius, climb : float
        The helix [m], [m/s].
    kp_pos, kd_pos : float
        Position gains [1/s^2], [1/s].
    residual : ndarray, shape (T, M, 2), optional
        On a periodic reference (:func:`periodic_el_penalty`): the largest relative closing error of the periodic
        orbits each boundary's search found (:class:`fbl.analysis.floquet.FloquetBoundaries` ``residual``).
    period_ticks : ndarray of int, shape (T,), optional
        On a periodic reference: the control ticks of one period at each peak tilt.
    """

    tilts_deg: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray
    status: np.ndarray
    settings: LoopSettings
    radius: float
    climb: float
    kp_pos: float
    kd_pos: float
    residual: np.ndarray | None = None
    period_ticks: np.ndarray | None = None

    @property
    def penalty(self) -> np.ndarray:
        """(T, M): :func:`penalty_of` the boundaries."""
        return penalty_of(self.ki, self.status)


def _gain_pairs(kp: np.ndarray | float, kd: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """The M (K_p, K_d) pairs of ``kp`` and ``kd`` broadcast together, flat (M,) each."""
    kp_a, kd_a = np.broadcast_arrays(np.atleast_1d(np.asarray(kp, dtype=float)),
                                     np.atleast_1d(np.asarray(kd, dtype=float)))
    return kp_a.ravel(), kd_a.ravel()


def el_penalty(vehicle: Vehicle, kp: np.ndarray | float, kd: np.ndarray | float,
               tilts_deg: np.ndarray | float = 30.0, plant: str = "analytic-rotors", *,
               radius: float = TrajectorySpec.radius, climb: float = TrajectorySpec.climb,
               kp_pos: float = float(Gains.kp_pos), kd_pos: float = float(Gains.kd_pos), rate: float = 1000.0,
               plant_step: float = 1e-3, integrator: str = "rk4", sequence: str = kin.DEFAULT_SEQUENCE,
               allocation: str = "auto", rtol: float = 1e-4, yaw_ratio: float = 1.0) -> Penalty:
    """E-L's penalty at each (K_p, K_d) pair and tilt: one batched linearisation (module docstring).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    kp, kd : float or ndarray, shape (M,)
        Attitude gain pairs [1/s^2], [1/s] (broadcast together).
    tilts_deg : float or ndarray, default 30
        Helix tilts [deg], distinct, each in [0, 90) and below the vehicle's :func:`max_tilt_deg`.
    plant : {"analytic", "analytic-rotors"}, default "analytic-rotors"
        The plant linearised (the vehicle's rotor states, motor lag and reaction allocation by default).
    radius : float, default 5
        Helix radius [m].
    climb : float, default 0.5
        Helix climb rate [m/s].
    kp_pos, kd_pos : float, default 4
        Position gains [1/s^2], [1/s].
    rate : float, default 1000
        Control rate [Hz].
    plant_step : float, default 1e-3
        Plant integration step [s].
    integrator : str, default "rk4"
        The plant's fixed-step method.
    sequence : str, default "ZYX"
        Euler sequence (first rotation about z).
    allocation : str, default "auto"
        The controller's allocation.
    rtol : float, default 1e-4
        Relative tolerance of each boundary.
    yaw_ratio : float, default 1
        The yaw loop's bandwidth relative to roll and pitch (:func:`fbl.control.controller.yaw_scaled`); K_p,
        K_d and the boundaries are roll/pitch's.

    Returns
    -------
    Penalty
    """
    check_choice("plant", plant, LINEAR_PLANTS)
    tilts = check_tilts_deg("tilts_deg", tilts_deg, vehicle)
    kp_a, kd_a = _gain_pairs(kp, kd)
    radius = float(radius)
    if not (np.isfinite(radius) and radius > 0):
        raise ParameterError("radius", radius, "a helix radius > 0 m")
    settings = LoopSettings.of(vehicle, plant_name=plant, rate=rate, plant_step=plant_step, integrator=integrator,
                               sequence=sequence, allocation=allocation, yaw_ratio=yaw_ratio)
    W = helix_rate_for_tilt(np.radians(tilts), radius, vehicle.gravity)
    groups = [Group(Helix(radius, float(w), climb), c, kp_a, kd_a, kp_pos, kd_pos)
              for w in W for c in COMPS]
    b = ki_boundaries(linearize_groups(settings, groups), rtol)
    shape = (tilts.size, len(COMPS), kp_a.size)
    ki = np.moveaxis(b.ki.reshape(shape), 1, -1)
    status = np.moveaxis(b.status.reshape(shape), 1, -1)
    return Penalty(tilts, kp_a, kd_a, ki, status, settings, radius, float(climb), float(kp_pos), float(kd_pos))


def periodic_el_penalty(vehicle: Vehicle, kp: np.ndarray | float, kd: np.ndarray | float, trajectory: str = "lissajous",
                        peak_tilts_deg: np.ndarray | float = 20.0, plant: str = "analytic-rotors", *,
                        radius: float = TrajectorySpec.radius, kp_pos: float = float(Gains.kp_pos),
                        kd_pos: float = float(Gains.kd_pos), rate: float = 1000.0, plant_step: float = 1e-3,
                        integrator: str = "rk4", sequence: str = kin.DEFAULT_SEQUENCE, allocation: str = "auto",
                        rtol: float = 1e-3, yaw_ratio: float = 1.0, jacobian_stride: int | None = None) -> Penalty:
    """E-L's penalty at M gain pairs on a periodic reference, from Floquet theory (:mod:`fbl.analysis.floquet`).

    For each peak tilt the named reference of size ``radius`` is set by that peak tilt
    (:class:`trajectories.registry.TrajectorySpec` ``peak_tilt``, the period a whole 20 ms) and both boundaries
    are the spectral-radius boundaries of the loop's monodromy along its periodic orbit.  The same outputs as
    :func:`el_penalty`, with ``tilts_deg`` the peak tilts.  All pairs of a peak tilt are one batch of the engine
    (docs/floquet.md: about 0.3-0.5 s per boundary on one thread at scale, a few seconds for a lone pair).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    kp, kd : float or ndarray, shape (M,)
        Attitude gain pairs [1/s^2], [1/s] (broadcast together).
    trajectory : str, default "lissajous"
        A periodic reference of :data:`trajectories.registry.TRAJECTORIES` (``lissajous``,
        ``circle-fixed-heading``, ``lemniscate``; the helix and circle work too, as periodic orbits).
    peak_tilts_deg : float or ndarray, default 20
        Peak tilts [deg], distinct, each in (0, 90) and below the vehicle's :func:`max_tilt_deg`, and each a
        reference the rotors can fly at every tick (:func:`fbl.control.feasibility.check_flyable`: else
        :class:`ParameterError` naming ``peak_tilt_deg``, with the largest peak tilt and the smallest radius that
        fit; the nose-first lemniscate's yaw asks the most of the drag torque).
    plant : {"analytic", "analytic-rotors"}, default "analytic-rotors"
        The plant linearised.
    radius : float, default 5
        The reference's size [m] (the registry's radius).
    kp_pos, kd_pos, rate, plant_step, integrator, sequence, allocation, yaw_ratio
        As :func:`el_penalty`.
    rtol : float, default 1e-3
        Relative tolerance of each boundary.
    jacobian_stride : int, optional
        Ticks between the tick Jacobians taken by finite differences, the others interpolated
        (:func:`fbl.analysis.floquet.floquet_boundaries`; default :data:`fbl.analysis.floquet.JACOBIAN_STRIDE`,
        1 for every tick's).

    Returns
    -------
    Penalty
    """
    from fbl.analysis.floquet import JACOBIAN_STRIDE, check_stride, floquet_boundaries, period_ticks

    stride = check_stride(JACOBIAN_STRIDE if jacobian_stride is None else jacobian_stride)

    check_choice("plant", plant, LINEAR_PLANTS)
    tilts = check_peak_tilts_deg("peak_tilt_deg", peak_tilts_deg, vehicle)
    settings = LoopSettings.of(vehicle, plant_name=plant, rate=rate, plant_step=plant_step, integrator=integrator,
                               sequence=sequence, allocation=allocation, yaw_ratio=yaw_ratio)
    kp_a, kd_a = _gain_pairs(kp, kd)
    M = kp_a.size
    ki = np.zeros((tilts.size, M, len(COMPS)))
    residual = np.zeros((tilts.size, M, len(COMPS)))
    status = np.empty((tilts.size, M, len(COMPS)), dtype=object)
    periods = np.zeros(tilts.size, dtype=int)
    specs = [TrajectorySpec(name=trajectory, radius=radius, peak_tilt=float(tilt)) for tilt in tilts]
    for spec in specs:  # up front: a reference the rotors cannot fly has no orbit to linearise about
        check_flyable(vehicle, spec, rate, sequence)
    for t, spec in enumerate(specs):
        ref = spec.build()
        groups = [Group(ref, c, kp_a, kd_a, kp_pos, kd_pos) for c in COMPS]  # type: ignore[arg-type]
        periods[t] = period_ticks(ref, rate)
        fb = floquet_boundaries(settings, groups, int(periods[t]), rtol=rtol, jacobian_stride=stride)
        ki[t] = fb.ki.reshape(len(COMPS), M).T
        residual[t] = fb.residual.reshape(len(COMPS), M).T
        status[t] = fb.status.reshape(len(COMPS), M).T
    return Penalty(tilts, kp_a, kd_a, ki, status.astype(str), settings, float(radius), 0.0, float(kp_pos),
                   float(kd_pos), residual, periods)
