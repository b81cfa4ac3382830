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
(``_*_k`` functions, reused by the models, the controller and the fused
simulation loops); the public functions are batch-first wrappers: ``eta`` has
shape (..., 3) and results keep the leading axes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.errors import ParameterError, SingularAttitudeError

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
    """Validate an Euler sequence name (case-insensitive); return it upper-case."""
    seq = sequence.upper() if isinstance(sequence, str) else sequence
    if seq not in SEQUENCES:
        raise ParameterError("sequence", sequence, "one of " + ", ".join(SEQUENCES))
    return seq


def axes(sequence: str) -> np.ndarray:
    """The sequence's axis indices [s0, s1, s2] (0, 1, 2 for x, y, z) as an int64 array."""
    seq = check_sequence(sequence)
    return np.array([_AXIS[c] for c in seq], dtype=np.int64)


# ----------------------------------------------------------------- kernels
@njit(cache=True, error_model="numpy", inline="always")
def _cross_k(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@njit(cache=True, error_model="numpy")
def _elementary_k(axis: int, angle: float) -> np.ndarray:
    """R_axis(angle), 3 x 3."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[axis, axis] = 1.0
    R[i, i] = c
    R[i, j] = -s
    R[j, i] = s
    R[j, j] = c
    return R


@njit(cache=True, error_model="numpy")
def _rotation_k(eta: np.ndarray, ax: np.ndarray) -> np.ndarray:
    """R(eta) = R_{s0}(eta2) R_{s1}(eta1) R_{s2}(eta0)."""
    return _elementary_k(ax[0], eta[2]) @ (_elementary_k(ax[1], eta[1]) @ _elementary_k(ax[2], eta[0]))


@njit(cache=True, error_model="numpy")
def _W_k(eta: np.ndarray, ax: np.ndarray) -> np.ndarray:
    """W(eta) of eq. 8: columns e_{s2}, R_{s2}^T e_{s1}, R_{s2}^T R_{s1}^T e_{s0}."""
    R2 = _elementary_k(ax[2], eta[0])
    R1 = _elementary_k(ax[1], eta[1])
    Wm = np.zeros((3, 3))
    Wm[ax[2], 0] = 1.0
    for r in range(3):
        Wm[r, 1] = R2[ax[1], r]
    for r in range(3):
        acc = 0.0
        for m in range(3):
            acc += R2[m, r] * R1[ax[0], m]
        Wm[r, 2] = acc
    return Wm


@njit(cache=True, error_model="numpy")
def _dW_k(Wm: np.ndarray) -> np.ndarray:
    """dW/d eta_k [k, i, j] from the columns c0, c1, c2 of W.

    From d(R_a^T)/d alpha = -S(e_a) R_a^T: dc1/deta0 = -c0 x c1,
    dc2/deta0 = -c0 x c2, dc2/deta1 = -c1 x c2; all others vanish.
    """
    c0, c1, c2 = Wm[:, 0].copy(), Wm[:, 1].copy(), Wm[:, 2].copy()
    out = np.zeros((3, 3, 3))
    out[0, :, 1] = -_cross_k(c0, c1)
    out[0, :, 2] = -_cross_k(c0, c2)
    out[1, :, 2] = -_cross_k(c1, c2)
    return out


@njit(cache=True, error_model="numpy")
def _W_dot_k(Wm: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """dW/dt = sum_k dW/d eta_k eta_dot_k."""
    dW = _dW_k(Wm)
    return dW[0] * eta_dot[0] + dW[1] * eta_dot[1] + dW[2] * eta_dot[2]


@njit(cache=True, error_model="numpy")
def _det3_k(A: np.ndarray) -> float:
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
            - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@njit(cache=True, error_model="numpy")
def _solve3_k(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A^-1 b for a 3 x 3 A by Cramer's rule (no pivoting needed at this size; inf/nan if singular)."""
    d = _det3_k(A)
    x = np.empty(3)
    for c in range(3):
        M = A.copy()
        M[:, c] = b
        x[c] = _det3_k(M) / d
    return x



@njit(cache=True, error_model="numpy")
def _wrap_k(a: float) -> float:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True, error_model="numpy")
def _euler_k(R: np.ndarray, ax: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_rotation_k` (see :func:`euler_from_rotation`)."""
    i, j, k = ax[0], ax[1], ax[2]
    cyc = (i, j, k) == (0, 1, 2) or (i, j, k) == (1, 2, 0) or (i, j, k) == (2, 0, 1)
    if i != k:
        eps = 1.0 if cyc else -1.0
        b = np.arcsin(min(1.0, max(-1.0, eps * R[i, k])))
        a = np.arctan2(-eps * R[j, k], R[k, k])
        c = np.arctan2(-eps * R[i, j], R[i, i])
    else:
        k = 3 - i - j
        eps = 1.0 if ((i, j, k) == (0, 1, 2) or (i, j, k) == (1, 2, 0) or (i, j, k) == (2, 0, 1)) else -1.0
        b = np.arccos(min(1.0, max(-1.0, R[i, i])))
        a = np.arctan2(R[j, i], -eps * R[k, i])
        c = np.arctan2(R[i, j], eps * R[i, k])
    out = np.empty(3)
    out[0], out[1], out[2] = c, b, a
    return out


@njit(cache=True, error_model="numpy")
def _unwrap_near_k(eta: np.ndarray, near: np.ndarray) -> np.ndarray:
    """eta with its first and last angles moved by multiples of 2 pi to within pi of ``near``."""
    out = eta.copy()
    out[0] = near[0] + _wrap_k(eta[0] - near[0])
    out[2] = near[2] + _wrap_k(eta[2] - near[2])
    return out


# ---------------------------------------------------------- batch wrappers
@njit(cache=True, error_model="numpy")
def _rotation_b(eta: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty((eta.shape[0], 3, 3))
    for b in range(eta.shape[0]):
        out[b] = _rotation_k(eta[b], ax)
    return out


@njit(cache=True, error_model="numpy")
def _W_b(eta: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty((eta.shape[0], 3, 3))
    for b in range(eta.shape[0]):
        out[b] = _W_k(eta[b], ax)
    return out


@njit(cache=True, error_model="numpy")
def _dW_b(eta: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty((eta.shape[0], 3, 3, 3))
    for b in range(eta.shape[0]):
        out[b] = _dW_k(_W_k(eta[b], ax))
    return out


@njit(cache=True, error_model="numpy")
def _det_W_b(eta: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty(eta.shape[0])
    for b in range(eta.shape[0]):
        out[b] = _det3_k(_W_k(eta[b], ax))
    return out


@njit(cache=True, error_model="numpy")
def _euler_b(R: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty((R.shape[0], 3))
    for b in range(R.shape[0]):
        out[b] = _euler_k(R[b], ax)
    return out


def _flat(a: np.ndarray, tail: tuple[int, ...], name: str) -> tuple[np.ndarray, tuple[int, ...]]:
    a = np.asarray(a, dtype=float)
    if a.shape[a.ndim - len(tail):] != tail:
        raise ParameterError(name, a.shape, f"an array whose trailing shape is {tail}")
    lead = a.shape[: a.ndim - len(tail)]
    return np.ascontiguousarray(a.reshape((-1,) + tail)), lead


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (a faster np.cross for (..., 3) arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def skew(a: np.ndarray) -> np.ndarray:
    """S(a) with S(a) b = a x b (paper eq. 1); ``a`` shape (..., 3) -> (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    S = np.zeros(a.shape + (3,))
    S[..., 0, 1], S[..., 0, 2] = -a[..., 2], a[..., 1]
    S[..., 1, 0], S[..., 1, 2] = a[..., 2], -a[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -a[..., 1], a[..., 0]
    return S


def elementary(axis: int, angle: np.ndarray) -> np.ndarray:
    """Elementary rotation R_axis(angle), shape (..., 3, 3); ``axis`` 0, 1, 2 for x, y, z."""
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(angle.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, j] = c, -s
    R[..., j, i], R[..., j, j] = s, c
    return R


def rotation(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """R(eta), body -> inertial, shape (..., 3, 3)."""
    e, lead = _flat(eta, (3,), "eta")
    return _rotation_b(e, axes(sequence)).reshape(lead + (3, 3))


def W(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """W(eta) with omega = W eta_dot (eqs. 8-9), shape (..., 3, 3)."""
    e, lead = _flat(eta, (3,), "eta")
    return _W_b(e, axes(sequence)).reshape(lead + (3, 3))


def dW_deta(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """Partial derivatives dW/d eta_k, shape (..., 3, 3, 3) indexed ``[..., k, i, j]``.

    Column 1 depends on eta[0] only, dc1/deta0 = -e_{s2} x c1; column 2 gives
    dc2/deta0 = -e_{s2} x c2 and dc2/deta1 = -c1 x c2 (from d(R_a^T)/d alpha = -S(e_a) R_a^T).
    """
    e, lead = _flat(eta, (3,), "eta")
    return _dW_b(e, axes(sequence)).reshape(lead + (3, 3, 3))


def W_dot(eta: np.ndarray, eta_dot: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """dW/dt = sum_k (dW/d eta_k) eta_dot_k, shape (..., 3, 3)."""
    return np.einsum("...kij,...k->...ij", dW_deta(eta, sequence), np.asarray(eta_dot, dtype=float))


def det_W(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """det W(eta), shape (...,): +-cos(eta[1]) for Tait-Bryan, +-sin(eta[1]) for proper Euler sequences."""
    e, lead = _flat(eta, (3,), "eta")
    return _det_W_b(e, axes(sequence)).reshape(lead)


def check_regular(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE, t: float | None = None) -> None:
    """Raise :class:`SingularAttitudeError` if any attitude in the batch is within tolerance of gimbal lock."""
    d = np.abs(det_W(eta, sequence))
    if np.any(d < SINGULAR_TOL):
        idx = np.unravel_index(np.argmin(d), d.shape) if d.ndim else ()
        raise SingularAttitudeError(check_sequence(sequence), float(np.asarray(eta)[idx + (1,)]), t)


def W_inv(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """W(eta)^-1 (eq. 10), shape (..., 3, 3); raises :class:`SingularAttitudeError` at gimbal lock."""
    check_regular(eta, sequence)
    return np.linalg.inv(W(eta, sequence))


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def euler_from_rotation(R: np.ndarray, sequence: str = DEFAULT_SEQUENCE, near: np.ndarray | None = None) -> np.ndarray:
    """Euler angles eta (..., 3) of rotation matrices R (..., 3, 3) for ``sequence`` (inverse of :func:`rotation`).

    Closed form: for a Tait-Bryan sequence ``R = R_i(a) R_j(b) R_k(c)`` with
    parity eps, ``b = asin(eps R_ik)``, ``a = atan2(-eps R_jk, R_kk)``,
    ``c = atan2(-eps R_ij, R_ii)``; for a proper Euler sequence
    ``R = R_i(a) R_j(b) R_i(c)`` (k the third axis), ``b = acos(R_ii)``,
    ``a = atan2(R_ji, -eps R_ki)``, ``c = atan2(R_ij, eps R_ik)``.  The middle
    angle is in [-pi/2, pi/2] (Tait-Bryan) or [0, pi] (proper Euler).  The first
    and last angles are returned within pi of ``near`` (if given), so that a
    desired attitude is not wrapped away from the current one.
    """
    Rf, lead = _flat(R, (3, 3), "R")
    eta = _euler_b(Rf, axes(sequence)).reshape(lead + (3,))
    if near is not None:
        near = np.broadcast_to(np.asarray(near, dtype=float), eta.shape)
        eta[..., 0] = near[..., 0] + wrap_angle(eta[..., 0] - near[..., 0])
        eta[..., 2] = near[..., 2] + wrap_angle(eta[..., 2] - near[..., 2])
    return eta
