"""Euler-angle kinematics for all 12 sequences (paper eqs. 8-10).

Convention
----------
A sequence is three axis letters naming the *intrinsic* rotations that take the
inertial frame (IF) to the body frame (BF), in the order they are applied:
``"ZYX"`` (321, the default and the paper's) is first about z by psi, then
about the new y by theta, then about the newest x by phi, so that

    R(eta) = R_z(psi) R_y(theta) R_x(phi)        (body -> inertial).

The generalized coordinates are ordered as in the paper, eta = [phi, theta,
psi]: ``eta[0]`` is the angle of the *last* rotation (closest to the body),
``eta[2]`` of the first.  For any sequence ``s = s0 s1 s2``

    R(eta) = R_{s0}(eta[2]) R_{s1}(eta[1]) R_{s2}(eta[0]),
    omega = W(eta) eta_dot,  W = [e_{s2}, R_{s2}^T e_{s1}, (R_{s1} R_{s2})^T e_{s0}]   (eq. 8)

with omega the body angular velocity.  The columns are built exactly as in
the paper's derivation (I_31, A_2, B_3 for ZYX).  W never depends on eta[2].
det W = 0 at the sequence's gimbal lock: middle angle +-pi/2 for Tait-Bryan
sequences, 0 or pi for proper Euler sequences.

Implementation
--------------
Each equation is written once, as a numba kernel acting on one attitude
(the ``_*_k`` functions of the kernel layer, :mod:`fbl.kernels.euler`, reused by
the models, the controller and the fused simulation loops); the public functions are batch-first wrappers: ``eta`` has
shape (..., 3) and results keep the leading axes.  The kernels are
allocation-free: a 3-vector is a tuple of three floats and a 3 x 3 matrix a
tuple of its rows, so a kernel costs only its arithmetic (no heap, no BLAS
call for a 3 x 3 product) and numba inlines them into their callers.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba import njit

from fbl.errors import ParameterError, SingularAttitudeError
from fbl.kernels.algebra import _det3_k, _m3, _store_m3, _store_v3, _v3
from fbl.kernels.euler import _dW_k, _euler_k, _rotation_k, _W_k

__all__ = [
    "SEQUENCES",
    "TAIT_BRYAN",
    "PROPER_EULER",
    "DEFAULT_SEQUENCE",
    "SINGULAR_TOL",
    "check_sequence",
    "axes",
    "elementary",
    "rotation",
    "W",
    "W_inv",
    "W_dot",
    "body_axis_map",
    "check_body_axis",
    "dW_deta",
    "det_W",
    "check_regular",
    "euler_from_rotation",
    "wrap_angle",
    "skew",
    "cross",
]

TAIT_BRYAN = ("ZYX", "ZXY", "YXZ", "YZX", "XYZ", "XZY")
PROPER_EULER = ("ZXZ", "ZYZ", "YXY", "YZY", "XYX", "XZX")
SEQUENCES = TAIT_BRYAN + PROPER_EULER
DEFAULT_SEQUENCE = "ZYX"

#: |det W| below this counts as singular (about 0.06 deg from gimbal lock).
SINGULAR_TOL = 1e-3

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def check_sequence(sequence: str) -> str:
    """Validate an Euler sequence name (case-insensitive); return it upper-case.

    Parameters
    ----------
    sequence : str
        A name from ``SEQUENCES``; anything else raises :class:`fbl.errors.ParameterError`.

    Returns
    -------
    str
        The name in upper case.
    """
    seq = sequence.upper() if isinstance(sequence, str) else sequence
    if seq not in SEQUENCES:
        raise ParameterError("sequence", sequence, "one of " + ", ".join(SEQUENCES))
    return seq


def axes(sequence: str) -> np.ndarray:
    """The sequence's axis indices [s0, s1, s2] (0, 1, 2 for x, y, z) as an int64 array.

    Parameters
    ----------
    sequence : str
        Euler sequence, one of ``SEQUENCES``.

    Returns
    -------
    ndarray of int64, shape (3,)
    """
    seq = check_sequence(sequence)
    return np.array([_AXIS[c] for c in seq], dtype=np.int64)


# ---------------------------------------------------------- batch wrappers
# of the one-attitude kernels of fbl.kernels.euler
_ROTATION, _W = 0, 1  # which matrix _matrix_b builds


@njit(cache=True, error_model="numpy")
def _matrix_b(eta: np.ndarray, ax: np.ndarray, which: int) -> np.ndarray:
    """R(eta) (``which = _ROTATION``) or W(eta) (``_W``) of every attitude of the batch, (B, 3, 3)."""
    out = np.empty((eta.shape[0], 3, 3))
    axt = (ax[0], ax[1], ax[2])  # the axes as the fused loops hand them on: one compiled signature of the callees
    for b in range(eta.shape[0]):
        e = _v3(eta[b])
        _store_m3(out[b], _rotation_k(e, axt) if which == _ROTATION else _W_k(e, axt))
    return out


@njit(cache=True, error_model="numpy")
def _dW_b(eta: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.zeros((eta.shape[0], 3, 3, 3))
    axt = (ax[0], ax[1], ax[2])
    for b in range(eta.shape[0]):
        d01, d02, d12 = _dW_k(_W_k(_v3(eta[b]), axt))
        for i in range(3):
            out[b, 0, i, 1] = d01[i]
            out[b, 0, i, 2] = d02[i]
            out[b, 1, i, 2] = d12[i]
    return out


@njit(cache=True, error_model="numpy")
def _det_W_b(eta: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty(eta.shape[0])
    axt = (ax[0], ax[1], ax[2])
    for b in range(eta.shape[0]):
        out[b] = _det3_k(_W_k(_v3(eta[b]), axt))
    return out


@njit(cache=True, error_model="numpy")
def _euler_b(R: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty((R.shape[0], 3))
    axt = (ax[0], ax[1], ax[2])
    for b in range(R.shape[0]):
        _store_v3(out[b], _euler_k(_m3(R[b]), axt))
    return out


def _flat(a: np.ndarray, tail: tuple[int, ...], name: str) -> tuple[np.ndarray, tuple[int, ...]]:
    a = np.asarray(a, dtype=float)
    if a.shape[a.ndim - len(tail):] != tail:
        raise ParameterError(name, a.shape, f"an array whose trailing shape is {tail}")
    lead = a.shape[: a.ndim - len(tail)]
    return np.ascontiguousarray(a.reshape((-1,) + tail)), lead


def _per_attitude(batch: Callable[..., np.ndarray], eta: np.ndarray, sequence: str, tail: tuple[int, ...],
                  *args: int) -> np.ndarray:
    """``batch`` (a ``_*_b`` wrapper above) on the attitudes eta (..., 3): flattened to (B, 3), the result's
    trailing shape ``tail``, the leading axes restored."""
    e, lead = _flat(eta, (3,), "eta")
    return batch(e, axes(sequence), *args).reshape(lead + tail)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (a faster np.cross for (..., 3) arrays).

    Parameters
    ----------
    a, b : ndarray, shape (..., 3)
        Vectors (broadcast against each other).

    Returns
    -------
    ndarray, shape (..., 3)
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def skew(a: np.ndarray) -> np.ndarray:
    """S(a) with S(a) b = a x b (paper eq. 1).

    Parameters
    ----------
    a : ndarray, shape (..., 3)
        Vector.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        The skew-symmetric matrix of ``a``.
    """
    a = np.asarray(a, dtype=float)
    S = np.zeros(a.shape + (3,))
    S[..., 0, 1], S[..., 0, 2] = -a[..., 2], a[..., 1]
    S[..., 1, 0], S[..., 1, 2] = a[..., 2], -a[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -a[..., 1], a[..., 0]
    return S


def elementary(axis: int, angle: np.ndarray) -> np.ndarray:
    """Elementary rotation R_axis(angle).

    Parameters
    ----------
    axis : {0, 1, 2}
        Rotation axis: x, y or z.
    angle : ndarray, shape (...)
        Rotation angle [rad] (right-handed).

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(angle.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, j] = c, -s
    R[..., j, i], R[..., j, j] = s, c
    return R


def rotation(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """R(eta), body -> inertial (the R of eqs. 5-7): ``R_{s0}(eta[2]) R_{s1}(eta[1]) R_{s2}(eta[0])`` for ``s0 s1 s2``.

    Parameters
    ----------
    eta : ndarray, shape (..., 3)
        Euler angles [rad] in the paper's order: ``eta[0]`` is the angle of the sequence's last rotation (closest to
        the body), ``eta[2]`` of its first; for ZYX eta = [phi, theta, psi] (roll, pitch, yaw).
    sequence : str, default "ZYX"
        Euler sequence, one of ``SEQUENCES`` (six Tait-Bryan, six proper Euler; case-insensitive).

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    return _per_attitude(_matrix_b, eta, sequence, (3, 3), _ROTATION)


def W(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """W(eta) with omega = W eta_dot (eqs. 8-9): body angular velocity from Euler-angle rates.

    For ZYX, ``W = [[1, 0, -s theta], [0, c phi, s phi c theta], [0, -s phi, c phi c theta]]`` (the columns
    I_31, A_2, B_3 of eq. 8, in the order of eta = [phi, theta, psi]).

    Parameters
    ----------
    eta, sequence
        As for :func:`rotation`: Euler angles [rad], shape (..., 3), in the paper's order, and the sequence.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    return _per_attitude(_matrix_b, eta, sequence, (3, 3), _W)


def check_body_axis(sequence: str, what: str = "the literature E-L model") -> str:
    """Validate that ``sequence`` has a body-axis form (a Tait-Bryan sequence); return it upper-case.

    The literature E-L model (eq. 12) names its angles by body axis (phi about x, theta about y, psi about z) and
    equates the body torque with their generalized force component by component (:func:`body_axis_map`).  A proper
    Euler sequence (ZXZ, ...) rotates twice about the same body axis and its W(0) is singular: no such
    identification exists, so E-L is refused there (N-E and c-E-L stay).

    Parameters
    ----------
    sequence : str
        Euler sequence, one of ``SEQUENCES``.
    what : str
        What needs the body-axis form (named in the error).

    Raises
    ------
    ParameterError
        For a proper Euler sequence.
    """
    seq = check_sequence(sequence)
    if seq not in TAIT_BRYAN:
        raise ParameterError("sequence", seq, f"a Tait-Bryan sequence ({', '.join(TAIT_BRYAN)}) for {what}: a "
                             "proper Euler sequence rotates twice about one body axis (W(0) is singular), so "
                             "eq. 12 has no body-axis form there; N-E and c-E-L take every sequence")
    return seq


def body_axis_map(sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """W(0), the constant map from eta's order to body-axis order (eq. 8 at eta = 0), a permutation matrix.

    fbl orders eta by rotation (``eta[0]`` the innermost), so ``W(0) = [e_{s2}, e_{s1}, e_{s0}]``: the identity
    for ZYX only.  Authors who use another sequence name the angles by body axis (Mellinger and Kumar 2011 use
    Z-X-Y with phi about x, theta about y, psi about z), which makes their W(0) = I and their eq. 12
    ``J_R eta_ddot + C eta_dot = M`` a statement about the body torque M in body-axis order.  Written in fbl's
    eta order that model reads ``J_R eta_ddot + C eta_dot = W(0)^T M`` (the kernels'
    :func:`fbl.kernels.euler._W0T_k`), and its inversion ``M = W(0) (J_R v + C eta_dot) - tau_g``
    (W(0)^-T = W(0)).  At hover it is then Newton-Euler to first order, for every Tait-Bryan sequence.

    Parameters
    ----------
    sequence : str, default "ZYX"
        A Tait-Bryan sequence (:data:`TAIT_BRYAN`).

    Returns
    -------
    ndarray, shape (3, 3)
        The permutation matrix W(0).

    Raises
    ------
    ParameterError
        For a proper Euler sequence (:func:`check_body_axis`).
    """
    return W(np.zeros(3), check_body_axis(sequence))


def dW_deta(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """Partial derivatives dW/d eta_k, indexed ``[..., k, i, j]``.

    Column 1 depends on eta[0] only, dc1/deta0 = -e_{s2} x c1; column 2 gives
    dc2/deta0 = -e_{s2} x c2 and dc2/deta1 = -c1 x c2 (from d(R_a^T)/d alpha = -S(e_a) R_a^T).

    Parameters
    ----------
    eta, sequence
        As for :func:`W`, whose partial derivatives these are.

    Returns
    -------
    ndarray, shape (..., 3, 3, 3)
    """
    return _per_attitude(_dW_b, eta, sequence, (3, 3, 3))


def W_dot(eta: np.ndarray, eta_dot: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """dW/dt = sum_k (dW/d eta_k) eta_dot_k (the W-dot of the Coriolis term, eqs. 14 and 32).

    Parameters
    ----------
    eta, sequence
        As for :func:`rotation`: Euler angles [rad], shape (..., 3), in the paper's order, and the sequence.
    eta_dot : ndarray, shape (..., 3)
        Euler-angle rates [rad/s].

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    return np.einsum("...kij,...k->...ij", dW_deta(eta, sequence), np.asarray(eta_dot, dtype=float))


def det_W(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """det W(eta): +-cos(eta[1]) for Tait-Bryan, +-sin(eta[1]) for proper Euler sequences.

    Parameters
    ----------
    eta, sequence
        As for :func:`W`, whose determinant this is.

    Returns
    -------
    ndarray, shape (...)
    """
    return _per_attitude(_det_W_b, eta, sequence, ())


def check_regular(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE, t: float | None = None) -> None:
    """Raise :class:`SingularAttitudeError` if any attitude in the batch is within tolerance of gimbal lock.

    Parameters
    ----------
    eta, sequence
        As for :func:`det_W`, which is checked.
    t : float, optional
        Simulated time [s] reported in the error (``None``: not known).

    Raises
    ------
    SingularAttitudeError
        If ``|det W(eta)| < SINGULAR_TOL`` for any member.
    """
    d = np.abs(det_W(eta, sequence))
    if np.any(d < SINGULAR_TOL):
        idx = np.unravel_index(np.argmin(d), d.shape) if d.ndim else ()
        raise SingularAttitudeError(check_sequence(sequence), float(np.asarray(eta)[idx + (1,)]), t)


def W_inv(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """W(eta)^-1 (eq. 10): Euler-angle rates from body angular velocity, eta_dot = W^-1 omega.

    Parameters
    ----------
    eta, sequence
        As for :func:`W`, whose inverse this is.

    Returns
    -------
    ndarray, shape (..., 3, 3)

    Raises
    ------
    SingularAttitudeError
        At gimbal lock (see :func:`check_regular`).
    """
    check_regular(eta, sequence)
    return np.linalg.inv(W(eta, sequence))


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi).

    Parameters
    ----------
    a : array_like
        Angles [rad].

    Returns
    -------
    ndarray
        ``a`` shifted by multiples of 2 pi into [-pi, pi).
    """
    return (np.asarray(a, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def euler_from_rotation(R: np.ndarray, sequence: str = DEFAULT_SEQUENCE, near: np.ndarray | None = None) -> np.ndarray:
    """Euler angles eta of rotation matrices R for ``sequence`` (inverse of :func:`rotation`).

    Closed form: for a Tait-Bryan sequence ``R = R_i(a) R_j(b) R_k(c)`` with
    parity eps, ``b = asin(eps R_ik)``, ``a = atan2(-eps R_jk, R_kk)``,
    ``c = atan2(-eps R_ij, R_ii)``; for a proper Euler sequence
    ``R = R_i(a) R_j(b) R_i(c)`` (k the third axis), ``b = acos(R_ii)``,
    ``a = atan2(R_ji, -eps R_ki)``, ``c = atan2(R_ij, eps R_ik)``.  The middle
    angle is in [-pi/2, pi/2] (Tait-Bryan) or [0, pi] (proper Euler).  The first
    and last angles are returned within pi of ``near`` (if given), so that a
    desired attitude is not wrapped away from the current one.

    Parameters
    ----------
    R : ndarray, shape (..., 3, 3)
        Rotation matrices, body -> inertial.
    sequence : str, default "ZYX"
        Euler sequence, one of ``SEQUENCES``.
    near : ndarray, shape (..., 3), optional
        Angles [rad] the first and last returned angles are kept within pi of.

    Returns
    -------
    ndarray, shape (..., 3)
        eta [rad].
    """
    Rf, lead = _flat(R, (3, 3), "R")
    eta = _euler_b(Rf, axes(sequence)).reshape(lead + (3,))
    if near is not None:
        near = np.broadcast_to(np.asarray(near, dtype=float), eta.shape)
        eta[..., 0] = near[..., 0] + wrap_angle(eta[..., 0] - near[..., 0])
        eta[..., 2] = near[..., 2] + wrap_angle(eta[..., 2] - near[..., 2])
    return eta
