"""The trajectory contract.

A trajectory is any object with ``__call__(t: float) -> Reference`` and a
``batch_size`` attribute.  It may also offer ``tabulate(times) -> (K, B, 18)``,
the :meth:`Reference.packed` rows at K times in one vectorised call; the
closed loops then read their references block by block from it instead of
calling the trajectory once per tick (:func:`fbl.sim.fused.reference_table`), and a ``name`` (the shapes of
:mod:`trajectories.shapes` have theirs: ``"helix"``, ``"circle"``, ...; :func:`trajectory_name` reads it, or
makes one from the class of a trajectory without).  The reference carries
the flat outputs of a
multirotor (position and yaw) with their analytic derivatives up to snap, so
the controller can feed forward desired attitude rates and accelerations
without numerical differentiation.  Every array has a leading batch axis B
(parameters of a trajectory may differ across the batch), e.g.::

    class Hold:
        batch_size = 1
        def __call__(self, t):
            return Reference.stationary(np.zeros((1, 3)))

is a complete (if dull) trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from fbl.kernels.layout import (
    REF_A,
    REF_J,
    REF_P,
    REF_PSI,
    REF_PSI_DDOT,
    REF_PSI_DOT,
    REF_S,
    REF_SIZE,
    REF_V,
)

__all__ = ["Reference", "Trajectory", "trajectory_name"]


@dataclass(frozen=True)
class Reference:
    """Flat outputs at one time, batch-first.

    Attributes
    ----------
    p, v, a, j, s : ndarray (B, 3)
        Position [m], velocity [m/s], acceleration [m/s^2], jerk [m/s^3], snap [m/s^4], inertial frame.
    psi, psi_dot, psi_ddot : ndarray (B,)
        Heading [rad] and its derivatives.  The heading direction
        ``x_c = [cos psi, sin psi, 0]`` lies in the body x-z plane (``y_b . x_c = 0``:
        x_b is x_c made orthogonal to the thrust axis, as in Mellinger & Kumar's
        flatness construction, :mod:`fbl.control.flatness`).  This is the angle of x_b's
        horizontal projection when the tilt is along or across the heading (a
        tangent-yaw helix); otherwise the two differ by
        ``atan2(-(x_c . z_b)(y_c . z_b), 1 - (x_c . z_b)^2)``.
    """

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    s: np.ndarray
    psi: np.ndarray
    psi_dot: np.ndarray
    psi_ddot: np.ndarray

    @property
    def batch_size(self) -> int:
        """Number of members B."""
        return int(self.p.shape[0])

    @classmethod
    def stationary(cls, p: np.ndarray, psi: np.ndarray | float = 0.0) -> Reference:
        """Hold position ``p`` and heading ``psi`` (all derivatives zero).

        Parameters
        ----------
        p : ndarray, shape (B, 3) or (3,)
            Position [m], inertial frame.
        psi : float or ndarray, shape (B,), default 0
            Heading [rad].

        Returns
        -------
        Reference
        """
        p = np.atleast_2d(np.asarray(p, dtype=float))
        z = np.zeros_like(p)
        psi = np.broadcast_to(np.asarray(psi, dtype=float), p.shape[:1]).copy()
        zb = np.zeros(p.shape[:1])
        return cls(p, z, z.copy(), z.copy(), z.copy(), psi, zb, zb.copy())

    def packed(self) -> np.ndarray:
        """(B, 18) array [p, v, a, j, s, psi, psi_dot, psi_ddot], the layout the controller kernels read."""
        return np.ascontiguousarray(np.concatenate(
            [self.p, self.v, self.a, self.j, self.s, self.psi[:, None], self.psi_dot[:, None],
             self.psi_ddot[:, None]], axis=1))

    @classmethod
    def from_packed(cls, row: np.ndarray) -> Reference:
        """The Reference of a packed array: the inverse of :meth:`packed` (fields are views of ``row``).

        Parameters
        ----------
        row : ndarray, shape (B, 18)
            [p, v, a, j, s, psi, psi_dot, psi_ddot] in columns 0:3, 3:6, 6:9, 9:12, 12:15, 15, 16, 17.

        Returns
        -------
        Reference
        """
        row = np.asarray(row, dtype=float)
        if row.ndim != 2 or row.shape[1] != REF_SIZE:
            raise ValueError(f"a packed reference is a (B, 18) array, not {row.shape}")
        return cls(row[:, REF_P], row[:, REF_V], row[:, REF_A], row[:, REF_J], row[:, REF_S], row[:, REF_PSI],
                   row[:, REF_PSI_DOT], row[:, REF_PSI_DDOT])

    def take(self, index: np.ndarray) -> Reference:
        """The batch members ``index``.

        Parameters
        ----------
        index : ndarray of int or bool
            An index array or boolean mask over the batch.

        Returns
        -------
        Reference
        """
        return Reference(*(getattr(self, f)[index] for f in self.__dataclass_fields__))

    def broadcast(self, batch_size: int) -> Reference:
        """This reference repeated to ``batch_size`` members (only from B = 1 or B = batch_size).

        Parameters
        ----------
        batch_size : int
            The batch size wanted.

        Returns
        -------
        Reference
        """
        if self.batch_size == batch_size:
            return self
        if self.batch_size != 1:
            raise ValueError(f"cannot broadcast a reference of batch {self.batch_size} to {batch_size}")
        return Reference(*(np.repeat(getattr(self, f), batch_size, axis=0) for f in self.__dataclass_fields__))


@runtime_checkable
class Trajectory(Protocol):
    """Anything that maps a time [s] to a :class:`Reference`."""

    batch_size: int

    def __call__(self, t: float) -> Reference:
        """The reference at time ``t`` [s]."""


def trajectory_name(trajectory: Trajectory) -> str:
    """The name of ``trajectory``: its ``name`` (every shape of :mod:`trajectories.shapes` has one), else its class
    name in lower case (a user trajectory without one).

    Parameters
    ----------
    trajectory : Trajectory
        Any trajectory.

    Returns
    -------
    str
    """
    name = getattr(trajectory, "name", None)
    return name if isinstance(name, str) and name else type(trajectory).__name__.lower()
