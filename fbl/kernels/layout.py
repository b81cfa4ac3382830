"""The packed layouts the kernels and their wrappers share, each named once.

Every array the kernel layer reads or writes by position is laid out here; code
elsewhere indexes with these names instead of ``6:9`` or an entry by its number: each block of three has its first
index (``Q_ETA0``) and its slice (``Q_ETA``).  They are module-level constants, so numba kernels use
them as compile-time globals (``_at3(q, Q_ETA0)``, :func:`fbl.kernels.algebra._at3`).

States (12 entries per vehicle).  The same positions mean different quantities in
the two states, so each has its own names:

* generalized state ``q = [p, p_dot, eta, eta_dot]`` (``Q_*``): inertial position [m]
  and velocity [m/s], Euler angles [rad] and their rates [rad/s]; what plants are
  observed in and the controller measures, and the state of the E-L models;
* Newton-Euler state ``x = [p, v, eta, omega]`` (``X_*``): position [m], *body*
  velocity [m/s], Euler angles [rad], *body* rates [rad/s] (eqs. 2-3).

Packed reference row (``REF_*``, 18 entries, :meth:`trajectories.reference.Reference.packed`):
``[p, v, a, j, s (3 each), psi, psi_dot, psi_ddot]``.

Desired attitude (``DA_*``, 25 entries, :func:`fbl.kernels.control._pack_desired_k`):
``[T, eta, eta_dot, eta_ddot, omega, omega_dot (3 each), R (9, row-major)]``.

Vehicle arrays (:class:`VehicleArrays`, :meth:`fbl.dynamics.vehicle.Vehicle.kernel_arrays`): the
parameters the kernels take of a vehicle, by name.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["STATE_SIZE", "Q_P", "Q_P_DOT", "Q_ETA", "Q_ETA_DOT", "Q_P0", "Q_P_DOT0", "Q_ETA0", "Q_ETA_DOT0",
           "X_P", "X_V", "X_ETA", "X_OMEGA", "X_P0", "X_V0", "X_ETA0", "X_OMEGA0", "X_ROTOR0",
           "REF_SIZE", "REF_P", "REF_V", "REF_A", "REF_J", "REF_S", "REF_P0", "REF_V0", "REF_A0", "REF_J0", "REF_S0",
           "REF_PSI", "REF_PSI_DOT", "REF_PSI_DDOT", "DA_SIZE", "DA_T", "DA_ETA", "DA_ETA_DOT", "DA_ETA_DDOT",
           "DA_OMEGA", "DA_OMEGA_DOT", "DA_R", "DA_ETA0", "DA_ETA_DOT0", "DA_ETA_DDOT0", "DA_OMEGA0",
           "DA_OMEGA_DOT0", "DA_R0", "VehicleArrays"]

#: entries of a state (q or x)
STATE_SIZE = 12


def _block3(first: int) -> slice:
    """The slice of the 3 entries from ``first`` on."""
    return slice(first, first + 3)


# generalized state q = [p, p_dot, eta, eta_dot]: the first index of each block, then the block
Q_P0, Q_P_DOT0, Q_ETA0, Q_ETA_DOT0 = 0, 3, 6, 9
Q_P, Q_P_DOT, Q_ETA, Q_ETA_DOT = (_block3(i) for i in (Q_P0, Q_P_DOT0, Q_ETA0, Q_ETA_DOT0))

# Newton-Euler state x = [p, v_body, eta, omega]
X_P0, X_V0, X_ETA0, X_OMEGA0 = 0, 3, 6, 9
X_P, X_V, X_ETA, X_OMEGA = (_block3(i) for i in (X_P0, X_V0, X_ETA0, X_OMEGA0))
#: the rotor plant's state (:mod:`fbl.kernels.rotors`) is x, then the n rotor spin speeds [rad/s] from here
X_ROTOR0 = STATE_SIZE

# packed reference row
REF_SIZE = 18
REF_P0, REF_V0, REF_A0, REF_J0, REF_S0 = 0, 3, 6, 9, 12
REF_P, REF_V, REF_A, REF_J, REF_S = (_block3(i) for i in (REF_P0, REF_V0, REF_A0, REF_J0, REF_S0))
REF_PSI, REF_PSI_DOT, REF_PSI_DDOT = 15, 16, 17

# packed desired attitude
DA_SIZE = 25
DA_T = 0
DA_ETA0, DA_ETA_DOT0, DA_ETA_DDOT0, DA_OMEGA0, DA_OMEGA_DOT0 = 1, 4, 7, 10, 13
DA_ETA, DA_ETA_DOT, DA_ETA_DDOT, DA_OMEGA, DA_OMEGA_DOT = (
    _block3(i) for i in (DA_ETA0, DA_ETA_DOT0, DA_ETA_DDOT0, DA_OMEGA0, DA_OMEGA_DOT0))
#: index of R[0][0] in the desired attitude (row i of R at DA_R0 + 3 i .. DA_R0 + 3 i + 2)
DA_R0 = 16
DA_R = slice(DA_R0, DA_R0 + 9)


class VehicleArrays(NamedTuple):
    """What the kernels need of a vehicle (SI units), read-only C-contiguous arrays.

    mass [kg]; gravity g [m/s^2]; J (3, 3) inertia [kg m^2]; A (4, n) allocation, ``[T, M] = A w^2``;
    A_pinv (n, 4) its pseudo-inverse; j_r rotor inertia J_r [kg m^2]; dirs (n,) spin directions d_i (+-1).
    """

    mass: float
    gravity: float
    J: np.ndarray
    A: np.ndarray
    A_pinv: np.ndarray
    j_r: float
    dirs: np.ndarray
