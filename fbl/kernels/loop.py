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

from fbl.kernels.algebra import _at3, _det3_k, _m3
from fbl.kernels.control import _command_rw_k, _control_rw_k
from fbl.kernels.detector import _early_k
from fbl.kernels.dynamics import _to_generalized_rw_t
from fbl.kernels.euler import _RW_k, _wrap_k
from fbl.kernels.handover import (
    ActuatorConstants,
    EarlyConstants,
    LoopConfig,
    LoopOutputs,
    MethodId,
    ModelId,
    RotorConfig,
    Status,
)
from fbl.kernels.integrate import _advance_rw_into_k
from fbl.kernels.layout import Q_ETA0, REF_P0, STATE_SIZE, X_ETA0
from fbl.kernels.rotors import _advance_rotor_k


@njit(cache=True, error_model="numpy")
def _finite12(q) -> bool:
    ok = True
    for i in range(STATE_SIZE):
        ok = ok and np.isfinite(q[i])
    return ok


@njit(cache=True, error_model="numpy", inline="always")
def _actuator_t(cfg: LoopConfig) -> ActuatorConstants:
    """The allocation constants of the loop's configuration."""
    return ActuatorConstants(cfg.mode, cfg.a_r, cfg.gamma, cfg.b, cfg.k_m)


@njit(cache=True, error_model="numpy", inline="always")
def _early_t(cfg: LoopConfig) -> EarlyConstants:
    """The early-verdict constants of the loop's configuration."""
    return EarlyConstants(cfg.early, cfg.n_min, cfg.decay, cfg.margin, cfg.z, cfg.fit_from, cfg.floor, cfg.amplitude,
                          cfg.sigma_tol)


@njit(cache=True, error_model="numpy", inline="always")
def _record_reference_k(b: int, k: int, ref: np.ndarray, cfg: LoopConfig, outs) -> None:
    """Record member b's reference position on tick k (also on the tick it stops) where records are kept."""
    if cfg.record_every > 0 and k % cfg.record_every == 0:
        for i in range(3):
            outs.rec_p[k // cfg.record_every, b, i] = ref[REF_P0 + i]


@njit(cache=True, error_model="numpy", inline="always")
def _stopped_on_state_k(b: int, k: int, finite: bool, Wm, cfg: LoopConfig, outs) -> bool:
    """Stop member b on tick k if its state is not finite or its attitude singular (|det W| < tol, eq. 10)."""
    if not finite:
        outs.status[b], outs.stop_tick[b] = Status.NON_FINITE, k
        return True
    det = abs(_det3_k(Wm))
    if det < cfg.singular_tol:
        outs.status[b], outs.stop_tick[b], outs.stop_value[b] = Status.SINGULAR, k, det
        return True
    return False


@njit(cache=True, error_model="numpy", inline="always")
def _control_tick_k(k: int, n_ticks: int, q, ref: np.ndarray, gb, xib: np.ndarray, lwb: np.ndarray, cb: int,
                    cfg: LoopConfig, veh, dirs: np.ndarray, axt, w: np.ndarray, e: np.ndarray, v: np.ndarray, R,
                    Wm) -> bool:
    """The controller's tick k of one member (rotor speeds w, attitude error e, v; its state advanced);
    tick ``n_ticks`` only measures e.  Returns whether the rotor speeds were clipped."""
    kpb, kib, kdb, kppb, kdpb = gb
    if k < n_ticks:
        _, clip = _control_rw_k(q, ref, kpb, kib, kdb, kppb, kdpb, xib, lwb, cb, cfg.h, veh.mass, veh.gravity,
                                veh.J, veh.A_pinv, veh.j_r, dirs, axt, cfg.lo, cfg.hi, cfg.limit, _actuator_t(cfg), w,
                                e, v, R, Wm)
        return clip
    eta_d = _command_rw_k(q, ref, kppb, kdpb, veh.mass, veh.gravity, axt, R, Wm)[2]
    for i in range(3):
        e[i] = _wrap_k(eta_d[i] - q[Q_ETA0 + i])
    return False


@njit(cache=True, error_model="numpy", inline="always")
def _detect_tick_k(b: int, k: int, n_ticks: int, q, e: np.ndarray, w: np.ndarray, cfg: LoopConfig, outs) -> bool:
    """The detector's tick k of member b (error bound, envelope, records, the end, the early rule); returns
    whether the member stops here (its status and stop tick written)."""
    err = 0.0
    for i in range(3):
        err = max(err, abs(e[i]))
    if not err <= cfg.error_bound:
        outs.status[b], outs.stop_tick[b], outs.stop_value[b] = Status.DIVERGED, k, err
        return True
    tpw = cfg.ticks_per_window
    env = outs.envelope
    win = k // tpw
    if win < env.shape[2]:
        for i in range(3):
            a = abs(e[i])
            cur = env[b, i, win]
            env[b, i, win] = a if np.isnan(cur) else max(cur, a)
    outs.max_error[b] = max(outs.max_error[b], err)
    rec_every = cfg.record_every
    if rec_every > 0 and k % rec_every == 0:  # the recorded series, as the step-by-step loop keeps them
        r = k // rec_every
        for i in range(3):
            outs.rec_e[r, b, i] = e[i]
        for i in range(STATE_SIZE):
            outs.rec_q[r, b, i] = q[i]
        if k < n_ticks:
            for i in range(w.shape[0]):
                outs.rec_w[r, b, i] = w[i]
    if k == n_ticks:
        outs.final_error[b] = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        return True
    if cfg.early and (k + 1) % tpw == 0 and (k + 1) // tpw <= env.shape[2]:
        if _early_k(env[b], (k + 1) // tpw, cfg.h * tpw, _early_t(cfg)) != 0:  # the verdict is certain: stop here
            outs.status[b], outs.stop_tick[b] = Status.EARLY, k
            outs.final_error[b] = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            return True
    return False


@njit(cache=True, error_model="numpy", inline="always")
def _member_ticks(b: int, k0: int, n_ticks: int, refs: np.ndarray, x: np.ndarray, xi: np.ndarray,
                  last_w: np.ndarray, comp: np.ndarray, dirs: np.ndarray, ax, method: int, model: int,
                  gains, veh, cfg: LoopConfig, rot: RotorConfig, outs: LoopOutputs) -> None:
    """Advance live member b through ticks k0 .. k0 + len(refs) - 1 (tick n_ticks only measures).

    ``gains`` (:class:`~fbl.kernels.handover.KernelGains`), each (B, 3); ``veh`` the vehicle
    (:class:`~fbl.kernels.layout.VehicleArrays`); ``cfg`` the loop's scalars
    (:class:`~fbl.kernels.handover.LoopConfig`); ``outs`` (:class:`~fbl.kernels.handover.LoopOutputs`) written
    for member b.  ``rot`` (:class:`~fbl.kernels.handover.RotorConfig`): with ``rot.rotors`` the plant is the
    analytic plant with rotor dynamics (x (B, 12 + n), advanced by :func:`fbl.kernels.rotors._advance_rotor_k`;
    a tick whose servo torque hit ``u_max`` counts as clipped, as :meth:`plants.rotors.RotorPlant.step`
    reports it), else the model ``model`` (x (B, 12)).
    """
    kp, ki, kd, kp_pos, kd_pos = gains
    nb = refs.shape[0]
    shared_ref = refs.shape[1] == 1
    n = last_w.shape[1]
    axt = (ax[0], ax[1], ax[2])
    nsub = cfg.substeps
    hs = cfg.h / nsub
    # per member, once per block: scratch and the member's gains; the ticks allocate nothing
    w = np.empty(n)
    e = np.empty(3)
    v = np.empty(3)
    xb, xib, lwb = x[b], xi[b], last_w[b]
    gb = (_at3(kp[b], 0), _at3(ki[b], 0), _at3(kd[b], 0), _at3(kp_pos[b], 0), _at3(kd_pos[b], 0))
    cb = comp[b]
    Jt, Jat = _m3(veh.J), _m3(rot.Ja)
    kbuf = np.zeros((4, xb.shape[0] + 1))
    xs = np.empty(xb.shape[0])
    w_sim = np.empty(n)
    for kk in range(nb):
        k = k0 + kk
        # R and W of the attitude once per tick, shared by the observation, the detector and the controller
        R, Wm = _RW_k(_at3(xb, X_ETA0), axt)
        q = _to_generalized_rw_t(model, xb, R, Wm, axt)
        ref = refs[kk, 0] if shared_ref else refs[kk, b]
        _record_reference_k(b, k, ref, cfg, outs)
        if _stopped_on_state_k(b, k, _finite12(q), Wm, cfg, outs):
            break
        clip = _control_tick_k(k, n_ticks, q, ref, gb, xib, lwb, cb, cfg, veh, dirs, axt, w, e, v, R, Wm)
        if _detect_tick_k(b, k, n_ticks, q, e, w, cfg, outs):
            break
        if clip:
            outs.clipped[b] += 1
        if rot.rotors:
            if _advance_rotor_k(method, xb, w, hs, nsub, rot.ideal, veh.mass, veh.gravity, Jt, Jat, veh.A, veh.j_r,
                                dirs, rot.tau_r, rot.u_max, axt, kbuf, xs, w_sim):
                outs.clipped[b] += 1
        else:
            _advance_rw_into_k(method, model, xb, R, Wm, w, hs, nsub, veh.mass, veh.gravity, veh.J, veh.A, veh.j_r,
                               dirs, axt)


@njit(cache=True, error_model="numpy")
def _run_member(b: int, k0: int, n_ticks: int, refs: np.ndarray, x: np.ndarray, xi: np.ndarray,
                last_w: np.ndarray, comp: np.ndarray, dirs: np.ndarray, ax: np.ndarray, method: int, model: int,
                gains, veh, cfg, rot, outs) -> None:
    """:func:`_member_ticks`; the default (RK4 on the N-E plant) gets its own compiled copy of the loop, with
    the tableau and the model known at compile time.  Anything else runs the generic copy of the same code."""
    rk4, ne = MethodId.RK4, ModelId.NE
    if method == rk4 and model == ne and ax[0] == 2 and ax[1] == 1 and ax[2] == 0:
        _member_ticks(b, k0, n_ticks, refs, x, xi, last_w, comp, dirs, (2, 1, 0), 2, 0, gains, veh, cfg, rot, outs)
    elif method == rk4 and model == ne:
        _member_ticks(b, k0, n_ticks, refs, x, xi, last_w, comp, dirs, ax, 2, 0, gains, veh, cfg, rot, outs)
    else:
        _member_ticks(b, k0, n_ticks, refs, x, xi, last_w, comp, dirs, ax, method, model, gains, veh, cfg, rot,
                      outs)


#: Status.COMPLETED as a plain int: the parallel loops' prange bodies read no enum (numba's cache of a
#: parfor that reads an IntEnum global does not reload)
_COMPLETED = int(Status.COMPLETED)

@njit(cache=True, error_model="numpy", parallel=True)
def _run_block(k0: int, n_ticks: int, refs: np.ndarray, x: np.ndarray, xi: np.ndarray, last_w: np.ndarray,
               comp: np.ndarray, dirs: np.ndarray, ax: np.ndarray, method: int, model: int, gains, veh, cfg, rot,
               outs) -> None:
    """Advance every live member through ticks k0 .. k0 + len(refs) - 1, in parallel over the members."""
    status = outs.status
    for b in prange(x.shape[0]):
        if status[b] == _COMPLETED:
            _run_member(b, k0, n_ticks, refs, x, xi, last_w, comp, dirs, ax, method, model, gains, veh, cfg, rot,
                        outs)


@njit(cache=True, error_model="numpy")
def _run_block_serial(k0: int, n_ticks: int, refs: np.ndarray, x: np.ndarray, xi: np.ndarray, last_w: np.ndarray,
                      comp: np.ndarray, dirs: np.ndarray, ax: np.ndarray, method: int, model: int, gains, veh, cfg,
                      rot, outs) -> None:
    """:func:`_run_block` in the calling thread (one member: no hand-over to a worker thread per block)."""
    status = outs.status
    for b in range(x.shape[0]):
        if status[b] == _COMPLETED:
            _run_member(b, k0, n_ticks, refs, x, xi, last_w, comp, dirs, ax, method, model, gains, veh, cfg, rot,
                        outs)
