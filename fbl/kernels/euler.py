"""Euler-angle kinematics kernels for all 12 sequences (paper eqs. 8-10), one attitude at a time.

The convention (sequence, ``eta = [phi, theta, psi]``, ``R(eta) = R_{s0}(eta[2])
R_{s1}(eta[1]) R_{s2}(eta[0])``, ``omega = W(eta) eta_dot``) is the one described in
:mod:`fbl.dynamics.kinematics`, whose public batch-first functions wrap these kernels.
A sequence is passed as its axis indices ``ax`` (:func:`fbl.dynamics.kinematics.axes`): an int64 array, or
the tuple of them the fused loops and the batch wrappers hand on (:data:`Axes`; one compiled signature).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.kernels.algebra import _add3, _col3, _cross_k, _from_cols3, _mtv3, _neg3, _scale3, _sub3
from fbl.kernels.jit import compiled_only

#: A sequence's axis indices as a kernel takes them: the (3,) int64 array of :func:`fbl.dynamics.kinematics.axes`,
#: or the tuple of its three entries
Axes = np.ndarray | tuple[int, int, int]


@compiled_only(cache=True, error_model="numpy")
def _unit_k(axis: int):
    """e_axis."""
    if axis == 0:
        return (1.0, 0.0, 0.0)
    if axis == 1:
        return (0.0, 1.0, 0.0)
    return (0.0, 0.0, 1.0)


@compiled_only(cache=True, error_model="numpy")
def _elementary_cs_k(axis: int, c: float, s: float):
    """R_axis(angle), 3 x 3, from c = cos(angle), s = sin(angle)."""
    if axis == 0:
        return ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))
    if axis == 1:
        return ((c, 0.0, s), (0.0, 1.0, 0.0), (-s, 0.0, c))
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


@compiled_only(cache=True, error_model="numpy")
def _elementary_k(axis: int, angle: float):
    """R_axis(angle), 3 x 3."""
    return _elementary_cs_k(axis, np.cos(angle), np.sin(angle))


@compiled_only(cache=True, error_model="numpy")
def _rotate_rows_k(axis: int, c: float, s: float, M):
    """R_axis(angle) M (c, s the cosine and sine of the angle), touching only the two rows the rotation mixes.

    Exactly the 3 x 3 product (the skipped terms are products with the rotation's
    zeros and ones), without its 27 multiplications.
    """
    r0, r1, r2 = M
    if axis == 0:
        return r0, _sub3(_scale3(c, r1), _scale3(s, r2)), _add3(_scale3(s, r1), _scale3(c, r2))
    if axis == 1:
        return _add3(_scale3(c, r0), _scale3(s, r2)), r1, _add3(_scale3(-s, r0), _scale3(c, r2))
    return _sub3(_scale3(c, r0), _scale3(s, r1)), _add3(_scale3(s, r0), _scale3(c, r1)), r2


@compiled_only(cache=True, error_model="numpy")
def _rotation_cs_k(c0: float, s0: float, c1: float, s1: float, c2: float, s2: float, ax):
    """R(eta) = R_{s0}(eta2) R_{s1}(eta1) R_{s2}(eta0) from the cosines and sines of eta0, eta1, eta2."""
    return _rotate_rows_k(ax[0], c2, s2, _rotate_rows_k(ax[1], c1, s1, _elementary_cs_k(ax[2], c0, s0)))


@compiled_only(cache=True, error_model="numpy")
def _W_cs_k(c0: float, s0: float, c1: float, s1: float, ax: Axes):
    """W(eta) of eq. 8 (columns e_{s2}, R_{s2}^T e_{s1}, R_{s2}^T R_{s1}^T e_{s0}) from cos/sin of eta0, eta1."""
    R2 = _elementary_cs_k(ax[2], c0, s0)
    R1 = _elementary_cs_k(ax[1], c1, s1)
    return _from_cols3(_unit_k(ax[2]), R2[ax[1]], _mtv3(R2, R1[ax[0]]))


@compiled_only(cache=True, error_model="numpy")
def _rotation_k(eta, ax: Axes):
    """R(eta) = R_{s0}(eta2) R_{s1}(eta1) R_{s2}(eta0)."""
    return _rotation_cs_k(np.cos(eta[0]), np.sin(eta[0]), np.cos(eta[1]), np.sin(eta[1]), np.cos(eta[2]),
                          np.sin(eta[2]), ax)


@compiled_only(cache=True, error_model="numpy")
def _W_k(eta, ax: Axes):
    """W(eta) of eq. 8: columns e_{s2}, R_{s2}^T e_{s1}, R_{s2}^T R_{s1}^T e_{s0}."""
    return _W_cs_k(np.cos(eta[0]), np.sin(eta[0]), np.cos(eta[1]), np.sin(eta[1]), ax)


@compiled_only(cache=True, error_model="numpy")
def _RW_k(eta, ax):
    """(R(eta), W(eta)) sharing the trigonometry."""
    c0, s0, c1, s1 = np.cos(eta[0]), np.sin(eta[0]), np.cos(eta[1]), np.sin(eta[1])
    return _rotation_cs_k(c0, s0, c1, s1, np.cos(eta[2]), np.sin(eta[2]), ax), _W_cs_k(c0, s0, c1, s1, ax)


@compiled_only(cache=True, error_model="numpy")
def _dW_k(Wm):
    """The non-zero columns of dW/d eta_k, from the columns c0, c1, c2 of W: (dc1/deta0, dc2/deta0, dc2/deta1).

    From d(R_a^T)/d alpha = -S(e_a) R_a^T: dc1/deta0 = -c0 x c1,
    dc2/deta0 = -c0 x c2, dc2/deta1 = -c1 x c2; all others vanish.
    """
    c0, c1, c2 = _col3(Wm, 0), _col3(Wm, 1), _col3(Wm, 2)
    return _neg3(_cross_k(c0, c1)), _neg3(_cross_k(c0, c2)), _neg3(_cross_k(c1, c2))


@compiled_only(cache=True, error_model="numpy")
def _W_dot_cols_k(dW, eta_dot):
    """dW/dt = sum_k dW/d eta_k eta_dot_k from the columns of :func:`_dW_k` (column 0 is constant)."""
    d01, d02, d12 = dW
    return _from_cols3((0.0, 0.0, 0.0), _scale3(eta_dot[0], d01),
                       _add3(_scale3(eta_dot[0], d02), _scale3(eta_dot[1], d12)))


@compiled_only(cache=True, error_model="numpy")
def _W_dot_k(Wm, eta_dot):
    """dW/dt = sum_k dW/d eta_k eta_dot_k."""
    return _W_dot_cols_k(_dW_k(Wm), eta_dot)


@compiled_only(cache=True, error_model="numpy")
def _W_minor_k(Wm, ax):
    """(k, r, s, D) of W = W(eta) for :func:`_solve_W_k` / :func:`_solve_WT_k`: k = ax[2] the row of
    column 0's unit entry, r < s the other two rows, D = W[r][1] W[s][2] - W[s][1] W[r][2] (det W = (-1)^k D)."""
    k = ax[2]
    r = 1 if k == 0 else 0
    s = 1 if k == 2 else 2
    return k, r, s, Wm[r][1] * Wm[s][2] - Wm[s][1] * Wm[r][2]


@njit(cache=True, error_model="numpy")
def _solve_W_k(Wm, b, ax):
    """W^-1 b for W = W(eta) of :func:`_W_cs_k` (any sequence ``ax``), using its structure.

    Column 0 of W is e_k (k = ax[2]) and column 1 has a zero in row k (a row of
    R_k), so W x = b splits into the 2 x 2 system of the other two rows r < s
    for (x1, x2) and then ``x0 = b_k - W[k][2] x2``: 8 multiplications and 2
    divisions instead of Cramer's rule on 3 x 3 (:func:`_W_minor_k`); inf/nan
    where W is singular.
    """
    k, r, s, D = _W_minor_k(Wm, ax)
    x1 = (b[r] * Wm[s][2] - b[s] * Wm[r][2]) / D
    x2 = (Wm[r][1] * b[s] - Wm[s][1] * b[r]) / D
    return (b[k] - Wm[k][2] * x2, x1, x2)


@njit(cache=True, error_model="numpy")
def _solve_WT_k(Wm, b, ax):
    """W^-T b for W = W(eta) of :func:`_W_cs_k`, using its structure as :func:`_solve_W_k` does.

    Row 0 of W^T is e_k^T, so y_k = b_0; rows 1 and 2 then leave a 2 x 2
    system in (y_r, y_s) (row 1 of W^T has no y_k term).
    """
    k, r, s, D = _W_minor_k(Wm, ax)
    yk = b[0]
    c = b[2] - Wm[k][2] * yk
    yr = (b[1] * Wm[s][2] - c * Wm[s][1]) / D
    ys = (Wm[r][1] * c - Wm[r][2] * b[1]) / D
    if k == 0:
        return (yk, yr, ys)
    if k == 1:
        return (yr, yk, ys)
    return (yr, ys, yk)


@compiled_only(cache=True, error_model="numpy")
def _pick3_k(a, i: int) -> float:
    """a[i] of a 3-vector (tuple or array) for a run-time index i in {0, 1, 2}."""
    if i == 0:
        return a[0]
    if i == 1:
        return a[1]
    return a[2]


@compiled_only(cache=True, error_model="numpy")
def _W0T_k(M, ax):
    """W(0)^T M: the body torque M in eta's order, the generalized force of the literature E-L model (eq. 12).

    W(0) = [e_{s2}, e_{s1}, e_{s0}] (eq. 8 at eta = 0) is, for a Tait-Bryan sequence, the permutation that takes
    eta's order (rotation order, eta[0] the innermost) to body-axis order; authors who write eq. 12 name the
    angles by body axis (phi about x, theta about y, psi about z), so their ``M`` is the body torque component
    by component in that order.  Written in fbl's eta order their generalized force is therefore W(0)^T M:
    ``(W(0)^T M)_k = M[s_{2-k}]``.  The identity for ZYX (bit for bit: a gather, no arithmetic).  Meaningless for
    a proper Euler sequence (W(0) singular); the Python layer refuses E-L there.
    """
    return (_pick3_k(M, ax[2]), _pick3_k(M, ax[1]), _pick3_k(M, ax[0]))


@compiled_only(cache=True, error_model="numpy")
def _W0_k(y, ax):
    """W(0) y = W(0)^-T y (W(0) a permutation, :func:`_W0T_k`): eta-ordered y back to body axes,
    ``M[s_{2-k}] = y_k``.  The identity for ZYX."""
    m0 = y[0] if ax[2] == 0 else (y[1] if ax[1] == 0 else y[2])
    m1 = y[0] if ax[2] == 1 else (y[1] if ax[1] == 1 else y[2])
    m2 = y[0] if ax[2] == 2 else (y[1] if ax[1] == 2 else y[2])
    return (m0, m1, m2)


@compiled_only(cache=True, error_model="numpy")
def _wrap_k(a: float) -> float:
    """``(a + pi) % (2 pi) - pi`` with Python's float modulo, skipping the fmod call when a + pi is already in
    [0, 2 pi) (where the modulo returns its argument unchanged), so the result is bit-identical."""
    y = a + np.pi
    if not (0.0 <= y < 2.0 * np.pi):
        y = y % (2.0 * np.pi)
    return y - np.pi


@compiled_only(cache=True, error_model="numpy")
def _is_cyclic(i: int, j: int, k: int) -> bool:
    return (i == 0 and j == 1 and k == 2) or (i == 1 and j == 2 and k == 0) or (i == 2 and j == 0 and k == 1)


@compiled_only(cache=True, error_model="numpy")
def _euler_k(R, ax: Axes):
    """Inverse of :func:`_rotation_k` (see :func:`euler_from_rotation`)."""
    i, j, k = ax[0], ax[1], ax[2]
    if i != k:
        eps = 1.0 if _is_cyclic(i, j, k) else -1.0
        b = np.arcsin(min(1.0, max(-1.0, eps * R[i][k])))
        a = np.arctan2(-eps * R[j][k], R[k][k])
        c = np.arctan2(-eps * R[i][j], R[i][i])
    else:
        k = 3 - i - j
        eps = 1.0 if _is_cyclic(i, j, k) else -1.0
        b = np.arccos(min(1.0, max(-1.0, R[i][i])))
        if R[j][i] * R[j][i] + R[k][i] * R[k][i] < 1e-16:
            # gimbal lock (sin b < 1e-8): only a +- c is defined and atan2(+-0, +-0) would pick an arbitrary
            # quadrant; take c = 0, then R = R_i(a) R_j(b) has column j = R_i(a) e_j: R[k][j] = eps sin a
            a = np.arctan2(eps * R[k][j], R[j][j])
            c = 0.0
        else:
            a = np.arctan2(R[j][i], -eps * R[k][i])
            c = np.arctan2(R[i][j], eps * R[i][k])
    return (c, b, a)


@compiled_only(cache=True, error_model="numpy")
def _unwrap_near_k(eta, near):
    """eta with its first and last angles moved by multiples of 2 pi to within pi of ``near``."""
    return (near[0] + _wrap_k(eta[0] - near[0]), eta[1], near[2] + _wrap_k(eta[2] - near[2]))
