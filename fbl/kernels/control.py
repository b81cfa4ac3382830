"""Controller kernels, one vehicle per call: compensation (eqs. 12, 32), flatness, outer loop, PID, allocation.

The control law is described in :mod:`fbl.control.controller`, the compensations in
:mod:`fbl.control.compensation` and the flatness map in :mod:`fbl.control.flatness`
(their public classes and batch wrappers).  The packed reference row is laid out as
:data:`fbl.kernels.layout.REF_SIZE` and the desired attitude as :data:`fbl.kernels.layout.DA_SIZE`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.kernels.algebra import (
    _add3,
    _at3,
    _col3,
    _cross_k,
    _div3,
    _dot3,
    _from_cols3,
    _m3,
    _mtv3,
    _mv3,
    _neg3,
    _scale3,
    _store_v3,
    _sub3,
)
from fbl.kernels.dynamics import _coriolis_k, _rotor_momentum_k
from fbl.kernels.euler import (
    Axes,
    _euler_k,
    _RW_k,
    _solve_W_k,
    _solve_WT_k,
    _unwrap_near_k,
    _W0_k,
    _W_dot_k,
    _W_k,
    _wrap_k,
)
from fbl.kernels.handover import ModelId
from fbl.kernels.jit import compiled_only
from fbl.kernels.layout import (
    DA_ETA,
    DA_ETA_DDOT,
    DA_ETA_DOT,
    DA_OMEGA,
    DA_OMEGA_DOT,
    DA_R0,
    DA_T,
    Q_ETA0,
    Q_ETA_DOT0,
    Q_P0,
    Q_P_DOT0,
    REF_A0,
    REF_J0,
    REF_P0,
    REF_PSI,
    REF_PSI_DDOT,
    REF_PSI_DOT,
    REF_S0,
    REF_V0,
)


@compiled_only(cache=True, error_model="numpy")
def _torque_k(comp: int, Wm, C_eta_dot, tau_g, J, v, ax):
    """Body torque M of compensation ``comp`` (:class:`fbl.kernels.handover.ModelId`: ``EL``, ``CEL`` or
    ``INERTIA``, the compensation "inertia") for desired eta_ddot v (one vehicle).

    ``Wm`` must be W(eta) of the sequence with axes ``ax`` (cel uses its structure,
    :func:`fbl.kernels.euler._solve_WT_k`).
    Tuples in, a 3-tuple out (``Wm``, ``J`` row tuples): el ``M = W(0)^-T (J_R v + C eta_dot) - tau_g`` (eq. 12
    in body-axis order, :func:`fbl.kernels.euler._W0_k`; the identity map for ZYX), cel
    ``M = W^-T (J_R v + C eta_dot) - tau_g`` (eq. 32), none ``M = J W v``.
    """
    JWv = _mv3(J, _mv3(Wm, v))
    if comp == ModelId.INERTIA:
        return JWv
    rhs = _add3(_mtv3(Wm, JWv), C_eta_dot)
    if comp == ModelId.CEL:
        rhs = _solve_WT_k(Wm, rhs, ax)
    else:
        rhs = _W0_k(rhs, ax)
    return _sub3(rhs, tau_g)


@compiled_only(cache=True, error_model="numpy")
def _attitude_from_thrust_k(f, psi: float):
    """|f| and R_d = [x_b, y_b, z_b] (row tuples) with z_b along f and heading psi."""
    T = np.sqrt(_dot3(f, f))
    z_b = _div3(f, T)
    x_c = (np.cos(psi), np.sin(psi), 0.0)
    y_b = _cross_k(z_b, x_c)
    ny = np.sqrt(_dot3(y_b, y_b))
    y_b = _div3(y_b, ny)
    x_b = _cross_k(y_b, z_b)
    return T, _from_cols3(x_b, y_b, z_b)


@compiled_only(cache=True, error_model="numpy")
def _desired_attitude_k(a, j, s, psi: float, psi_d: float, psi_dd: float, mass: float, g: float, ax: Axes,
                        near, use_near: bool | np.bool_):
    """(T, R, eta, eta_dot, eta_ddot, omega, omega_dot) of one vehicle, as tuples (allocation-free).

    ``a, j, s`` are the acceleration, jerk and snap to realise (3-tuples or arrays).
    """
    f = (mass * a[0], mass * a[1], mass * a[2] + mass * g)
    f_d, f_dd = _scale3(mass, j), _scale3(mass, s)
    T, R = _attitude_from_thrust_k(f, psi)
    x_b, y_b, z_b = _col3(R, 0), _col3(R, 1), _col3(R, 2)
    T_d = _dot3(z_b, f_d)
    z_d = _div3(_sub3(f_d, _scale3(T_d, z_b)), T)
    T_dd = _dot3(z_d, f_d) + _dot3(z_b, f_dd)
    z_dd = _div3(_sub3(_sub3(f_dd, _scale3(T_dd, z_b)), _scale3(2.0 * T_d, z_d)), T)
    w1, w2 = -_dot3(y_b, z_d), _dot3(x_b, z_d)
    c, sn = np.cos(psi), np.sin(psi)
    x_c = (c, sn, 0.0)
    y_c = (-sn, c, 0.0)
    D = _dot3(x_b, x_c)
    N = w1 * _dot3(z_b, x_c) + psi_d * _dot3(y_b, y_c)
    w3 = N / D
    x_bd = _sub3(_scale3(w3, y_b), _scale3(w2, z_b))
    y_bd = _add3(_scale3(-w3, x_b), _scale3(w1, z_b))
    w1d = w3 * w2 - _dot3(y_b, z_dd)
    w2d = -w3 * w1 + _dot3(x_b, z_dd)
    x_cd = _scale3(psi_d, y_c)
    y_cd = _scale3(-psi_d, x_c)
    N_d = (w1d * _dot3(z_b, x_c) + w1 * (_dot3(z_d, x_c) + _dot3(z_b, x_cd))
           + psi_dd * _dot3(y_b, y_c) + psi_d * (_dot3(y_bd, y_c) + _dot3(y_b, y_cd)))
    D_d = _dot3(x_bd, x_c) + _dot3(x_b, x_cd)
    w3d = (N_d - w3 * D_d) / D
    omega = (w1, w2, w3)
    omega_dot = (w1d, w2d, w3d)
    eta = _euler_k(R, ax)
    if use_near:
        eta = _unwrap_near_k(eta, near)
    Wm = _W_k(eta, ax)
    eta_dot = _solve_W_k(Wm, omega, ax)
    eta_ddot = _solve_W_k(Wm, _sub3(omega_dot, _mv3(_W_dot_k(Wm, eta_dot), eta_dot)), ax)
    return T, R, eta, eta_dot, eta_ddot, omega, omega_dot


@compiled_only(cache=True, error_model="numpy")
def _pack_desired_k(d, out: np.ndarray) -> None:
    """The tuple of :func:`_desired_attitude_k` in the packed layout
    [T, eta(3), eta_dot(3), eta_ddot(3), omega(3), omega_dot(3), R (9, row-major)] (25,)."""
    T, R, eta, eta_dot, eta_ddot, omega, omega_dot = d
    out[DA_T] = T
    _store_v3(out[DA_ETA], eta)
    _store_v3(out[DA_ETA_DOT], eta_dot)
    _store_v3(out[DA_ETA_DDOT], eta_ddot)
    _store_v3(out[DA_OMEGA], omega)
    _store_v3(out[DA_OMEGA_DOT], omega_dot)
    for i in range(3):
        _store_v3(out[DA_R0 + 3 * i:DA_R0 + 3 + 3 * i], R[i])


@njit(cache=True, error_model="numpy", inline="always")
def _command_rw_k(q: np.ndarray, ref: np.ndarray, kp_pos: np.ndarray, kd_pos: np.ndarray, mass: float, g: float,
                  ax: np.ndarray, R, Wm):
    """:func:`_command_k` with R(eta) and W(eta) of the measured attitude already evaluated."""
    p, p_dot = _at3(q, Q_P0), _at3(q, Q_P_DOT0)
    eta, eta_dot = _at3(q, Q_ETA0), _at3(q, Q_ETA_DOT0)
    r_p, r_v, r_a = _at3(ref, REF_P0), _at3(ref, REF_V0), _at3(ref, REF_A0)
    r_j, r_s = _at3(ref, REF_J0), _at3(ref, REF_S0)
    a_cmd = (r_a[0] + kp_pos[0] * (r_p[0] - p[0]) + kd_pos[0] * (r_v[0] - p_dot[0]),
             r_a[1] + kp_pos[1] * (r_p[1] - p[1]) + kd_pos[1] * (r_v[1] - p_dot[1]),
             r_a[2] + kp_pos[2] * (r_p[2] - p[2]) + kd_pos[2] * (r_v[2] - p_dot[2]))
    f = (mass * a_cmd[0], mass * a_cmd[1], mass * a_cmd[2] + mass * g)
    T = np.sqrt(_dot3(f, f))
    z_body = _col3(R, 2)
    ta = T / mass
    p_ddot = (ta * z_body[0], ta * z_body[1], ta * z_body[2] - g)
    a_cmd_d = (r_j[0] + kp_pos[0] * (r_v[0] - p_dot[0]) + kd_pos[0] * (r_a[0] - p_ddot[0]),
               r_j[1] + kp_pos[1] * (r_v[1] - p_dot[1]) + kd_pos[1] * (r_a[1] - p_ddot[1]),
               r_j[2] + kp_pos[2] * (r_v[2] - p_dot[2]) + kd_pos[2] * (r_a[2] - p_ddot[2]))
    T_d = mass * _dot3(_div3(f, T), a_cmd_d)
    omega = _mv3(Wm, eta_dot)
    omega_x_e3 = (omega[1], -omega[0], 0.0)
    p_dddot = _div3(_add3(_scale3(T_d, z_body), _scale3(T, _mv3(R, omega_x_e3))), mass)
    a_cmd_dd = (r_s[0] + kp_pos[0] * (r_a[0] - p_ddot[0]) + kd_pos[0] * (r_j[0] - p_dddot[0]),
                r_s[1] + kp_pos[1] * (r_a[1] - p_ddot[1]) + kd_pos[1] * (r_j[1] - p_dddot[1]),
                r_s[2] + kp_pos[2] * (r_a[2] - p_ddot[2]) + kd_pos[2] * (r_j[2] - p_dddot[2]))
    # use_near as a run-time bool, not Literal[bool]: the signature fbl.control.flatness's batch call compiles too
    return _desired_attitude_k(a_cmd, a_cmd_d, a_cmd_dd, ref[REF_PSI], ref[REF_PSI_DOT], ref[REF_PSI_DDOT], mass, g,
                               ax, eta, np.bool_(True))


@compiled_only(cache=True, error_model="numpy")
def _command_k(q: np.ndarray, ref: np.ndarray, kp_pos: np.ndarray, kd_pos: np.ndarray, mass: float, g: float,
               ax: np.ndarray):
    """Outer loop of one vehicle: the desired-attitude tuple of :func:`fbl.kernels.control._desired_attitude_k`
    (T, R_d, eta_d, eta_dot_d, eta_ddot_d, omega_d, omega_dot_d) for state q (12,) and packed reference ref (18,)."""
    R, Wm = _RW_k(_at3(q, Q_ETA0), ax)
    return _command_rw_k(q, ref, kp_pos, kd_pos, mass, g, ax, R, Wm)


@njit(cache=True, error_model="numpy", inline="always")
def _allocate_k(T: float, M, A_pinv: np.ndarray, dirs: np.ndarray, lo: float, hi: float, limit: bool, act,
                s: np.ndarray, w: np.ndarray) -> bool:
    """Rotor speeds w (n,) [rad/s] realising thrust T [N] and body torque M (3-tuple) [N m]; returns clipped.

    ``act = (mode, a_r, gamma, b, k_m)`` (:meth:`Controller.actuator_constants`); ``mode`` is the index of the
    allocation in :data:`fbl.control.controller.ALLOCATIONS`, made of three parts, each on or off:

    * static mixing, always: ``w^2 = A^+ [T, M1, M2, M3']``, clipped to the speed limits;
    * reaction-torque inversion (beta; modes 1 ``reaction``, 2 ``reaction-yaw-lag``, 3 ``reaction-lag``): ``s``
      is the controller's model of the rotor speeds that carry the rotors' momentum (a first-order servo,
      ``s <- a_r s + (1 - a_r) w`` per tick, ``a_r = exp(-h / tau_r)``).  A speed change then puts the reaction
      torque ``-J_r sum_i d_i ds_i/dt`` on the yaw axis beside the drag share ``D = -k_m sum_i d_i w_i^2``.
      Linearised (``w_i - s_i = (w_i^2 - s_i^2) / (w_i + s_i)`` with ``w_i + s_i ~ 2 mean(s)``), the yaw torque
      realised over the tick is ``D_s + (gamma + beta) (D - D_s)`` with ``D_s = -k_m sum_i d_i s_i^2``,
      ``beta = b / mean(s)``, ``b = J_r (1 - a_r) / (2 h k_m)`` and ``gamma`` the tick-averaged share of a
      drag change the motor lag lets through.  The allocation asks for the drag share
      ``D = D_s + (M_3 - D_s) / (gamma + beta)`` that makes it equal ``M_3``: with ``beta`` ~ 80-200 on
      paper-x, a low-pass filter on the drag while the reaction torque carries the fast part;
    * motor-lag inversion (gamma): ``reaction`` takes ``gamma = 1`` (no lag inversion, what a flight stack
      does: :meth:`Controller.actuator_constants` passes 1); ``reaction-yaw-lag`` (an ablation: fbl's default
      before issue 28) inverts the lag on the yaw row alone, through the formula above; ``reaction-lag`` (mode 3)
      and ``static-lag`` (mode 4, ``beta = 0``) on every row: the yaw row asks for ``M_3' = D_s + gamma (M_3 -
      D_s) / (gamma + beta)`` and each rotor for the lead ``w_i^2 = s_i^2 + (u_i^2 - s_i^2) / gamma``
      (``u^2 = A^+ [T, M1, M2, M3']``), whose tick-averaged square ``s_i^2 + gamma (w_i^2 - s_i^2)`` is ``u_i^2``
      to first order; the commanded wrench ``A w^2`` is ``A s^2 + (A u^2 - A s^2) / gamma``, so its yaw row is
      the ``reaction-yaw-lag`` drag share exactly.  With ``gamma = 1`` (an ideal motor) the lead is skipped and
      ``reaction-lag`` is ``reaction`` bit for bit (and ``static-lag`` is ``static`` but for ``s``, the servo
      model).

    ``mode`` 0 (``static``): ``s`` becomes the command (the previous tick's speeds, for the gyroscopic term);
    in every other mode ``s`` is the servo model.
    """
    mode, a_r, gam, b, k_m = act
    M3 = M[2]
    n = w.shape[0]
    lag = (mode == 3 or mode == 4) and gam < 1.0
    if mode == 1 or mode == 2 or mode == 3:
        Ds = 0.0
        sbar = 0.0
        for i in range(n):
            Ds -= k_m * dirs[i] * s[i] * s[i]
            sbar += s[i]
        sbar /= n
        beta = b / sbar if sbar > 0.0 else 0.0
        if lag:
            M3 = Ds + gam * (M3 - Ds) / (gam + beta)
        else:
            M3 = Ds + (M3 - Ds) / (gam + beta)
    lo2, hi2 = (lo * lo, hi * hi) if limit else (0.0, np.inf)
    clip = False
    for i in range(n):
        w2 = A_pinv[i, 0] * T + A_pinv[i, 1] * M[0] + A_pinv[i, 2] * M[1] + A_pinv[i, 3] * M3
        if lag:
            w2 = s[i] * s[i] + (w2 - s[i] * s[i]) / gam
        if w2 < lo2:
            w2 = lo2
            clip = True
        elif w2 > hi2:
            w2 = hi2
            clip = True
        w[i] = np.sqrt(w2)
    if mode != 0:
        for i in range(n):
            s[i] = a_r * s[i] + (1.0 - a_r) * w[i]
    else:
        for i in range(n):
            s[i] = w[i]
    return clip


@njit(cache=True, error_model="numpy")
def _allocate_b(T: np.ndarray, M: np.ndarray, A_pinv: np.ndarray, dirs: np.ndarray, lo: float, hi: float,
                limit: bool, act, s: np.ndarray, w: np.ndarray, clipped: np.ndarray) -> None:
    """:func:`_allocate_k` for every member (the path of user compensations)."""
    for b in range(T.shape[0]):
        clipped[b] = _allocate_k(T[b], (M[b, 0], M[b, 1], M[b, 2]), A_pinv, dirs, lo, hi, limit, act, s[b], w[b])


@njit(cache=True, error_model="numpy", inline="always")
def _control_rw_k(q, ref: np.ndarray, kp, ki, kd, kp_pos, kd_pos, xi: np.ndarray, last_w: np.ndarray, comp: int,
                  h: float, mass: float, g: float, J: np.ndarray, A_pinv: np.ndarray, j_r: float,
                  dirs: np.ndarray, ax, lo: float, hi: float, limit: bool, act, w: np.ndarray,
                  e: np.ndarray, v: np.ndarray, R, Wm) -> tuple[float, bool]:
    """:func:`_control_k` with R(eta) and W(eta) of the measured attitude already evaluated."""
    eta, eta_dot = _at3(q, Q_ETA0), _at3(q, Q_ETA_DOT0)
    T, _, eta_d, eta_dot_d, eta_ddot_d, _, _ = _command_rw_k(q, ref, kp_pos, kd_pos, mass, g, ax, R, Wm)
    for i in range(3):
        e[i] = _wrap_k(eta_d[i] - eta[i])
    for i in range(3):
        xi[i] += h * e[i]
    for i in range(3):
        v[i] = eta_ddot_d[i] + kp[i] * e[i] + ki[i] * xi[i] + kd[i] * (eta_dot_d[i] - eta_dot[i])
    if comp < 0:
        return T, False
    Jm = _m3(J)
    tau_g = _neg3(_cross_k(_mv3(Wm, eta_dot), _rotor_momentum_k(j_r, dirs, last_w)))
    M = _torque_k(comp, Wm, _coriolis_k(Wm, eta_dot, Jm), tau_g, Jm, (v[0], v[1], v[2]), ax)
    return T, _allocate_k(T, M, A_pinv, dirs, lo, hi, limit, act, last_w, w)


@njit(cache=True, error_model="numpy", inline="always")
def _control_k(q, ref: np.ndarray, kp, ki, kd, kp_pos, kd_pos, xi: np.ndarray, last_w: np.ndarray, comp: int,
               h: float, mass: float, g: float, J: np.ndarray, A_pinv: np.ndarray, j_r: float,
               dirs: np.ndarray, ax, lo: float, hi: float, limit: bool, act, w: np.ndarray,
               e: np.ndarray, v: np.ndarray) -> tuple[float, bool]:
    """One tick of one vehicle: fills w (rotor speeds), e, v; updates xi and last_w; returns (T, clipped).

    ``q`` the measured generalized state (12,), ``ref`` the packed reference (18,),
    gains per axis (3,).  ``comp < 0`` stops after v (a user compensation
    finishes the tick in Python).  Allocation-free.
    """
    R, Wm = _RW_k(_at3(q, Q_ETA0), ax)
    return _control_rw_k(q, ref, kp, ki, kd, kp_pos, kd_pos, xi, last_w, comp, h, mass, g, J, A_pinv, j_r, dirs,
                         ax, lo, hi, limit, act, w, e, v, R, Wm)
