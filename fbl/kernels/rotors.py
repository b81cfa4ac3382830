"""The analytic plant with rotor dynamics, one vehicle at a time: its right-hand side and its fixed-step advance.

The physics is described in :mod:`plants.rotors` (plant kind ``analytic-rotors``): the N-E airframe state
``[p, v_body, eta, omega]`` and the rotors' spin speeds relative to the airframe, each spun by a torque-limited
speed servo whose reaction acts on the airframe.  :class:`plants.rotors.RotorPlant` steps a batch with
:func:`_advance_rotor_k` and the fused closed loop (:mod:`fbl.kernels.loop`) calls the same kernel between its
ticks, so the two give the same numbers bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.kernels.algebra import _add3, _at3, _cross_k, _mv3, _solve3_k, _sub3
from fbl.kernels.dynamics import _wrench_k
from fbl.kernels.euler import _RW_k, _solve_W_k
from fbl.kernels.integrate import _A_ALL, _B_ALL, _S_ALL
from fbl.kernels.jit import compiled_only
from fbl.kernels.layout import X_ETA0, X_OMEGA0, X_P0, X_ROTOR0, X_V0


@njit(cache=True, error_model="numpy", inline="always")
def _rhs_rotor_k(x: np.ndarray, w_cmd: np.ndarray, ideal: bool, mass: float, g: float, J, Ja, A: np.ndarray,
                 j_r: float, dirs: np.ndarray, tau_r: float, u_max: float, ax, w_sim: np.ndarray,
                 k: np.ndarray, st: int) -> None:
    """dx/dt of one member (see the module docstring) written into row ``st`` of k (stages, 13 + n);
    ``k[st, X_ROTOR0 + n]`` is set to 1 where a servo torque is limited to ``u_max``.  ``w_sim`` (n,) is scratch
    space for the simulated rotor speeds (a lagged motor's thrust and drag follow them).

    Inlined (numba's ``inline="always"``) into the stage loop of :func:`_advance_rotor_k`: as a call, numba
    reference-counts the seven arrays it is handed at every stage; the fused loop of this plant ran at 0.39-0.46 of
    the N-E loop's speed as a call (issue 30; docs/bench.md).  It writes the stage's row of k by index, not through
    the view ``k[st]``, whose reference count numba would also take and give back at every stage."""
    n = dirs.shape[0]
    eta = _at3(x, X_ETA0)
    v = _at3(x, X_V0)
    omega = _at3(x, X_OMEGA0)
    R, Wm = _RW_k(eta, ax)
    if ideal:
        T, M = _wrench_k(w_cmd, A)  # eq. 3: [T, M] = A w^2 of the commanded speeds
    else:
        for i in range(n):
            w_sim[i] = dirs[i] * x[X_ROTOR0 + i]
        T, M = _wrench_k(w_sim, A)  # of the simulated speeds w_i = d_i s_i
    hs = 0.0
    for i in range(n):
        hs += x[X_ROTOR0 + i]
    H = _add3(_mv3(J, omega), (0.0, 0.0, j_r * hs))
    torque = _sub3(M, _cross_k(omega, H))
    if j_r > 0.0:
        kv = j_r / tau_r
        Q = 0.0
        for i in range(n):
            u = kv * (dirs[i] * w_cmd[i] - x[X_ROTOR0 + i])
            if u_max > 0.0 and abs(u) > u_max:
                u = u_max if u > 0.0 else -u_max
                k[st, X_ROTOR0 + n] = 1.0  # saturation flag (not a state)
            k[st, X_ROTOR0 + i] = u / j_r
            Q += u
        omega_dot = _solve3_k(Ja, (torque[0], torque[1], torque[2] - Q))
        for i in range(n):
            k[st, X_ROTOR0 + i] -= omega_dot[2]
    else:
        omega_dot = _solve3_k(J, torque)
        for i in range(n):
            k[st, X_ROTOR0 + i] = (dirs[i] * w_cmd[i] - x[X_ROTOR0 + i]) / tau_r
    p_dot = _mv3(R, v)
    ov = _cross_k(omega, v)
    eta_dot = _solve_W_k(Wm, omega, ax)
    k[st, X_P0], k[st, X_P0 + 1], k[st, X_P0 + 2] = p_dot
    k[st, X_V0] = -ov[0] - g * R[2][0]
    k[st, X_V0 + 1] = -ov[1] - g * R[2][1]
    k[st, X_V0 + 2] = (-ov[2] - g * R[2][2]) + T / mass
    k[st, X_ETA0], k[st, X_ETA0 + 1], k[st, X_ETA0 + 2] = eta_dot
    k[st, X_OMEGA0], k[st, X_OMEGA0 + 1], k[st, X_OMEGA0 + 2] = omega_dot


@compiled_only(cache=True, error_model="numpy")
def _advance_rotor_k(method: int, xb: np.ndarray, w: np.ndarray, h: float, nsub: int, ideal: bool, mass: float,
                     g: float, Jt, Jat, A: np.ndarray, j_r: float, dirs: np.ndarray, tau_r: float, u_max: float,
                     axt, k: np.ndarray, xs: np.ndarray, w_sim: np.ndarray) -> bool:
    """``nsub`` explicit Runge-Kutta steps of size h (method ``method``: the tableau of
    :data:`fbl.kernels.integrate.TABLEAUS`, its ``STAGES`` stages, zero coefficients skipped, as
    :func:`fbl.kernels.integrate._rk_t` takes them) of one member xb (12 + n,), in place, rotor commands w held;
    returns whether a servo torque hit ``u_max`` at some stage.  ``Jt``, ``Jat`` are J and the airframe's J_a as
    row tuples; ``k`` (4, 13 + n), ``xs`` (12 + n,), ``w_sim`` (n,) scratch.

    Its own stage loop, not :func:`fbl.kernels.integrate._rk_t`'s: it integrates another state inside the tick
    (the airframe and the n rotor speeds, 12 + n entries, in place in arrays, where ``_rk_t`` carries a 12-tuple),
    each stage also reports whether the servo saturated (the extra column of ``k``), and its update is
    ``x + h sum_i b_i k_i`` (``_rk_t``: ``x + sum_i (h b_i) k_i``), a different rounding: sharing one loop would
    change this plant's results in the last bits."""
    a_rows, b = _A_ALL[method], _B_ALL[method]
    s = _S_ALL[method]
    m = xb.shape[0]
    saturated = False
    for _ in range(nsub):
        for st in range(s):
            for j in range(m):
                acc = xb[j]
                for r in range(st):
                    if a_rows[st][r] != 0.0:
                        acc += h * a_rows[st][r] * k[r, j]
                xs[j] = acc
            k[st, m] = 0.0
            _rhs_rotor_k(xs, w, ideal, mass, g, Jt, Jat, A, j_r, dirs, tau_r, u_max, axt, w_sim, k, st)
            if k[st, m] != 0.0:
                saturated = True
        for j in range(m):
            acc = 0.0
            for st in range(s):
                acc += b[st] * k[st, j]
            xb[j] += h * acc
    return saturated
