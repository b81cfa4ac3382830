"""The compiled MuJoCo closed loop: read state, controller, allocation, write ctrl, ``mj_step``, detector.

:func:`fbl.sim.fused.run_fused_mujoco` drives it (the MuJoCo plant hands it its model and per-thread
``mjData`` through :meth:`plants.mujoco_plant.MujocoPlant.compiled_loop`).  Each member flies its ticks in
one numba call per block of ticks, with MuJoCo's own ``mj_step`` called from the compiled code through its
C address (no Python between ticks): its state row of the plant's ``mujoco.batch.Batch`` is loaded into a
per-thread ``mjData`` (``mj_setState``, the batch's own ``mjSTATE_INTEGRATION`` row), stepped, and stored
back (``mj_getState``), which is what ``Batch.step`` does for each simulation, so the physics is
bit-identical.  The tick is the one of :func:`fbl.kernels.loop._member_ticks` (the same controller and
detector kernels in the same order) with the plant's observation (:func:`_observe_k`) and the
bookkeeping of :meth:`plants.mujoco_plant.MujocoPlant.step` (control written as ``k_f w^2`` and the servo
commands, a lagged motor's filter state set to ``k_f w^2`` of the hinge speed, MuJoCo's warning counters,
the finite-state check and the servo torque limit), so the results are bit-identical with the
step-by-step loop of :func:`fbl.sim.closed_loop.fly`.  Members are spread over the cores
(``numba.prange``, one at a time); nothing is allocated per tick.

The C functions are called through intrinsics that take their addresses as integers (cacheable: no
address is compiled in).
"""

from __future__ import annotations

import numpy as np
from numba import carray, get_thread_id, njit, prange, types
from numba.core.cgutils import ir  # numba's own llvmlite IR module (the intrinsics' code)
from numba.extending import intrinsic

from fbl.kernels.algebra import _det3_k
from fbl.kernels.control import _command_rw_k, _control_rw_k
from fbl.kernels.euler import _euler_k, _RW_k, _solve_W_k, _unwrap_near_k, _W_k, _wrap_k
from fbl.kernels.layout import Q_ETA0
from fbl.kernels.stability import _early_k

#: the columns of the per-thread table of addresses (``MujocoLoop.data``)
D_DATA, D_QPOS, D_QVEL, D_CTRL, D_ACT, D_FORCE, D_WARN = range(7)


@intrinsic
def _f64_ptr(typingctx, addr):
    """The address ``addr`` (int64) as a float64 pointer."""

    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], ir.DoubleType().as_pointer())

    return types.CPointer(types.float64)(types.int64), codegen


@intrinsic
def _load_i32(typingctx, addr):
    """The int32 at address ``addr`` (int64)."""

    def codegen(context, builder, sig, args):
        return builder.load(builder.inttoptr(args[0], ir.IntType(32).as_pointer()))

    return types.int32(types.int64), codegen


@intrinsic
def _call_md(typingctx, fn, m, d):
    """``fn(m, d)``, fn the address of a C function ``void (const mjModel*, mjData*)`` (``mj_step``)."""

    def codegen(context, builder, sig, args):
        vp = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [vp, vp]).as_pointer())
        builder.call(f, [builder.inttoptr(args[1], vp), builder.inttoptr(args[2], vp)])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64), codegen


@intrinsic
def _call_mds(typingctx, fn, m, d, state, spec):
    """``fn(m, d, state, spec)``, fn the address of ``void (const mjModel*, mjData*, mjtNum*, int)``
    (``mj_setState``, ``mj_getState``)."""

    def codegen(context, builder, sig, args):
        vp = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [vp, vp, vp, i32]).as_pointer())
        builder.call(f, [builder.inttoptr(args[1], vp), builder.inttoptr(args[2], vp),
                         builder.inttoptr(args[3], vp), builder.trunc(args[4], i32)])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64, types.int64, types.int64), codegen


@njit(cache=True, error_model="numpy")
def _finite(a: np.ndarray) -> bool:
    ok = True
    for i in range(a.shape[0]):
        ok = ok and np.isfinite(a[i])
    return ok


@njit(cache=True, error_model="numpy")
def _matrix_from_quat_k(qw: float, qx: float, qy: float, qz: float):
    """R (row tuples) of the quaternion (w, x, y, z), normalised first."""
    n = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w, x, y, z = qw / n, qx / n, qy / n, qz / n
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


@njit(cache=True, error_model="numpy")
def _observe_k(qpos: np.ndarray, qvel: np.ndarray, near: np.ndarray, ax, det_eps: float, q: np.ndarray) -> None:
    """q (12,) = [p, p_dot, eta, eta_dot] from MuJoCo's free joint of one simulation (qpos, qvel).

    eta is the Euler angles of the attitude quaternion with its first and last
    angles within pi of near (0 where near is not finite); eta_dot =
    W(eta)^-1 omega (omega = qvel[3:6], body frame), NaN where |det W| < det_eps.
    """
    R = _matrix_from_quat_k(qpos[3], qpos[4], qpos[5], qpos[6])
    nr = (near[0] if np.isfinite(near[0]) else 0.0, 0.0, near[2] if np.isfinite(near[2]) else 0.0)
    eta = _unwrap_near_k(_euler_k(R, ax), nr)
    Wm = _W_k(eta, ax)
    if abs(_det3_k(Wm)) > det_eps:
        eta_dot = _solve_W_k(Wm, (qvel[3], qvel[4], qvel[5]), ax)
    else:
        eta_dot = (np.nan, np.nan, np.nan)
    for j in range(3):
        q[j] = qpos[j]
        q[3 + j] = qvel[j]
        q[6 + j] = eta[j]
        q[9 + j] = eta_dot[j]


@njit(cache=True, error_model="numpy")
def _mj_member_ticks(b: int, k0: int, n_ticks: int, refs: np.ndarray, qprev: np.ndarray, xi: np.ndarray,
                     last_w: np.ndarray, comp: np.ndarray, dirs: np.ndarray, ax: np.ndarray, gains, veh, cfg, mj,
                     outs) -> None:
    """Fly member b through ticks k0 .. k0 + len(refs) - 1 (tick n_ticks only measures) on MuJoCo.

    ``gains``, ``veh``, ``cfg`` and ``outs`` are those of :func:`fbl.kernels.loop._member_ticks` (``cfg``'s
    substeps are MuJoCo steps per tick; ``outs`` has two more arrays: ``diverged`` (B,) bool, the member's
    MuJoCo simulation went bad, and ``sat_last`` (B,) bool, its servo torque at the limit after the last step).
    ``mj`` = (fns (3,) int64 the addresses of mj_step, mj_setState, mj_getState; model address; data (T, 7)
    int64 per-thread addresses (:data:`D_DATA` ...); state (nsim, nstate) the batch's state rows; rows (B,)
    the members' rows; state spec; warn (k,) int64 the watched warnings; nq, nv, nu, na; k_f; spin, lumped,
    set_act; force limit (inf: none); det_eps; fresh (the plant's observation at reset is current)).
    """
    (status, stop_tick, stop_value, env, max_err, final_err, clipped, rec_e, rec_q, rec_p, rec_w, diverged,
     sat_last) = outs
    kp, ki, kd, kp_pos, kd_pos = gains
    J, A, A_pinv, j_r, mass, g = veh
    (h, nstep, lo, hi, limit, singular_tol, error_bound, tpw, mode, a_r, gam, b_r, k_m,
     early, e_n, e_decay, e_margin, e_z, e_fit, e_floor, e_amp, e_sig, rec_every) = cfg
    (fns, m_addr, dtab, state, rows, spec, warn, nq, nv, nu, na, k_f, spin, lumped, set_act, force_limit,
     det_eps, fresh) = mj
    act_c = (mode, a_r, gam, b_r, k_m)
    ec = (early, e_n, e_decay, e_margin, e_z, e_fit, e_floor, e_amp, e_sig)
    nb = refs.shape[0]
    shared_ref = refs.shape[1] == 1
    n = last_w.shape[1]
    axt = (ax[0], ax[1], ax[2])
    row = dtab[get_thread_id()]
    d = row[D_DATA]
    qpos = carray(_f64_ptr(row[D_QPOS]), nq)  # type: ignore[call-arg]  # an intrinsic: numba adds typingctx
    qvel = carray(_f64_ptr(row[D_QVEL]), nv)
    ctrl = carray(_f64_ptr(row[D_CTRL]), nu)
    act = carray(_f64_ptr(row[D_ACT]), max(na, 1))
    force = carray(_f64_ptr(row[D_FORCE]), nu)
    st_addr = state.ctypes.data + rows[b] * state.shape[1] * 8
    _call_mds(fns[1], m_addr, d, st_addr, spec)  # the member's batch row into this thread's mjData
    w = np.empty(n)
    e = np.empty(3)
    v = np.empty(3)
    q = np.empty(12)
    wb = np.empty(warn.shape[0], np.int32)
    # the member's per-tick state in this thread's own buffers, stored back after its ticks: written in place,
    # neighbouring members' rows (flown by the other threads) would share cache lines (false sharing)
    xib, lwb, qb = xi[b].copy(), last_w[b].copy(), qprev[b].copy()
    env_cur = np.empty(3)  # the envelope of the current window, win_cur (-1: none yet)
    win_cur = -1
    max_err_b, clipped_b, diverged_b, sat_b = max_err[b], clipped[b], diverged[b], sat_last[b]
    kpb, kib, kdb = kp[b], ki[b], kd[b]
    kppb, kdpb = kp_pos[b], kd_pos[b]
    cb = comp[b]
    for kk in range(nb):
        k = k0 + kk
        if fresh and k == 0:  # the plant's observation at reset
            for i in range(12):
                q[i] = qb[i]
        elif diverged_b:
            for i in range(12):
                q[i] = np.nan
        else:
            _observe_k(qpos, qvel, qb[6:9], axt, det_eps, q)
        for i in range(12):
            qb[i] = q[i]
        ref = refs[kk, 0] if shared_ref else refs[kk, b]
        if rec_every > 0 and k % rec_every == 0:
            for i in range(3):
                rec_p[k // rec_every, b, i] = ref[i]
        if not _finite(q):
            status[b], stop_tick[b] = 1, k
            break
        R, Wm = _RW_k((q[6], q[7], q[8]), axt)
        det = abs(_det3_k(Wm))
        if det < singular_tol:
            status[b], stop_tick[b], stop_value[b] = 2, k, det
            break
        if k < n_ticks:
            _, clip = _control_rw_k(q, ref, kpb, kib, kdb, kppb, kdpb, xib, lwb, cb, h, mass, g, J, A_pinv, j_r,
                                    dirs, axt, lo, hi, limit, act_c, w, e, v, R, Wm)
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
            if win != win_cur:
                if win_cur >= 0:
                    for i in range(3):
                        env[b, i, win_cur] = env_cur[i]
                for i in range(3):
                    env_cur[i] = env[b, i, win]
                win_cur = win
            for i in range(3):
                a = abs(e[i])
                cur = env_cur[i]
                env_cur[i] = a if np.isnan(cur) else max(cur, a)
        max_err_b = max(max_err_b, err)
        if rec_every > 0 and k % rec_every == 0:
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
            if win_cur >= 0:  # the envelope as far as flown, for the verdict
                for i in range(3):
                    env[b, i, win_cur] = env_cur[i]
            if _early_k(env[b], (k + 1) // tpw, h * tpw, ec) != 0:
                status[b], stop_tick[b] = 4, k
                final_err[b] = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
                break
        if clip:
            clipped_b += 1
        # MujocoPlant.step: a non-finite command marks the member diverged (not stepped)
        if diverged_b or not _finite(w):
            diverged_b = True
            continue
        for i in range(n):
            ctrl[i] = k_f * (w[i] * w[i])
        if spin:
            if lumped:
                s = w[0] * dirs[0]
                for i in range(1, n):
                    s = s + w[i] * dirs[i]
                ctrl[n] = s / n
            else:
                for i in range(n):
                    ctrl[n + i] = w[i] * dirs[i]
        if set_act:  # a lagged motor's thrust state follows the simulated rotor speed
            for i in range(n):
                act[i] = k_f * (qvel[6 + i] * qvel[6 + i])
        for j in range(warn.shape[0]):
            wb[j] = _load_i32(row[D_WARN] + 8 * warn[j] + 4)
        for _ in range(nstep):
            _call_md(fns[0], m_addr, d)
        for j in range(warn.shape[0]):
            if _load_i32(row[D_WARN] + 8 * warn[j] + 4) > wb[j]:
                diverged_b = True
        if not (_finite(qpos) and _finite(qvel)):
            diverged_b = True
        sat = False
        if force_limit < np.inf:
            for i in range(n, nu):
                if abs(force[i]) >= force_limit * (1.0 - 1e-9):
                    sat = True
        sat_b = sat
        if sat:
            clipped_b += 1
    if win_cur >= 0:
        for i in range(3):
            env[b, i, win_cur] = env_cur[i]
    for i in range(xib.shape[0]):
        xi[b, i] = xib[i]
    for i in range(lwb.shape[0]):
        last_w[b, i] = lwb[i]
    for i in range(12):
        qprev[b, i] = qb[i]
    max_err[b], clipped[b], diverged[b], sat_last[b] = max_err_b, clipped_b, diverged_b, sat_b
    _call_mds(fns[2], m_addr, d, st_addr, spec)  # and back


@njit(cache=True, error_model="numpy", parallel=True)
def _mj_run_block(k0: int, n_ticks: int, refs: np.ndarray, qprev: np.ndarray, xi: np.ndarray, last_w: np.ndarray,
                  comp: np.ndarray, dirs: np.ndarray, ax: np.ndarray, gains, veh, cfg, mj, outs) -> None:
    """Advance every live member through ticks k0 .. k0 + len(refs) - 1, in parallel over the members."""
    status = outs[0]
    for b in prange(qprev.shape[0]):
        if status[b] == 0:
            _mj_member_ticks(b, k0, n_ticks, refs, qprev, xi, last_w, comp, dirs, ax, gains, veh, cfg, mj, outs)


@njit(cache=True, error_model="numpy")
def _mj_run_block_serial(k0: int, n_ticks: int, refs: np.ndarray, qprev: np.ndarray, xi: np.ndarray,
                         last_w: np.ndarray, comp: np.ndarray, dirs: np.ndarray, ax: np.ndarray, gains, veh, cfg, mj,
                         outs) -> None:
    """:func:`_mj_run_block` in the calling thread (one member: no hand-over to a worker thread per block)."""
    status = outs[0]
    for b in range(qprev.shape[0]):
        if status[b] == 0:
            _mj_member_ticks(b, k0, n_ticks, refs, qprev, xi, last_w, comp, dirs, ax, gains, veh, cfg, mj, outs)
