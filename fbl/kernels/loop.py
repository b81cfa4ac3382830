"""The fused closed loop's kernels: controller, analytic plant and detector in one numba loop.

:func:`fbl.sim.fused.run_fused` drives them (the analytic plant offers them through
:meth:`plants.analytic.AnalyticPlant.fused_loop`).  They run the same per-vehicle kernels as
the step-by-step loop (:func:`fbl.kernels.control._control_k`,
:func:`fbl.kernels.integrate._advance_rw_into_k`, the conversions of :mod:`fbl.kernels.dynamics`)
in the same order, so the two paths give bit-identical results; the batch is spread over
the cores (``numba.prange``, members handed out one at a time; members that diverged
are skipped).  Nothing is allocated per tick.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from fbl.kernels.algebra import _det3_k, _m3
from fbl.kernels.control import _command_rw_k, _control_rw_k
from fbl.kernels.dynamics import _to_generalized_rw_t
from fbl.kernels.euler import _RW_k, _wrap_k
from fbl.kernels.integrate import _advance_rw_into_k
from fbl.kernels.layout import Q_ETA0
from fbl.kernels.rotors import _advance_rotor_k
from fbl.kernels.stability import _early_k


@njit(cache=True, error_model="numpy")
def _finite12(q) -> bool:
    ok = True
    for i in range(12):
        ok = ok and np.isfinite(q[i])
    return ok


@njit(cache=True, error_model="numpy", inline="always")
def _member_ticks(b: int, k0: int, n_ticks: int, refs: np.ndarray, x: np.ndarray, xi: np.ndarray,
                  last_w: np.ndarray, comp: np.ndarray, dirs: np.ndarray, ax: np.ndarray, method: int, model: int,
                  gains, veh, cfg, rot, outs) -> None:
    """Advance live member b through ticks k0 .. k0 + len(refs) - 1 (tick n_ticks only measures).

    ``gains`` = (kp, ki, kd, kp_pos, kd_pos), each (B, 3); ``veh`` = (J, A, A_pinv,
    J_r, mass, g); ``cfg`` = (h, nsub, lo, hi, limit, singular_tol, error_bound,
    ticks per window, the five allocation constants, the nine early-verdict constants, record_every (0: no
    records)); ``outs`` = (status, stop_tick, stop_value, envelope, max_err, final_err, clipped, and the
    records e_eta (K, B, 3), q (K, B, 12), p_ref (K, B, 3), commanded rotor speeds (K, B, n)), written for
    member b.  ``rot`` = (rotors, Ja, tau_r, u_max, ideal): with ``rotors`` the plant is the analytic plant with
    rotor dynamics (x (B, 12 + n), advanced by :func:`fbl.kernels.rotors._advance_rotor_k`; a tick whose servo
    torque hit ``u_max`` counts as clipped, as :meth:`plants.rotors.RotorPlant.step` reports it), else the model
    ``model`` (x (B, 12)).
    """
    status, stop_tick, stop_value, env, max_err, final_err, clipped, rec_e, rec_q, rec_p, rec_w = outs
    kp, ki, kd, kp_pos, kd_pos = gains
    J, A, A_pinv, j_r, mass, g = veh
    (h, nsub, lo, hi, limit, singular_tol, error_bound, tpw, mode, a_r, gam, b_r, k_m,
     early, e_n, e_decay, e_margin, e_z, e_fit, e_floor, e_amp, e_sig, rec_every) = cfg
    act = (mode, a_r, gam, b_r, k_m)
    ec = (early, e_n, e_decay, e_margin, e_z, e_fit, e_floor, e_amp, e_sig)
    nb = refs.shape[0]
    shared_ref = refs.shape[1] == 1
    n = last_w.shape[1]
    axt = (ax[0], ax[1], ax[2])
    hs = h / nsub
    # per member, once per block: scratch and the member's gains; the ticks allocate nothing
    w = np.empty(n)
    e = np.empty(3)
    v = np.empty(3)
    xb, xib, lwb = x[b], xi[b], last_w[b]
    kpb, kib, kdb = (kp[b, 0], kp[b, 1], kp[b, 2]), (ki[b, 0], ki[b, 1], ki[b, 2]), (kd[b, 0], kd[b, 1], kd[b, 2])
    kppb, kdpb = (kp_pos[b, 0], kp_pos[b, 1], kp_pos[b, 2]), (kd_pos[b, 0], kd_pos[b, 1], kd_pos[b, 2])
    cb = comp[b]
    rotors, Ja, tau_r, u_max, ideal = rot
    Jt, Jat = _m3(J), _m3(Ja)
    kbuf = np.zeros((4, xb.shape[0] + 1))
    xs = np.empty(xb.shape[0])
    w_sim = np.empty(n)
    for kk in range(nb):
        k = k0 + kk
        # R and W of the attitude once per tick, shared by the observation, the detector and the controller
        R, Wm = _RW_k((xb[6], xb[7], xb[8]), axt)
        q = _to_generalized_rw_t(model, xb, R, Wm, axt)
        ref = refs[kk, 0] if shared_ref else refs[kk, b]
        if rec_every > 0 and k % rec_every == 0:  # the reference is recorded also on the tick a member stops
            for i in range(3):
                rec_p[k // rec_every, b, i] = ref[i]
        if not _finite12(q):
            status[b], stop_tick[b] = 1, k
            break
        det = abs(_det3_k(Wm))
        if det < singular_tol:
            status[b], stop_tick[b], stop_value[b] = 2, k, det
            break
        if k < n_ticks:
            _, clip = _control_rw_k(q, ref, kpb, kib, kdb, kppb, kdpb, xib, lwb, cb, h, mass, g, J, A_pinv, j_r,
                                    dirs, axt, lo, hi, limit, act, w, e, v, R, Wm)
        else:
            eta_d = _command_rw_k(q, ref, kppb, kdpb, mass, g, axt, R, Wm)[2]
            for i in range(3):
                e[i] = _wrap_k(eta_d[i] - q[Q_ETA0 + i])
            clip = False
        err = 0.0
        for i in range(3):
            err = max(err, abs(e[i]))
        if not err <= error_bound:
            status[b], stop_tick[b], stop_value[b] = 3, k, err
            break
        win = k // tpw
        if win < env.shape[2]:
            for i in range(3):
                a = abs(e[i])
                cur = env[b, i, win]
                env[b, i, win] = a if np.isnan(cur) else max(cur, a)
        max_err[b] = max(max_err[b], err)
        if rec_every > 0 and k % rec_every == 0:  # the recorded series, as the step-by-step loop keeps them
            r = k // rec_every
            for i in range(3):
                rec_e[r, b, i] = e[i]
            for i in range(12):
                rec_q[r, b, i] = q[i]
            if k < n_ticks:
                for i in range(n):
                    rec_w[r, b, i] = w[i]
        if k == n_ticks:
            final_err[b] = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            break
        if early and (k + 1) % tpw == 0 and (k + 1) // tpw <= env.shape[2]:
            if _early_k(env[b], (k + 1) // tpw, h * tpw, ec) != 0:  # the verdict is certain: stop here
                status[b], stop_tick[b] = 4, k
                final_err[b] = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
                break
        if clip:
            clipped[b] += 1
        if rotors:
            if _advance_rotor_k(method, xb, w, hs, nsub, ideal, mass, g, Jt, Jat, A, j_r, dirs, tau_r, u_max, axt,
                                kbuf, xs, w_sim):
                clipped[b] += 1
        else:
            _advance_rw_into_k(method, model, xb, R, Wm, w, hs, nsub, mass, g, J, A, j_r, dirs, axt)


@njit(cache=True, error_model="numpy")
def _run_member(b: int, k0: int, n_ticks: int, refs: np.ndarray, x: np.ndarray, xi: np.ndarray,
                last_w: np.ndarray, comp: np.ndarray, dirs: np.ndarray, ax: np.ndarray, method: int, model: int,
                gains, veh, cfg, rot, outs) -> None:
    """:func:`_member_ticks`; the default (RK4 on the N-E plant) gets its own compiled copy of the loop, with
    the tableau and the model known at compile time.  Anything else runs the generic copy of the same code."""
    if method == 2 and model == 0 and ax[0] == 2 and ax[1] == 1 and ax[2] == 0:
        _member_ticks(b, k0, n_ticks, refs, x, xi, last_w, comp, dirs, (2, 1, 0), 2, 0, gains, veh, cfg, rot, outs)
    elif method == 2 and model == 0:
        _member_ticks(b, k0, n_ticks, refs, x, xi, last_w, comp, dirs, ax, 2, 0, gains, veh, cfg, rot, outs)
    else:
        _member_ticks(b, k0, n_ticks, refs, x, xi, last_w, comp, dirs, ax, method, model, gains, veh, cfg, rot,
                      outs)


@njit(cache=True, error_model="numpy", parallel=True)
def _run_block(k0: int, n_ticks: int, refs: np.ndarray, x: np.ndarray, xi: np.ndarray, last_w: np.ndarray,
               comp: np.ndarray, dirs: np.ndarray, ax: np.ndarray, method: int, model: int, gains, veh, cfg, rot,
               outs) -> None:
    """Advance every live member through ticks k0 .. k0 + len(refs) - 1, in parallel over the members."""
    status = outs[0]
    for b in prange(x.shape[0]):
        if status[b] == 0:
            _run_member(b, k0, n_ticks, refs, x, xi, last_w, comp, dirs, ax, method, model, gains, veh, cfg, rot,
                        outs)


@njit(cache=True, error_model="numpy")
def _run_block_serial(k0: int, n_ticks: int, refs: np.ndarray, x: np.ndarray, xi: np.ndarray, last_w: np.ndarray,
                      comp: np.ndarray, dirs: np.ndarray, ax: np.ndarray, method: int, model: int, gains, veh, cfg,
                      rot, outs) -> None:
    """:func:`_run_block` in the calling thread (one member: no hand-over to a worker thread per block)."""
    status = outs[0]
    for b in range(x.shape[0]):
        if status[b] == 0:
            _run_member(b, k0, n_ticks, refs, x, xi, last_w, comp, dirs, ax, method, model, gains, veh, cfg, rot,
                        outs)
