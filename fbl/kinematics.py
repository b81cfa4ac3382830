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
the paper's derivation (I_31, A_2, B_3 for ZYX).  det W = 0 at the sequence's
gimbal lock: middle angle +-pi/2 for Tait-Bryan sequences, 0 or pi for proper
Euler sequences.

All functions are batch-first: ``eta`` has shape (B, 3) (or (3,), treated as B = 1
and returned without the batch axis only where documented).
"""

from __future__ import annotations

import numpy as np

from fbl.errors import ParameterError, SingularAttitudeError

__all__ = [
    "SEQUENCES",
    "TAIT_BRYAN",
    "PROPER_EULER",
    "DEFAULT_SEQUENCE",
    "check_sequence",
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


def _axes(sequence: str) -> tuple[int, int, int]:
    seq = check_sequence(sequence)
    return _AXIS[seq[0]], _AXIS[seq[1]], _AXIS[seq[2]]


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


def _as_batch(eta: np.ndarray) -> np.ndarray:
    eta = np.asarray(eta, dtype=float)
    if eta.shape[-1] != 3:
        raise ParameterError("eta", eta.shape, "an array whose last axis has length 3")
    return eta


def rotation(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """R(eta), body -> inertial, shape (..., 3, 3)."""
    a0, a1, a2 = _axes(sequence)
    eta = _as_batch(eta)
    return elementary(a0, eta[..., 2]) @ elementary(a1, eta[..., 1]) @ elementary(a2, eta[..., 0])


def _columns(eta: np.ndarray, sequence: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int, int]]:
    """The three columns of W (eq. 8) and the axes."""
    a0, a1, a2 = _axes(sequence)
    eta = _as_batch(eta)
    shape = eta.shape[:-1] + (3,)
    c0 = np.zeros(shape)
    c0[..., a2] = 1.0
    R2T = np.swapaxes(elementary(a2, eta[..., 0]), -1, -2)
    R1T = np.swapaxes(elementary(a1, eta[..., 1]), -1, -2)
    c1 = R2T[..., :, a1]
    c2 = np.einsum("...ij,...j->...i", R2T, R1T[..., :, a0])
    return c0, c1, c2, (a0, a1, a2)


def W(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """W(eta) with omega = W eta_dot (eqs. 8-9), shape (..., 3, 3)."""
    c0, c1, c2, _ = _columns(eta, sequence)
    return np.stack([c0, c1, c2], axis=-1)


def dW_deta(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """Partial derivatives dW/d eta_k, shape (..., 3, 3, 3) indexed ``[..., k, i, j]``.

    From d(R_a^T)/d alpha = -S(e_a) R_a^T: column 1 depends on eta[0] only,
    dc1/deta0 = -e_{s2} x c1; column 2 gives dc2/deta0 = -e_{s2} x c2 and
    dc2/deta1 = -c1 x c2.
    """
    c0, c1, c2, _ = _columns(eta, sequence)
    out = np.zeros(c0.shape[:-1] + (3, 3, 3))
    out[..., 0, :, 1] = -np.cross(c0, c1)
    out[..., 0, :, 2] = -np.cross(c0, c2)
    out[..., 1, :, 2] = -np.cross(c1, c2)
    return out


def W_dot(eta: np.ndarray, eta_dot: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """dW/dt = sum_k (dW/d eta_k) eta_dot_k, shape (..., 3, 3)."""
    return np.einsum("...kij,...k->...ij", dW_deta(eta, sequence), np.asarray(eta_dot, dtype=float))


def det_W(eta: np.ndarray, sequence: str = DEFAULT_SEQUENCE) -> np.ndarray:
    """det W(eta) = e_{s2} . (c1 x c2), shape (...,): +-cos(theta) for Tait-Bryan, +-sin(theta) for proper Euler."""
    c0, c1, c2, _ = _columns(eta, sequence)
    return np.einsum("...i,...i->...", c0, np.cross(c1, c2))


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
    """Euler angles eta (..., 3) of rotation matrices R (..., 3, 3) for ``sequence``.

    The first and last angles are returned within pi of ``near`` (if given), so
    that a desired attitude is not wrapped away from the current one.
    """
    from scipy.spatial.transform import Rotation

    seq = check_sequence(sequence)
    R = np.asarray(R, dtype=float)
    flat = R.reshape(-1, 3, 3)
    eta = Rotation.from_matrix(flat).as_euler(seq)[:, ::-1].reshape(R.shape[:-2] + (3,))
    if near is not None:
        near = np.broadcast_to(np.asarray(near, dtype=float), eta.shape)
        eta = eta.copy()
        for k in (0, 2):
            eta[..., k] = near[..., k] + wrap_angle(eta[..., k] - near[..., k])
    return eta
