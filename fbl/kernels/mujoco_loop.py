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
step-by-step loop of :func:`fbl.sim.closed_loop.fly`.  Members are spread over the cores by Python threads, each
flying its share of the flights (:class:`~fbl.kernels.handover.FlightShare`) in :func:`_mj_run_share` without the
GIL, on an ``mjData`` of its own; nothing is allocated per tick.

The C functions are called through intrinsics that take their addresses as integers (cacheable: no
address is compiled in).
"""

from __future__ import annotations

import numpy as np
from numba import carray, njit, types
from numba.core.cgutils import ir  # numba's own llvmlite IR module (the intrinsics' code)
from numba.extending import intrinsic

from fbl.kernels.algebra import _at3, _det3_k
from fbl.kernels.control import _control_rw_k
from fbl.kernels.euler import _euler_k, _RW_k, _solve_W_k, _unwrap_near_k, _W_k
from fbl.kernels.handover import (
    FlightShare,
    KernelGains,
    LoopConfig,
    LoopState,
    MujocoHandover,
    MujocoOutputs,
    Status,
)
from fbl.kernels.jit import compiled_only
from fbl.kernels.layout import Q_ETA, Q_ETA0, Q_ETA_DOT0, Q_P0, Q_P_DOT0, STATE_SIZE
from fbl.kernels.loop import (
    PAIRED,
    RAW,
    TWIN,
    _actuator_t,
    _attitude_error_t,
    _detect_tick_k,
    _deviation_t,
    _early_t,
    _keep_steady_k,
    _record_reference_k,
    _record_tick_k,
    _state_verdict_k,
    _stop_k,
)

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
def _store_i32(typingctx, addr, value):
    """Store the int32 ``value`` at address ``addr`` (int64)."""

    def codegen(context, builder, sig, args):
        builder.store(builder.trunc(args[1], ir.IntType(32)), builder.inttoptr(args[0], ir.IntType(32).as_pointer()))
        return context.get_dummy_value()

    return types.void(types.int64, types.int64), codegen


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


@compiled_only(cache=True, error_model="numpy")
def _finite(a: np.ndarray) -> bool:
    ok = True
    for i in range(a.shape[0]):
        ok = ok and np.isfinite(a[i])
    return ok


@compiled_only(cache=True, error_model="numpy")
def _matrix_from_quat_k(qw: float, qx: float, qy: float, qz: float):
    """R (row tuples) of the quaternion (w, x, y, z), normalised first."""
    n = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w, x, y, z = qw / n, qx / n, qy / n, qz / n
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


@compiled_only(cache=True, error_model="numpy")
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
        q[Q_P0 + j] = qpos[j]
        q[Q_P_DOT0 + j] = qvel[j]
        q[Q_ETA0 + j] = eta[j]
        q[Q_ETA_DOT0 + j] = eta_dot[j]


@compiled_only(cache=True, error_model="numpy")
def _mj_member_ticks(b: int, slot: int, k0: int, n_ticks: int, refs: np.ndarray, state: LoopState, ax: np.ndarray,
                     gains: KernelGains, veh, cfg: LoopConfig, mj: MujocoHandover, outs: MujocoOutputs, mode: int,
                     steady: np.ndarray) -> None:
    """Fly member b through ticks k0 .. k0 + len(refs) - 1 (tick n_ticks only measures) on MuJoCo, on the
    ``mjData`` of row ``slot`` of ``mj.dtab`` (the calling thread's: :class:`~fbl.kernels.handover.FlightShare`).

    ``mode`` and ``steady``: how the member is judged, as in :func:`fbl.kernels.loop._member_ticks` (a twin's
    state row is ``mj.rows[b]`` of its own handover's ``state``).

    ``state`` (:class:`~fbl.kernels.handover.LoopState`): ``state.x`` the members' last observations q (B, 12),
    the integral state and the last rotor speeds, advanced in place for member b.
    ``gains``, ``veh`` and ``cfg`` are those of :func:`fbl.kernels.loop._member_ticks` (``cfg.substeps`` are
    MuJoCo steps per tick); ``outs`` (:class:`~fbl.kernels.handover.MujocoOutputs`) has two more arrays:
    ``diverged`` (B,) bool, the member's MuJoCo simulation went bad, and ``sat_last`` (B,) bool, its servo torque
    at the limit after the last step.
    ``mj`` the plant's :class:`~fbl.kernels.handover.MujocoHandover`.
    """
    # the arrays the ticks write and read, out of their tuples once per block, and the controller-and-detector
    # tick written out as in fbl.kernels.loop._member_ticks (an array handed to an inlined helper costs per tick)
    clipped, diverged, sat_last = outs.clipped, outs.diverged, outs.sat_last
    env, max_err = outs.envelope, outs.max_error
    rec_e, rec_q, rec_p, rec_w = outs.rec_e, outs.rec_q, outs.rec_p, outs.rec_w
    J, A_pinv, mass, g, j_r = veh.J, veh.A_pinv, veh.mass, veh.gravity, veh.j_r
    alloc, ec = _actuator_t(cfg), _early_t(cfg)
    rec_every = cfg.record_every
    qprev, xi, last_w = state.x, state.xi, state.last_w
    kp, ki, kd, kp_pos, kd_pos, comp = gains.kp, gains.ki, gains.kd, gains.kp_pos, gains.kd_pos, gains.comp
    dirs = veh.dirs
    nstep = cfg.substeps
    (fns, m_addr, dtab, mj_state, rows, spec, warn, nq, nv, nu, na, k_f, spin, lumped, set_act, force_limit,
     det_eps, fresh) = mj
    nb = refs.shape[0]
    shared_ref = refs.shape[1] == 1
    rb = b % refs.shape[1]  # the member's reference: a twin (b >= the flights) flies its flight's
    n = last_w.shape[1]
    axt = (ax[0], ax[1], ax[2])
    row = dtab[slot]
    d = row[D_DATA]
    qpos = carray(_f64_ptr(row[D_QPOS]), nq)  # type: ignore[call-arg]
    qvel = carray(_f64_ptr(row[D_QVEL]), nv)
    ctrl = carray(_f64_ptr(row[D_CTRL]), nu)
    act = carray(_f64_ptr(row[D_ACT]), max(na, 1))
    force = carray(_f64_ptr(row[D_FORCE]), nu)
    st_addr = mj_state.ctypes.data + rows[b] * mj_state.shape[1] * 8
    _call_mds(fns[1], m_addr, d, st_addr, spec)  # the member's batch row into this thread's mjData
    # and the watched warnings' counters at 0, as a simulation of its own starts them: the thread's mjData is
    # shared by the members it flies, and MuJoCo's reset of a bad simulation zeroes the counters and counts 1,
    # which a member flown after another that went bad would not see as a rise (a twin goes bad before its flight)
    for j in range(warn.shape[0]):
        _store_i32(row[D_WARN] + 8 * warn[j] + 4, 0)
    w = np.empty(n)
    e = np.empty(3)
    v = np.empty(3)
    q = np.empty(STATE_SIZE)
    wb = np.empty(warn.shape[0], np.int32)
    xib, lwb, qb = xi[b], last_w[b], qprev[b]
    kpb, kib, kdb, kppb, kdpb = _at3(kp[b], 0), _at3(ki[b], 0), _at3(kd[b], 0), _at3(kp_pos[b], 0), _at3(kd_pos[b], 0)
    cb = comp[b]
    for kk in range(nb):
        k = k0 + kk
        if fresh and k == 0:  # the plant's observation at reset
            for i in range(STATE_SIZE):
                q[i] = qb[i]
        elif diverged[b]:
            for i in range(STATE_SIZE):
                q[i] = np.nan
        else:
            _observe_k(qpos, qvel, qb[Q_ETA], axt, det_eps, q)
        for i in range(STATE_SIZE):
            qb[i] = q[i]
        ref = refs[kk, 0] if shared_ref else refs[kk, rb]
        recorded = rec_every > 0 and k % rec_every == 0 and mode != TWIN
        if recorded:
            _record_reference_k(b, k // rec_every, ref, rec_p)
        if not _finite(q):
            _stop_k(b, k, Status.NON_FINITE, np.nan, e, outs)
            break
        R, Wm = _RW_k(_at3(q, Q_ETA0), axt)
        code, value = _state_verdict_k(True, Wm, cfg.singular_tol)
        if code != Status.COMPLETED:
            _stop_k(b, k, code, value, e, outs)
            break
        # the controller's tick (rotor speeds w, attitude error e, v; its state advanced); the last only measures
        clip = False
        if k < n_ticks:
            _, clip = _control_rw_k(q, ref, kpb, kib, kdb, kppb, kdpb, xib, lwb, cb, cfg.h, mass, g, J, A_pinv, j_r,
                                    dirs, axt, cfg.lo, cfg.hi, cfg.limit, alloc, w, e, v, R, Wm)
        else:
            e[0], e[1], e[2] = _attitude_error_t(q, ref, kppb, kdpb, mass, g, axt, R, Wm)
        stop, code, value = _detect_tick_k(b, k, n_ticks, _at3(e, 0), _deviation_t(e, mode, steady, kk), cfg, ec,
                                           env, max_err, mode)
        _keep_steady_k(e, mode, code, steady, kk)
        if recorded and code != Status.DIVERGED and code != Status.TWIN:
            _record_tick_k(b, k // rec_every, q, e, w, k < n_ticks, rec_e, rec_q, rec_w)
        if stop:
            _stop_k(b, k, code, value, e, outs)
            break
        if clip:
            clipped[b] += 1
        # MujocoPlant.step: a non-finite command marks the member diverged (not stepped)
        if diverged[b] or not _finite(w):
            diverged[b] = True
            continue
        bad, sat = _mj_step_k(w, dirs, k_f, spin, lumped, set_act, force_limit, nstep, fns[0], m_addr, d,
                              row[D_WARN], warn, wb, ctrl, act, qpos, qvel, force)
        if bad:
            diverged[b] = True
        sat_last[b] = sat
        if sat:
            clipped[b] += 1
    _call_mds(fns[2], m_addr, d, st_addr, spec)  # and back


@compiled_only(cache=True, error_model="numpy")
def _mj_step_k(w: np.ndarray, dirs: np.ndarray, k_f: float, spin: bool, lumped: bool, set_act: bool,
               force_limit: float, nstep: int, step_fn: int, m_addr: int, d: int, warn_addr: int, warn: np.ndarray,
               wb: np.ndarray, ctrl: np.ndarray, act: np.ndarray, qpos: np.ndarray, qvel: np.ndarray,
               force: np.ndarray) -> tuple[bool, bool]:
    """:meth:`plants.mujoco_plant.MujocoPlant.step` of one member for one tick, the rotor speeds ``w`` (n,) held:
    the controls (``k_f w^2`` and the servo commands; a lagged motor's filter state set to ``k_f w^2`` of the hinge
    speed), ``nstep`` calls of ``mj_step`` (``step_fn``) on the thread's ``mjData`` ``d``; (the simulation went bad:
    a watched warning counter rose or the state is not finite, a servo torque at its limit after the last step).

    Called once per tick from :func:`_mj_member_ticks`, a plain call (LLVM keeps it a call): beside ``nstep``
    ``mj_step`` calls it costs nothing measurable (issue 29: paper-x, 1 kHz, the compiled MuJoCo loop, one thread,
    medians of 6 alternating processes of 7 flights each: 1.00-1.05 x the steps per second of the kernel written
    out, within the load's noise).  ``inline="always"`` (numba's own inlining) measured the same but adds an
    ``NRT_decref`` per array per tick, so it is not asked for."""
    n = w.shape[0]
    nu = force.shape[0]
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
        wb[j] = _load_i32(warn_addr + 8 * warn[j] + 4)  # type: ignore[call-arg]
    for _ in range(nstep):
        _call_md(step_fn, m_addr, d)  # type: ignore[call-arg]
    bad = False
    for j in range(warn.shape[0]):
        if _load_i32(warn_addr + 8 * warn[j] + 4) > wb[j]:  # type: ignore[call-arg]
            bad = True
    if not (_finite(qpos) and _finite(qvel)):
        bad = True
    sat = False
    if force_limit < np.inf:
        for i in range(n, nu):
            if abs(force[i]) >= force_limit * (1.0 - 1e-9):
                sat = True
    return bad, sat


#: Status.COMPLETED and Status.EARLY as plain ints (numba's cache of a parallel loop that reads an IntEnum global
#: does not reload; kept as ints here as in fbl.kernels.loop)
_COMPLETED = int(Status.COMPLETED)
_EARLY = int(Status.EARLY)


@njit(cache=True, error_model="numpy", nogil=True)
def _mj_run_share(k0: int, n_ticks: int, refs: np.ndarray, state: LoopState, ax: np.ndarray, gains, veh, cfg, mj,
                  mj_twin, outs, share: FlightShare) -> None:
    """Advance the live flights ``share.lo .. share.hi - 1`` (and their twins) through ticks k0 .. k0 + len(refs) - 1
    on the ``mjData`` of row ``share.slot``, without the GIL: the threads of :func:`fbl.sim.fused.run_fused_mujoco`
    fly the shares of a block side by side (Python threads, not a numba ``prange``: a parallel loop compiled the
    whole loop a second time, 5-8 s of a first run's compilation, issue 30).

    ``state`` (:class:`~fbl.kernels.handover.LoopState`, ``x`` the last observations q), ``ax`` (3,) the Euler
    sequence's axes, ``gains`` (:class:`~fbl.kernels.handover.KernelGains`), ``veh``
    (:class:`~fbl.kernels.layout.VehicleArrays`), ``cfg`` (:class:`~fbl.kernels.handover.LoopConfig`), ``mj`` and
    ``mj_twin`` (:class:`~fbl.kernels.handover.MujocoHandover`, the twins' on their own state rows), ``outs``
    (:class:`~fbl.kernels.handover.MujocoOutputs`), ``share`` (:class:`~fbl.kernels.handover.FlightShare`)."""
    status = outs.status
    n_flights = share.n_flights
    zero = share.lo - share.lo  # the modes as run-time int64 (not Literal[int]): one compiled copy of the tick
    for p in range(share.lo, share.hi):
        # flight p alone, or after its twin n_flights + p (on the state rows of mj_twin), as
        # fbl.kernels.loop._run_pair (written out here: a kernel between this one and the member's ticks would
        # compile and optimise the whole loop once more on a first run, issue 30)
        steady = np.full((refs.shape[0], 3), np.nan)
        if n_flights == state.x.shape[0]:
            if status[p] == _COMPLETED:
                _mj_member_ticks(p, share.slot, k0, n_ticks, refs, state, ax, gains, veh, cfg, mj, outs, RAW + zero,
                                 steady)
            continue
        t = n_flights + p
        if status[t] == _COMPLETED:
            _mj_member_ticks(t, share.slot, k0, n_ticks, refs, state, ax, gains, veh, cfg, mj_twin, outs, TWIN + zero,
                             steady)
        if status[p] == _COMPLETED:
            _mj_member_ticks(p, share.slot, k0, n_ticks, refs, state, ax, gains, veh, cfg, mj, outs, PAIRED + zero,
                             steady)
        if status[p] != _COMPLETED and status[t] == _COMPLETED:
            status[t] = _EARLY
