"""Fixed-step explicit Runge-Kutta kernels: the Butcher tableaus and one vehicle's model integrated with them.

Each method is its Butcher tableau, written once (``TABLEAUS``, its stage count ``STAGES`` read from it).  Three
stage loops read it (each states why it is its own): the generic step :func:`fbl.dynamics.integrators.rk_step`
(any Python ``f(t, x)``), :func:`_rk_t` here, which integrates one vehicle's 12-state model inside the analytic
plant, the fused closed loop (:func:`_advance_into_k`: n steps in place, rotor speeds held; allocation-free, the
state a 12-tuple) and the open loop (:func:`_advance_staged_b`: the rotor speeds of every stage given), and
:func:`fbl.kernels.rotors._advance_rotor_k`, which integrates the airframe with its rotor speeds as states.
Method codes are :class:`fbl.kernels.handover.MethodId`, indices into ``INTEGRATORS``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.kernels.algebra import _at3, _axpy12, _load12, _m3, _store12
from fbl.kernels.dynamics import _rhs_rw_t, _rhs_t, _rotor_momentum_k, _wrench_k
from fbl.kernels.euler import _RW_k
from fbl.kernels.handover import MethodId
from fbl.kernels.jit import compiled_only
from fbl.kernels.layout import X_ETA0


def _tableau(A: list[list[float]], b: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A_ = np.zeros((4, 4))
    for i, row in enumerate(A):
        A_[i, : len(row)] = row
    b_ = np.zeros(4)
    b_[: len(b)] = b
    return A_, b_, A_.sum(axis=1)


#: name -> (A (4x4, strictly lower), b (4,), c (4,)); unused stages have zero weight.
TABLEAUS = {
    "euler": _tableau([[]], [1.0]),
    "ode3": _tableau([[], [0.5], [0.0, 0.75]], [2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0]),
    "rk4": _tableau([[], [0.5], [0.0, 0.5], [0.0, 0.0, 1.0]], [1 / 6, 1 / 3, 1 / 3, 1 / 6]),
}
#: the method names in kernel-code order (:class:`fbl.kernels.handover.MethodId`)
INTEGRATORS = tuple(m.name.lower() for m in MethodId)
assert set(INTEGRATORS) == set(TABLEAUS)
#: stages of each method: up to its last nonzero weight (the tableaus are padded to 4)
STAGES = {name: int(np.flatnonzero(TABLEAUS[name][1])[-1]) + 1 for name in INTEGRATORS}

# the tableaus as nested tuples of floats: compile-time constants inside the kernels
_A_ALL = tuple(tuple(tuple(float(a) for a in row) for row in TABLEAUS[n][0]) for n in INTEGRATORS)
_B_ALL = tuple(tuple(float(b) for b in TABLEAUS[n][1]) for n in INTEGRATORS)
_S_ALL = tuple(STAGES[n] for n in INTEGRATORS)


@njit(cache=True, error_model="numpy", inline="always")
def _stage_state_t(x, h: float, a, k0, k1, k2):
    """The state of a stage: ``x + h sum_j a_j k_j`` over the earlier stages, zero coefficients skipped."""
    xi = x
    if a[0] != 0.0:
        xi = _axpy12(xi, h * a[0], k0)
    if a[1] != 0.0:
        xi = _axpy12(xi, h * a[1], k1)
    if a[2] != 0.0:
        xi = _axpy12(xi, h * a[2], k2)
    return xi


@njit(cache=True, error_model="numpy", inline="always")
def _rk_t(method: int, model: int, x, R0, W0, wrench, h: float, mass: float, g: float, J, ax):
    """One step of integrator ``method`` (:class:`~fbl.kernels.handover.MethodId`) of model ``model``.

    ``wrench`` = the rotors' (T, M, h_r) at each of the 4 stages (thrust [N], body torque [N m], momentum
    [kg m^2/s]); a held input passes the same one four times.  ``R0, W0`` are R(eta) and W(eta) of x itself
    (the first stage's attitude, which the caller usually has already).  The stages follow the Butcher
    tableau (``TABLEAUS``) exactly as :func:`fbl.dynamics.integrators.rk_step` does (zero coefficients
    skipped); the state is a 12-tuple, so nothing is allocated.  Inlined into its callers, so that a caller
    that knows ``method`` and ``model`` gets the tableau as constants and direct calls of the right-hand side.

    Its own stage loop, not :func:`fbl.kernels.rotors._advance_rotor_k`'s: the stages are unrolled over tuples
    (numba cannot index a list of tuple-valued stages without allocating), the first stage reuses the caller's
    ``R0, W0``, and each stage takes its own input (``wrench``); the rotor kernel's arrays of 12 + n states would
    cost this per-tick path an allocation or a copy per stage.
    """
    At = _A_ALL[method]
    bt = _B_ALL[method]
    ns = _S_ALL[method]
    w0, w1, w2, w3 = wrench
    k0 = _rhs_rw_t(model, x, R0, W0, w0[0], w0[1], w0[2], mass, g, J, ax)
    k1 = k0
    k2 = k0
    k3 = k0
    if ns > 1:
        k1 = _rhs_t(model, _stage_state_t(x, h, At[1], k0, k0, k0), w1[0], w1[1], w1[2], mass, g, J, ax)
    if ns > 2:
        k2 = _rhs_t(model, _stage_state_t(x, h, At[2], k0, k1, k1), w2[0], w2[1], w2[2], mass, g, J, ax)
    if ns > 3:
        k3 = _rhs_t(model, _stage_state_t(x, h, At[3], k0, k1, k2), w3[0], w3[1], w3[2], mass, g, J, ax)
    out = _axpy12(x, h * bt[0], k0)
    if ns > 1:
        out = _axpy12(out, h * bt[1], k1)
    if ns > 2:
        out = _axpy12(out, h * bt[2], k2)
    if ns > 3:
        out = _axpy12(out, h * bt[3], k3)
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _rotor_wrench_k(w: np.ndarray, A: np.ndarray, j_r: float, dirs: np.ndarray):
    """(T, M, h_r) of rotor speeds w: thrust and body torque (eq. 3) and the rotors' angular momentum."""
    T, M = _wrench_k(w, A)
    return T, M, _rotor_momentum_k(j_r, dirs, w)


@njit(cache=True, error_model="numpy", inline="always")
def _advance_rw_into_k(method: int, model: int, x: np.ndarray, R, Wm, w: np.ndarray, h: float, n: int,
                       mass: float, g: float, J: np.ndarray, A: np.ndarray, j_r: float, dirs: np.ndarray,
                       ax) -> None:
    """``n`` steps of size h of one vehicle's model (0 N-E, 1 E-L, 2 c-E-L) with held rotor speeds w, in place
    on x (12,); ``R, Wm`` are R(eta), W(eta) of x's attitude on entry (the closed loop has them already).

    The rotor wrench (thrust, torque, momentum) depends on w only, so it is
    evaluated once for all the steps; then the state lives in registers.
    """
    wr = _rotor_wrench_k(w, A, j_r, dirs)
    Jm = _m3(J)
    s = _load12(x)
    for i in range(n):
        if i > 0:
            R, Wm = _RW_k(_at3(s, X_ETA0), ax)
        s = _rk_t(method, model, s, R, Wm, (wr, wr, wr, wr), h, mass, g, Jm, ax)
    _store12(x, s)


@njit(cache=True, error_model="numpy", inline="always")
def _advance_into_k(method: int, model: int, x: np.ndarray, w: np.ndarray, h: float, n: int, mass: float,
                    g: float, J: np.ndarray, A: np.ndarray, j_r: float, dirs: np.ndarray, ax) -> None:
    """:func:`_advance_rw_into_k`, with R and W of x's attitude evaluated here."""
    R, Wm = _RW_k(_at3(x, X_ETA0), ax)
    _advance_rw_into_k(method, model, x, R, Wm, w, h, n, mass, g, J, A, j_r, dirs, ax)


@compiled_only(cache=True, error_model="numpy")
def _model_step_k(method: int, model: int, x: np.ndarray, w: np.ndarray, h: float, mass: float, g: float,
                  J: np.ndarray, A: np.ndarray, j_r: float, dirs: np.ndarray, ax: np.ndarray) -> np.ndarray:
    """One step of integrator ``method`` for one vehicle as a new array (x is left unchanged)."""
    out = x.copy()
    _advance_into_k(method, model, out, w, h, 1, mass, g, J, A, j_r, dirs, ax)
    return out


@njit(cache=True, error_model="numpy")
def _advance_staged_b(method: int, model: int, x0: np.ndarray, U: np.ndarray, h: float, mass: float, g: float,
                      J: np.ndarray, A: np.ndarray, j_r: float, dirs: np.ndarray, ax: np.ndarray) -> np.ndarray:
    """States (C, B, 12) after each of C = U.shape[0] steps of every member of x0 (B, 12), the rotor speeds
    of stage i of step s given, U[s, i] (n,) (the open loop's input at the stage times; the same for every
    member): :func:`_rk_t` with each stage's wrench."""
    C = U.shape[0]
    B = x0.shape[0]
    ns = _S_ALL[method]
    X = np.empty((C, B, 12))
    axt = (ax[0], ax[1], ax[2])
    Jm = _m3(J)
    # the rotors' wrench (T, M, h_r) at each stage of each step, once: the input is every member's
    wrench = np.empty((C, 4, 7))
    for st in range(C):
        for i in range(ns):
            T, M, h_r = _rotor_wrench_k(U[st, i], A, j_r, dirs)
            wrench[st, i, 0] = T
            for j in range(3):
                wrench[st, i, 1 + j] = M[j]
                wrench[st, i, 4 + j] = h_r[j]
    for m in range(B):
        s = _load12(x0[m])
        for st in range(C):
            wr = wrench[st]
            w0 = (wr[0, 0], _at3(wr[0], 1), _at3(wr[0], 4))
            w1 = (wr[1, 0], _at3(wr[1], 1), _at3(wr[1], 4)) if ns > 1 else w0
            w2 = (wr[2, 0], _at3(wr[2], 1), _at3(wr[2], 4)) if ns > 2 else w0
            w3 = (wr[3, 0], _at3(wr[3], 1), _at3(wr[3], 4)) if ns > 3 else w0
            R, Wm = _RW_k(_at3(s, X_ETA0), axt)
            s = _rk_t(method, model, s, R, Wm, (w0, w1, w2, w3), h, mass, g, Jm, axt)
            _store12(X[st, m], s)
    return X
