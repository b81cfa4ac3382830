"""Right-hand sides of the three multirotor models (N-E eqs. 2-3, E-L eq. 12, c-E-L eq. 32), one vehicle.

The models are described in :mod:`fbl.dynamics.models` (the public batch wrappers).
Model codes: 0 N-E (state ``x = [p, v_body, eta, omega]``, :data:`fbl.kernels.layout.X_ETA` ...),
1 literature E-L, 2 corrected E-L (state ``q = [p, p_dot, eta, eta_dot]``).  They never raise on a
singular attitude (a batched run must not die because one member did).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.kernels.algebra import (
    _add3,
    _at3,
    _cross_k,
    _dot3,
    _join12,
    _load12,
    _m3,
    _mm3,
    _mt3,
    _mtv3,
    _mv3,
    _scale3,
    _solve3_k,
    _store12,
    _sub3,
)
from fbl.kernels.euler import _dW_k, _RW_k, _solve_W_k, _W0T_k, _W_dot_cols_k
from fbl.kernels.handover import ModelId
from fbl.kernels.jit import compiled_only
from fbl.kernels.layout import Q_ETA0, Q_ETA_DOT0, Q_P0, Q_P_DOT0, X_ETA0, X_OMEGA0, X_P0, X_V0


@compiled_only(cache=True, error_model="numpy")
def _coriolis_k(Wm, eta_dot, J):
    """C eta_dot from the Lagrangian, for W = Wm (eq. 14 with dJ_R/dt); all arguments 3-tuples / row tuples.

    ``dJ_R/dt eta_dot = W_dot^T J omega + W^T J W_dot eta_dot`` and
    ``1/2 d(eta_dot^T J_R eta_dot)/d eta_k = (J omega) . (dW/d eta_k eta_dot)``.
    """
    dW = _dW_k(Wm)
    Wd = _W_dot_cols_k(dW, eta_dot)
    omega = _mv3(Wm, eta_dot)
    Jw = _mv3(J, omega)
    jr_dot = _add3(_mtv3(Wd, Jw), _mtv3(Wm, _mv3(J, _mv3(Wd, eta_dot))))
    # dW/d eta_0 eta_dot = eta_dot1 (-c0 x c1) + eta_dot2 (-c0 x c2); dW/d eta_1 eta_dot = eta_dot2 (-c1 x c2)
    d01, d02, d12 = dW
    d0 = _add3(_scale3(eta_dot[1], d01), _scale3(eta_dot[2], d02))
    d1 = _scale3(eta_dot[2], d12)
    return (jr_dot[0] - _dot3(Jw, d0), jr_dot[1] - _dot3(Jw, d1), jr_dot[2])


@njit(cache=True, error_model="numpy", inline="always")
def _wrench_k(w: np.ndarray, A: np.ndarray):
    """(T, (M1, M2, M3)) = A w^2 for rotor speeds w (n,) and allocation A (4, n)."""
    t0 = t1 = t2 = t3 = 0.0
    for i in range(w.shape[0]):
        w2 = w[i] * w[i]
        t0 += A[0, i] * w2
        t1 += A[1, i] * w2
        t2 += A[2, i] * w2
        t3 += A[3, i] * w2
    return t0, (t1, t2, t3)


@njit(cache=True, error_model="numpy", inline="always")
def _rotor_momentum_k(j_r: float, dirs: np.ndarray, w: np.ndarray):
    """h_r = J_r sum_i d_i w_i e3, the rotors' angular momentum relative to the airframe (body frame)."""
    acc = 0.0
    for i in range(w.shape[0]):
        acc += dirs[i] * w[i]
    return (0.0, 0.0, j_r * acc)


@compiled_only(cache=True, error_model="numpy")
def _rhs_ne_t(x, R, Wm, T: float, M, h_r, mass: float, g: float, J, ax, corrected: bool):
    """dx/dt (12-tuple) of the N-E model (eqs. 2-3, state [p, v_body, eta, omega]); see :func:`_rhs_rw_t`.

    ``p_dot = R v``, ``m v_dot = -m omega x v - m g R^T e3 + T e3``,
    ``eta_dot = W^-1 omega`` (eq. 10), ``J omega_dot = M - omega x h_r - omega x J omega``.
    ``corrected`` is unused (the signature is that of :func:`_rhs_el_t`).
    """
    v = _at3(x, X_V0)
    omega = _at3(x, X_OMEGA0)
    p_dot = _mv3(R, v)
    ov = _cross_k(omega, v)
    eta_dot = _solve_W_k(Wm, omega, ax)
    torque = _sub3(_sub3(M, _cross_k(omega, h_r)), _cross_k(omega, _mv3(J, omega)))
    omega_dot = _solve3_k(J, torque)
    v_dot = (-ov[0] - g * R[2][0], -ov[1] - g * R[2][1], (-ov[2] - g * R[2][2]) + T / mass)
    return _join12(p_dot, v_dot, eta_dot, omega_dot)


@compiled_only(cache=True, error_model="numpy")
def _rhs_el_t(x, R, Wm, T: float, M, h_r, mass: float, g: float, J, ax, corrected: bool):
    """dx/dt (12-tuple) of the E-L models (state [p, p_dot, eta, eta_dot]); see :func:`_rhs_rw_t`.

    ``m p_ddot = T R e3 - m g e3`` (eq. 5) and ``J_R eta_ddot + C eta_dot = tau`` with
    ``tau = W(0)^T (M - omega x h_r)`` (literature, eq. 12: the body torque in body-axis order, the identity
    map for ZYX, :func:`fbl.kernels.euler._W0T_k`) or ``W^T (M - omega x h_r)`` (corrected, eq. 32).
    """
    eta_dot = _at3(x, Q_ETA_DOT0)
    omega = _mv3(Wm, eta_dot)
    tau = _sub3(M, _cross_k(omega, h_r))
    if corrected:
        tau = _mtv3(Wm, tau)
    else:
        tau = _W0T_k(tau, ax)
    J_R = _mm3(_mm3(_mt3(Wm), J), Wm)
    eta_ddot = _solve3_k(J_R, _sub3(tau, _coriolis_k(Wm, eta_dot, J)))
    ta = T / mass
    return _join12(_at3(x, Q_P_DOT0), (ta * R[0][2], ta * R[1][2], ta * R[2][2] - g), eta_dot, eta_ddot)


@njit(cache=True, error_model="numpy", inline="always")
def _rhs_rw_t(model: int, x, R, Wm, T: float, M, h_r, mass: float, g: float, J, ax):
    """dx/dt (12-tuple) of one vehicle for model 0 (N-E, eqs. 2-3), 1 (E-L, eq. 12) or 2 (c-E-L, eq. 32).

    ``x`` the model state (12 entries), ``R, Wm`` = R(eta), W(eta) of its attitude
    eta = x[X_ETA], ``T, M`` the thrust and body torque of the rotors (eq. 3),
    ``h_r`` their angular momentum, ``J`` the inertia (row tuples), ``ax`` the
    sequence's axes.  Tuples in, a tuple out: no allocation.
    """
    if model == ModelId.NE:
        return _rhs_ne_t(x, R, Wm, T, M, h_r, mass, g, J, ax, False)
    return _rhs_el_t(x, R, Wm, T, M, h_r, mass, g, J, ax, model == ModelId.CEL)


@compiled_only(cache=True, error_model="numpy")
def _rhs_t(model: int, x, T: float, M, h_r, mass: float, g: float, J, ax):
    """:func:`_rhs_rw_t` with R and W evaluated from x's attitude and the sequence's axes ``ax``."""
    R, Wm = _RW_k(_at3(x, X_ETA0), ax)
    return _rhs_rw_t(model, x, R, Wm, T, M, h_r, mass, g, J, ax)


@compiled_only(cache=True, error_model="numpy")
def _rhs_into_k(model: int, x, w: np.ndarray, mass: float, g: float, J: np.ndarray, A: np.ndarray, j_r: float,
                dirs: np.ndarray, ax, dx: np.ndarray) -> None:
    """:func:`_rhs_t` for rotor speeds w (n,), written into dx (12,)."""
    T, M = _wrench_k(w, A)
    _store12(dx, _rhs_t(model, x, T, M, _rotor_momentum_k(j_r, dirs, w), mass, g, _m3(J), ax))


@compiled_only(cache=True, error_model="numpy")
def _rhs_k(model: int, x: np.ndarray, w: np.ndarray, mass: float, g: float, J: np.ndarray,
           A: np.ndarray, j_r: float, dirs: np.ndarray, ax: np.ndarray) -> np.ndarray:
    """dx/dt of one vehicle for model 0 (N-E), 1 (E-L) or 2 (c-E-L) as a new (12,) array (see :func:`_rhs_t`)."""
    dx = np.empty(12)
    _rhs_into_k(model, x, w, mass, g, J, A, j_r, dirs, ax, dx)
    return dx


@compiled_only(cache=True, error_model="numpy")
def _to_generalized_rw_t(model: int, x, R, Wm, ax):
    """q = [p, p_dot, eta, eta_dot] (12-tuple) of the model state x, given R and W of its attitude."""
    if model != ModelId.NE:
        return _load12(x)
    p_dot = _mv3(R, _at3(x, X_V0))
    eta_dot = _solve_W_k(Wm, _at3(x, X_OMEGA0), ax)
    return _join12(_at3(x, X_P0), p_dot, _at3(x, X_ETA0), eta_dot)


@compiled_only(cache=True, error_model="numpy")
def _to_generalized_t(model: int, x, ax):
    """q = [p, p_dot, eta, eta_dot] (12-tuple) of the model state x (eqs. 9-10: p_dot = R v, eta_dot = W^-1 omega)."""
    if model != ModelId.NE:
        return _load12(x)
    R, Wm = _RW_k(_at3(x, X_ETA0), ax)
    return _to_generalized_rw_t(model, x, R, Wm, ax)


@compiled_only(cache=True, error_model="numpy")
def _from_generalized_t(model: int, q, ax):
    """The model state x (12-tuple) of q = [p, p_dot, eta, eta_dot]."""
    if model != ModelId.NE:
        return _load12(q)
    eta = _at3(q, Q_ETA0)
    R, Wm = _RW_k(eta, ax)
    v = _mtv3(R, _at3(q, Q_P_DOT0))
    omega = _mv3(Wm, _at3(q, Q_ETA_DOT0))
    return _join12(_at3(q, Q_P0), v, eta, omega)


@njit(cache=True, error_model="numpy")
def _convert_b(model: int, x: np.ndarray, ax: np.ndarray, to_generalized: bool) -> np.ndarray:
    out = np.empty_like(x)
    axt = (ax[0], ax[1], ax[2])  # the axes as the fused loops hand them on: one compiled signature of the callees
    for b in range(x.shape[0]):
        if to_generalized:
            _store12(out[b], _to_generalized_t(model, x[b], axt))
        else:
            _store12(out[b], _from_generalized_t(model, x[b], axt))
    return out
