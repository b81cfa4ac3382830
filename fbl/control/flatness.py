"""Differential flatness of the multirotor: attitude and its derivatives from the flat outputs.

Given the acceleration to realise a (and its derivatives j, s) and the heading
psi, the thrust direction is ``z_b = f / |f|`` with ``f = m (a + g e3)`` (eqs.
5, 7 inverted), the body x axis is the projection of ``[cos psi, sin psi, 0]``
orthogonal to z_b, and ``R_d = [x_b, y_b, z_b]``.  Differentiating
``R_dot = R S(omega)`` gives the body rates and their derivatives in closed form:

* ``z_b' = (f' - T' z_b) / T``, ``z_b'' = (f'' - T'' z_b - 2 T' z_b') / T`` with
  ``T' = z_b . f'``, ``T'' = z_b' . f' + z_b . f''``;
* ``omega_1 = -y_b . z_b'``, ``omega_2 = x_b . z_b'`` (from ``z_b' = omega_2 x_b - omega_1 y_b``);
* the heading constraint ``y_b . x_c = 0`` gives ``omega_3 = N / D``,
  ``N = omega_1 z_b . x_c + psi' y_b . y_c``, ``D = x_b . x_c``, differentiated once more for omega_3';

then ``eta_dot = W^-1 omega`` and ``eta_ddot = W^-1 (omega_dot - W_dot eta_dot)``
(eqs. 9-10 differentiated).  One allocation-free numba kernel per vehicle (tuples in, tuples out);
batch wrapper below.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from fbl.dynamics import kinematics as kin
from fbl.kernels.algebra import _store_m3, _v3
from fbl.kernels.control import _attitude_from_thrust_k, _desired_attitude_k, _pack_desired_k
from fbl.kernels.layout import DA_ETA, DA_ETA_DDOT, DA_ETA_DOT, DA_OMEGA, DA_OMEGA_DOT, DA_R, DA_SIZE, DA_T

__all__ = ["DesiredAttitude", "attitude_from_thrust", "desired_attitude"]


@njit(cache=True, error_model="numpy")
def _desired_attitude_b(a: np.ndarray, j: np.ndarray, s: np.ndarray, psi: np.ndarray, psi_d: np.ndarray,
                        psi_dd: np.ndarray, mass: float, g: float, ax: np.ndarray, near: np.ndarray,
                        use_near: bool) -> np.ndarray:
    out = np.empty((a.shape[0], DA_SIZE))
    axt = (ax[0], ax[1], ax[2])  # the axes as the fused loops hand them on: one compiled signature of the callees
    for b in range(a.shape[0]):
        d = _desired_attitude_k(_v3(a[b]), _v3(j[b]), _v3(s[b]), psi[b], psi_d[b], psi_dd[b], mass, g, axt,
                                _v3(near[b]), use_near)
        _pack_desired_k(d, out[b])
    return out


@njit(cache=True, error_model="numpy")
def _attitude_from_thrust_b(f: np.ndarray, psi: np.ndarray, T: np.ndarray, R: np.ndarray) -> None:
    for b in range(f.shape[0]):
        T[b], Rb = _attitude_from_thrust_k(_v3(f[b]), psi[b])
        _store_m3(R[b], Rb)


@dataclass(frozen=True)
class DesiredAttitude:
    """Thrust and attitude that realise a reference, batch-first.

    Parameters
    ----------
    T : ndarray, shape (B,)
        Thrust [N].
    R : ndarray, shape (B, 3, 3)
        Desired rotation, body -> inertial.
    eta, eta_dot, eta_ddot : ndarray, shape (B, 3)
        Desired Euler angles [rad], rates [rad/s] and accelerations [rad/s^2].
    omega, omega_dot : ndarray, shape (B, 3)
        Desired body rates [rad/s] and their derivative [rad/s^2], body frame.
    """

    T: np.ndarray
    R: np.ndarray
    eta: np.ndarray
    eta_dot: np.ndarray
    eta_ddot: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray

    @classmethod
    def unpack(cls, packed: np.ndarray) -> DesiredAttitude:
        """From the (B, 25) layout of the kernels.

        Parameters
        ----------
        packed : ndarray, shape (B, 25)
            [T, eta, eta_dot, eta_ddot, omega, omega_dot, R (9, row-major)] in the slots ``DA_*`` of
            :mod:`fbl.kernels.layout`.

        Returns
        -------
        DesiredAttitude
        """
        return cls(packed[:, DA_T], packed[:, DA_R].reshape(-1, 3, 3), packed[:, DA_ETA], packed[:, DA_ETA_DOT],
                   packed[:, DA_ETA_DDOT], packed[:, DA_OMEGA], packed[:, DA_OMEGA_DOT])


def attitude_from_thrust(f: np.ndarray, psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Thrust magnitude |f| and rotation R_d whose z axis is along f with heading psi.

    Parameters
    ----------
    f : ndarray, shape (B, 3)
        Thrust vector [N], inertial frame (m (a + g e3) for acceleration a).
    psi : ndarray, shape (B,)
        Heading [rad] (see :class:`trajectories.reference.Reference`).

    Returns
    -------
    T : ndarray, shape (B,)
        |f| [N].
    R : ndarray, shape (B, 3, 3)
        Desired rotation, body -> inertial.
    """
    f = np.atleast_2d(np.asarray(f, dtype=float))
    psi = np.broadcast_to(np.asarray(psi, dtype=float), f.shape[:1])
    T = np.empty(f.shape[0])
    R = np.empty((f.shape[0], 3, 3))
    _attitude_from_thrust_b(np.ascontiguousarray(f), np.ascontiguousarray(psi), T, R)
    return T, R


def desired_attitude(a: np.ndarray, j: np.ndarray, s: np.ndarray, psi: np.ndarray, psi_dot: np.ndarray,
                     psi_ddot: np.ndarray, mass: float, gravity: float,
                     sequence: str = kin.DEFAULT_SEQUENCE, near: np.ndarray | None = None) -> DesiredAttitude:
    """Attitude, body rates and their derivatives that realise acceleration ``a`` with heading ``psi``.

    Parameters
    ----------
    a, j, s : ndarray, shape (B, 3)
        Acceleration [m/s^2], jerk [m/s^3], snap [m/s^4] to realise.
    psi, psi_dot, psi_ddot : ndarray, shape (B,)
        Heading [rad] and its derivatives.
    mass : float
        Vehicle mass m [kg].
    gravity : float
        g [m/s^2].
    sequence : str, default "ZYX"
        Euler sequence of the returned eta.
    near : ndarray, shape (B, 3), optional
        Euler angles the result is unwrapped towards (see :func:`fbl.dynamics.kinematics.euler_from_rotation`).

    Returns
    -------
    DesiredAttitude
    """
    a = np.ascontiguousarray(np.atleast_2d(a), dtype=float)
    B = a.shape[0]

    def vec(x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), (B, 3)))

    def sca(x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), (B,)))

    nr = vec(np.zeros(3) if near is None else near)
    packed = _desired_attitude_b(a, vec(j), vec(s), sca(psi), sca(psi_dot), sca(psi_ddot), float(mass),
                                 float(gravity), kin.axes(sequence), nr, near is not None)
    return DesiredAttitude.unpack(packed)
