"""Can the vehicle fly a reference?  The rotor speeds differential flatness asks for along it, against the limits.

Along a reference the flat outputs fix the thrust T and the body rates omega, omega_dot (:mod:`fbl.control.flatness`),
so the rigid body needs the torque ``M = J omega_dot + omega x J omega`` (eqs. 9-10 with the N-E model) and the
controller's mixing asks for ``w^2 = A^+ [T, M]`` (:func:`fbl.kernels.control._allocate_k`, static mixing), which it
clips to ``[0, max_rotor_speed^2]``.  Where any rotor's ``w^2`` leaves that interval somewhere along the reference,
the controller clips there and the reference is no orbit of the loop: a linearisation about it (Floquet's periodic
orbit, :mod:`fbl.analysis.floquet`) is about a loop that does not exist.  The typical case is the yaw: a drag torque
``k_m w^2`` is a weak actuator, and a heading that follows a small path (the lemniscate flown nose first) asks for a
yaw acceleration ``~ tan(peak tilt) / size`` the rotors cannot give (``w^2 < 0`` on one pair, beyond the maximum on
the other).

:func:`rotor_demand` computes the demand, split into the share of the thrust (``A^+ [T, 0]``) and of the torque
(``A^+ [0, M]``).  For a planar shape of the registry at a fixed peak tilt the thrust's share is the same at every
size and the torque's scales as ``1 / size`` (``a ~ size W^2`` with ``size W^2`` fixed by the tilt, ``omega ~ W``,
``omega_dot ~ W^2``), so :meth:`RotorDemand.torque_scale`, the largest factor on the torque's share within the
limits, gives the smallest size that fits in closed form: ``size / torque_scale``.

Exact for the static allocation on the N-E plant (``analytic``); on the plants with rotor states it leaves out the
rotors' own reaction and gyroscopic torques (``J_r``), a small share on the presets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fbl.control.flatness import desired_attitude
from fbl.dynamics import kinematics as kin
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError
from fbl.kernels.layout import REF_A, REF_J, REF_PSI, REF_PSI_DDOT, REF_PSI_DOT, REF_S
from trajectories.reference import Trajectory
from trajectories.registry import TrajectorySpec

__all__ = ["RotorDemand", "rotor_demand", "reference_rows", "check_flyable"]


@dataclass(frozen=True)
class RotorDemand:
    """The squared rotor speeds [rad^2/s^2] a reference asks for at K samples, split into thrust and torque shares.

    Parameters
    ----------
    hold : ndarray, shape (K, n)
        ``A^+ [T, 0]``: the share of the thrust.
    turn : ndarray, shape (K, n)
        ``A^+ [0, M]``: the share of the torque ``M = J omega_dot + omega x J omega``.
    limit_sq : float
        ``max_rotor_speed^2`` (inf without a maximum); the floor is 0.
    """

    hold: np.ndarray
    turn: np.ndarray
    limit_sq: float

    @property
    def squared(self) -> np.ndarray:
        """(K, n) ``w^2 = A^+ [T, M]``, unclipped."""
        return self.hold + self.turn

    @property
    def clipped(self) -> np.ndarray:
        """(K,) where some rotor's ``w^2`` is below 0 or above ``limit_sq``: the controller clips there."""
        u = self.squared
        return np.any((u < 0.0) | (u > self.limit_sq), axis=1)

    @property
    def flyable(self) -> bool:
        """No sample clipped."""
        return not bool(np.any(self.clipped))

    @property
    def lowest_sq(self) -> float:
        """The smallest ``w^2`` asked for [rad^2/s^2] (below 0: a torque the rotors' drag cannot make)."""
        return float(np.min(self.squared))

    @property
    def highest(self) -> float:
        """The largest rotor speed asked for [rad/s]."""
        return float(np.sqrt(max(float(np.max(self.squared)), 0.0)))

    def torque_scale(self) -> float:
        """The largest factor ``x >= 0`` with ``hold + x turn`` within ``[0, limit_sq]`` at every sample (>= 1:
        flyable; inf: the torque never reaches a limit); 0 where the thrust alone does not fit.

        Returns
        -------
        float
        """
        a, b = self.hold, self.turn
        if np.any((a < 0.0) | (a > self.limit_sq)):
            return 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            up = np.where(b > 0.0, (self.limit_sq - a) / b, np.inf)
            down = np.where(b < 0.0, -a / b, np.inf)
        return float(min(np.min(up), np.min(down)))

    def describe(self, vehicle: Vehicle) -> str:
        """One line of what the reference asks of ``vehicle``'s rotors.

        Parameters
        ----------
        vehicle : Vehicle
            The vehicle the demand was computed for.

        Returns
        -------
        str
        """
        top = "no maximum" if not np.isfinite(self.limit_sq) else f"max_rotor_speed {np.sqrt(self.limit_sq):.4g} rad/s"
        low = " (below 0: a torque the rotors' drag cannot make)" if self.lowest_sq < 0 else ""
        return (f"by flatness it asks {vehicle.name}'s rotors for w^2 from {self.lowest_sq:.3g} rad^2/s^2{low} up to "
                f"w = {self.highest:.4g} rad/s against 0 and {top}, so the controller clips on "
                f"{100 * float(np.mean(self.clipped)):.0f} % of the period")


def rotor_demand(vehicle: Vehicle, rows: np.ndarray, sequence: str = kin.DEFAULT_SEQUENCE) -> RotorDemand:
    """The rotor speeds the reference rows ``rows`` ask ``vehicle`` for (module docstring).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (mass, inertia, allocation, max rotor speed).
    rows : ndarray, shape (K, 18)
        Packed reference rows (``trajectory.tabulate(times)[:, 0]``), e.g. every control tick of one period.
    sequence : str, default "ZYX"
        Euler sequence (the demand does not depend on it; the flatness solution is computed in it).

    Returns
    -------
    RotorDemand
    """
    rows = np.atleast_2d(np.asarray(rows, dtype=float))
    d = desired_attitude(rows[:, REF_A], rows[:, REF_J], rows[:, REF_S], rows[:, REF_PSI], rows[:, REF_PSI_DOT],
                         rows[:, REF_PSI_DDOT], vehicle.mass, vehicle.gravity, sequence)
    J = np.asarray(vehicle.inertia, dtype=float)
    M = d.omega_dot @ J.T + np.cross(d.omega, d.omega @ J.T)
    hold = vehicle.rotor_speeds_squared(d.T, np.zeros_like(M))
    turn = vehicle.rotor_speeds_squared(np.zeros_like(d.T), M)
    w = vehicle.max_rotor_speed
    return RotorDemand(hold, turn, np.inf if w is None else float(w) ** 2)


def reference_rows(trajectory: Trajectory, rate: float) -> np.ndarray | None:
    """(P, 18) the packed rows of ``trajectory`` at the P control ticks of one period at ``rate`` [Hz]
    (``round(period * rate)`` ticks); None for a trajectory without a period.

    Parameters
    ----------
    trajectory : Trajectory
        A shape of :mod:`trajectories.shapes` (B = 1).
    rate : float
        Control rate [Hz].
    """
    period = getattr(trajectory, "period", None)
    if period is None:
        return None
    ticks = max(int(round(float(period) * float(rate))), 1)
    return trajectory.tabulate(np.arange(ticks) / float(rate))[:, 0]  # type: ignore[attr-defined]


def _largest(fits, top: float, iterations: int = 40) -> float:
    """The largest x in (0, top) with ``fits(x)`` (bisection; ``fits`` true near 0 and false at ``top``)."""
    lo, hi = 0.0, float(top)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def _flyable(vehicle: Vehicle, spec: TrajectorySpec, rate: float, sequence: str) -> bool:
    rows = reference_rows(spec.build(), rate)
    return rows is None or rotor_demand(vehicle, rows, sequence).flyable


def check_flyable(vehicle: Vehicle, spec: TrajectorySpec, rate: float = 1000.0,
                  sequence: str = kin.DEFAULT_SEQUENCE, tilt_name: str = "peak_tilt_deg",
                  rate_name: str = "helix_rate") -> RotorDemand | None:
    """The rotor demand of the reference ``spec`` at every control tick of one period; :class:`ParameterError`
    where the controller would clip somewhere (module docstring), naming the parameter that sets how hard the path
    is flown (``tilt_name`` when ``spec.peak_tilt`` is set, else ``rate_name``), its value and the largest that
    fits at this size, and the smallest size that fits at this peak tilt.  None for a reference without a period.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    spec : TrajectorySpec
        The reference.
    rate : float, default 1000
        Control rate [Hz]: the ticks checked.
    sequence : str, default "ZYX"
        Euler sequence.
    tilt_name, rate_name : str
        The names of the peak tilt and of the rate in the message (``"--peak-tilt"`` on the command line).

    Returns
    -------
    RotorDemand or None
    """
    rows = reference_rows(spec.build(), rate)
    if rows is None:
        return None
    demand = rotor_demand(vehicle, rows, sequence)
    if demand.flyable:
        return demand
    what = f"the {spec.name} of radius {spec.radius:g} m"
    if spec.peak_tilt is not None:
        scale = demand.torque_scale()
        size = f"radius >= about {spec.radius / scale:.4g} m" if scale > 0 else "no radius"
        top = _largest(lambda t: _flyable(vehicle, TrajectorySpec(spec.name, spec.radius, climb=spec.climb,
                                                                  yaw=spec.yaw, peak_tilt=t), rate, sequence),
                       float(spec.peak_tilt))
        raise ParameterError(tilt_name, spec.peak_tilt, f"a peak tilt below about {top:.3g} deg for {what} on "
                             f"{vehicle.name} (or {size} at {spec.peak_tilt:g} deg)",
                             f"{what} at {spec.peak_tilt:g} deg peak tilt is no reference the vehicle can fly: "
                             + demand.describe(vehicle))
    top = _largest(lambda w: _flyable(vehicle, TrajectorySpec(spec.name, spec.radius, helix_rate=w, climb=spec.climb,
                                                              yaw=spec.yaw), rate, sequence), float(spec.helix_rate))
    raise ParameterError(rate_name, spec.helix_rate, f"a rate below about {top:.3g} rad/s for {what} on "
                         f"{vehicle.name}", f"{what} at {spec.helix_rate:g} rad/s is no reference the vehicle can "
                         "fly: " + demand.describe(vehicle))
