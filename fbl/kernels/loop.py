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
    KernelGains,
    LoopConfig,
    LoopOutputs,
    LoopState,
    MethodId,
    ModelId,
    PlantModel,
    RotorConfig,
    Status,
)
from fbl.kernels.integrate import _advance_rw_into_k
from fbl.kernels.jit import compiled_only
from fbl.kernels.layout import Q_ETA0, REF_P0, STATE_SIZE, X_ETA0
from fbl.kernels.rotors import _advance_rotor_k


@compiled_only(cache=True, error_model="numpy")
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
def _record_reference_k(b: int, r: int, ref: np.ndarray, rec_p: np.ndarray) -> None:
    """Record member b's reference position in record r (also on the tick it stops)."""
    for i in range(3):
        rec_p[r, b, i] = ref[REF_P0 + i]


@njit(cache=True, error_model="numpy", inline="always")
def _state_verdict_k(finite: bool, Wm, singular_tol: float):
    """(status, value) of a member's state on a tick: ``NON_FINITE`` if it is not finite, ``SINGULAR`` (with
    |det W|) if its attitude is singular (|det W| < singular_tol, eq. 10), else ``COMPLETED`` (fly on)."""
    if not finite:
        return Status.NON_FINITE, np.nan
    det = abs(_det3_k(Wm))
    if det < singular_tol:
        return Status.SINGULAR, det
    return Status.COMPLETED, np.nan


@njit(cache=True, error_model="numpy", inline="always")
def _attitude_error_t(q, ref: np.ndarray, kp_pos, kd_pos, mass: float, g: float, axt, R, Wm):
    """The attitude error e_eta = wrap(eta_d - eta) [rad] (3-tuple) of state q against reference ref, the
    outer loop's desired attitude (:func:`fbl.kernels.control._command_rw_k`) without the inner loop: what the
    last tick, which only measures, records."""
    eta_d = _command_rw_k(q, ref, kp_pos, kd_pos, mass, g, axt, R, Wm)[2]
    return (_wrap_k(eta_d[0] - q[Q_ETA0]), _wrap_k(eta_d[1] - q[Q_ETA0 + 1]), _wrap_k(eta_d[2] - q[Q_ETA0 + 2]))


#: how a member of a fused loop is judged (``mode`` of :func:`_member_ticks`): on its own tracking error (no twin),
#: as the unkicked twin of a flight (it writes its attitude error, the steady response, for the flight), or as a
#: flight judged on its deviation from its twin (fbl.sim.detector)
RAW, TWIN, PAIRED = 0, 1, 2


@njit(cache=True, error_model="numpy", inline="always")
def _detect_tick_k(b: int, k: int, n_ticks: int, e, d, cfg: LoopConfig, ec: EarlyConstants, env: np.ndarray,
                   max_err: np.ndarray, mode: int):
    """The detector's tick k of member b, its attitude error e (3-tuple) [rad] and the deviation d (3-tuple) [rad]
    the envelope is taken of (e itself for a member flown alone or a twin; e minus its twin's for a paired flight,
    NaN where the twin has stopped): the error bound on e, the twin's stop, the envelope, the end of the horizon
    and the early rule (not for a twin).  Returns (stop, status, value): whether the member stops here, and how
    (``COMPLETED`` at the horizon's end, ``DIVERGED`` with its error [rad], ``TWIN``, ``EARLY``), for
    :func:`_stop_k`."""
    err = 0.0
    for i in range(3):
        err = max(err, abs(e[i]))
    if not err <= cfg.error_bound:
        return True, Status.DIVERGED, err
    if mode == PAIRED and np.isnan(d[0]):  # its twin stopped: the flight has no steady response to be judged by
        return True, Status.TWIN, np.nan
    tpw = cfg.ticks_per_window
    win = k // tpw
    if win < env.shape[2]:
        for i in range(3):
            a = abs(d[i])
            cur = env[b, i, win]
            env[b, i, win] = a if np.isnan(cur) else max(cur, a)
    max_err[b] = max(max_err[b], err)
    if k == n_ticks:
        return True, Status.COMPLETED, np.nan
    if cfg.early and mode != TWIN and (k + 1) % tpw == 0 and (k + 1) // tpw <= env.shape[2]:
        if _early_k(env[b], (k + 1) // tpw, cfg.h * tpw, ec) != 0:  # the verdict is certain: stop here
            return True, Status.EARLY, np.nan
    return False, Status.COMPLETED, np.nan


@njit(cache=True, error_model="numpy", inline="always")
def _deviation_t(e: np.ndarray, mode: int, steady: np.ndarray, kk: int):
    """The deviation (3-tuple) [rad] a member's envelope is taken of: e, or (``PAIRED``) e minus its twin's
    attitude error at the block's tick kk (``steady[kk]``, NaN once the twin stopped)."""
    if mode == PAIRED:
        return (e[0] - steady[kk, 0], e[1] - steady[kk, 1], e[2] - steady[kk, 2])
    return (e[0], e[1], e[2])


@njit(cache=True, error_model="numpy", inline="always")
def _keep_steady_k(e: np.ndarray, mode: int, code: int, steady: np.ndarray, kk: int) -> None:
    """A twin (``TWIN``) writes its attitude error of the block's tick kk for its flight, unless it stopped there
    (its row stays NaN: the flight stops at the same tick)."""
    if mode == TWIN and code != Status.DIVERGED:
        for i in range(3):
            steady[kk, i] = e[i]


@njit(cache=True, error_model="numpy", inline="always")
def _record_tick_k(b: int, r: int, q, e: np.ndarray, w: np.ndarray, with_w: bool, rec_e: np.ndarray,
                   rec_q: np.ndarray, rec_w: np.ndarray) -> None:
    """Record member b's e_eta, q and (``with_w``: not on the last tick, which only measures) its commanded
    rotor speeds in record r, as the step-by-step loop keeps them."""
    for i in range(3):
        rec_e[r, b, i] = e[i]
    for i in range(STATE_SIZE):
        rec_q[r, b, i] = q[i]
    if with_w:
        for i in range(w.shape[0]):
            rec_w[r, b, i] = w[i]


@njit(cache=True, error_model="numpy", inline="always")
def _stop_k(b: int, k: int, status_b: int, value: float, e: np.ndarray, outs) -> None:
    """Write down how member b stopped on tick k: its status and stop tick (a completed horizon keeps
    ``COMPLETED`` and no stop tick), the |det W| or error that stopped it, the final error of a run that
    completed (at the horizon's end or decided early)."""
    if status_b != Status.COMPLETED:
        outs.status[b], outs.stop_tick[b] = status_b, k
    if status_b == Status.SINGULAR or status_b == Status.DIVERGED:
        outs.stop_value[b] = value
    if status_b == Status.COMPLETED or status_b == Status.EARLY:
        outs.final_error[b] = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])


@compiled_only(cache=True, error_model="numpy")
def _member_ticks(b: int, k0: int, n_ticks: int, refs: np.ndarray, state: LoopState, ax, method: int, model: int,
                  gains: KernelGains, veh, cfg: LoopConfig, rot: RotorConfig, outs: LoopOutputs, mode: int,
                  steady: np.ndarray) -> None:
    """Advance live member b through ticks k0 .. k0 + len(refs) - 1 (tick n_ticks only measures).

    ``mode`` (:data:`RAW`, :data:`TWIN`, :data:`PAIRED`) and ``steady`` (len(refs), 3): how the member is judged
    (:func:`_detect_tick_k`); a twin writes its attitude errors into ``steady``, its flight reads them there, and
    a twin records nothing (``outs``' records are the flights').

    ``state`` (:class:`~fbl.kernels.handover.LoopState`) the plant's state ``x``, the integral state and the last
    rotor speeds, advanced in place for member b; ``ax``, ``method``, ``model`` those of
    :class:`~fbl.kernels.handover.PlantModel`, loose (the default copy passes them as literals);
    ``gains`` (:class:`~fbl.kernels.handover.KernelGains`), each (B, 3), and the compensation codes; ``veh`` the
    vehicle (:class:`~fbl.kernels.layout.VehicleArrays`, its spin directions too); ``cfg`` the loop's scalars
    (:class:`~fbl.kernels.handover.LoopConfig`); ``outs`` (:class:`~fbl.kernels.handover.LoopOutputs`) written
    for member b.  ``rot`` (:class:`~fbl.kernels.handover.RotorConfig`): with ``rot.rotors`` the plant is the
    analytic plant with rotor dynamics (x (B, 12 + n), advanced by :func:`fbl.kernels.rotors._advance_rotor_k`;
    a tick whose servo torque hit ``u_max`` counts as clipped, as :meth:`plants.rotors.RotorPlant.step`
    reports it), else the model ``model`` (x (B, 12)).
    """
    x, xi, last_w = state.x, state.xi, state.last_w
    kp, ki, kd, kp_pos, kd_pos, comp = gains.kp, gains.ki, gains.kd, gains.kp_pos, gains.kd_pos, gains.comp
    dirs = veh.dirs
    nb = refs.shape[0]
    shared_ref = refs.shape[1] == 1
    rb = b % refs.shape[1]  # the member's reference: a twin (b >= the flights) flies its flight's
    n = last_w.shape[1]
    axt = (ax[0], ax[1], ax[2])
    nsub = cfg.substeps
    hs = cfg.h / nsub
    # per member, once per block: scratch and the member's gains; the ticks allocate nothing
    w = np.empty(n)
    e = np.empty(3)
    v = np.empty(3)
    xb, xib, lwb = x[b], xi[b], last_w[b]
    kpb, kib, kdb, kppb, kdpb = _at3(kp[b], 0), _at3(ki[b], 0), _at3(kd[b], 0), _at3(kp_pos[b], 0), _at3(kd_pos[b], 0)
    cb = comp[b]
    Jt, Jat = _m3(veh.J), _m3(rot.Ja)
    kbuf = np.zeros((4, xb.shape[0] + 1))
    xs = np.empty(xb.shape[0])
    w_sim = np.empty(n)
    # the arrays the ticks write and read, out of their tuples once per block: numba reference-counts every
    # array handed to an inlined helper, alone or inside a tuple, so per tick the helpers take scalars and
    # tuples, and arrays only where they write (handing on the tuples each tick cost the loop about 15 %); so
    # the controller-and-detector tick below is written out here and in fbl.kernels.mujoco_loop, not one helper
    env, max_err, clipped = outs.envelope, outs.max_error, outs.clipped
    rec_e, rec_q, rec_p, rec_w = outs.rec_e, outs.rec_q, outs.rec_p, outs.rec_w
    J, A, A_pinv, mass, g, j_r = veh.J, veh.A, veh.A_pinv, veh.mass, veh.gravity, veh.j_r
    alloc, ec = _actuator_t(cfg), _early_t(cfg)
    rec_every = cfg.record_every
    for kk in range(nb):
        k = k0 + kk
        # R and W of the attitude once per tick, shared by the observation, the detector and the controller
        R, Wm = _RW_k(_at3(xb, X_ETA0), axt)
        q = _to_generalized_rw_t(model, xb, R, Wm, axt)
        ref = refs[kk, 0] if shared_ref else refs[kk, rb]
        recorded = rec_every > 0 and k % rec_every == 0 and mode != TWIN
        if recorded:
            _record_reference_k(b, k // rec_every, ref, rec_p)
        code, value = _state_verdict_k(_finite12(q), Wm, cfg.singular_tol)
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
        if rot.rotors:
            if _advance_rotor_k(method, xb, w, hs, nsub, rot.ideal, mass, g, Jt, Jat, A, j_r, dirs, rot.tau_r,
                                rot.u_max, axt, kbuf, xs, w_sim):
                clipped[b] += 1
        else:
            _advance_rw_into_k(method, model, xb, R, Wm, w, hs, nsub, mass, g, J, A, j_r, dirs, axt)


@compiled_only(cache=True, error_model="numpy")
def _run_pair(p: int, n_flights: int, k0: int, n_ticks: int, refs: np.ndarray, state: LoopState,
              ax: np.ndarray | tuple[int, int, int], method: int, model: int, gains, veh, cfg, rot, outs) -> None:
    """Flight p through the block: alone (``n_flights`` = the batch: no twins), or after its twin
    ``n_flights + p`` (the batch is the flights, then their twins), judged on its deviation from it; a twin
    whose flight stopped stops too."""
    status = outs.status
    nb = refs.shape[0]
    steady = np.full((nb, 3), np.nan)
    # the modes as run-time integers (int64, not numba's Literal[int] of a constant): numba would compile a copy
    # of the whole loop for each literal value
    zero = p - p
    mode = RAW + zero
    if n_flights == state.x.shape[0]:
        if status[p] == _COMPLETED:
            _member_ticks(p, k0, n_ticks, refs, state, ax, method, model, gains, veh, cfg, rot, outs, mode, steady)
        return
    t = n_flights + p
    mode = TWIN + zero
    if status[t] == _COMPLETED:
        _member_ticks(t, k0, n_ticks, refs, state, ax, method, model, gains, veh, cfg, rot, outs, mode, steady)
    mode = PAIRED + zero
    if status[p] == _COMPLETED:
        _member_ticks(p, k0, n_ticks, refs, state, ax, method, model, gains, veh, cfg, rot, outs, mode, steady)
    if status[p] != _COMPLETED and status[t] == _COMPLETED:
        status[t] = _EARLY


#: Status.COMPLETED and Status.EARLY as plain ints: the parallel loops' prange bodies read no enum (numba's
#: cache of a parfor that reads an IntEnum global does not reload)
_COMPLETED = int(Status.COMPLETED)
_EARLY = int(Status.EARLY)


@njit(cache=True, error_model="numpy", parallel=True)
def _run_block(k0: int, n_ticks: int, refs: np.ndarray, state: LoopState, plant_model: PlantModel, gains, veh, cfg,
               rot, outs, n_flights: int) -> None:
    """Advance every live flight (and its twin) through ticks k0 .. k0 + len(refs) - 1, in parallel over the
    flights (:func:`_run_pair`).

    ``state`` (:class:`~fbl.kernels.handover.LoopState`), ``plant_model``
    (:class:`~fbl.kernels.handover.PlantModel`), ``gains`` (:class:`~fbl.kernels.handover.KernelGains`), ``veh``
    (:class:`~fbl.kernels.layout.VehicleArrays`), ``cfg`` (:class:`~fbl.kernels.handover.LoopConfig`), ``rot``
    (:class:`~fbl.kernels.handover.RotorConfig`), ``outs`` (:class:`~fbl.kernels.handover.LoopOutputs`);
    ``n_flights`` the flights (the batch, or its first half when their twins follow)."""
    # the plant model opened here, not in the parallel loop's body (which takes no tuple field)
    ax, method, model = plant_model.ax, plant_model.method, plant_model.model
    for p in prange(n_flights):
        # p as int64 (int(p) stays unsigned): the parfor makes its index unsigned, which compiles the loop twice
        _run_pair(np.int64(p), n_flights, k0, n_ticks, refs, state, ax, method, model, gains, veh, cfg, rot, outs)


@njit(cache=True, error_model="numpy")
def _run_block_serial(k0: int, n_ticks: int, refs: np.ndarray, state: LoopState, plant_model: PlantModel, gains, veh,
                      cfg, rot, outs, n_flights: int) -> None:
    """:func:`_run_block` in the calling thread (one flight: no hand-over to a worker thread per block)."""
    ax, method, model = plant_model.ax, plant_model.method, plant_model.model
    for p in range(n_flights):
        _run_pair(p, n_flights, k0, n_ticks, refs, state, ax, method, model, gains, veh, cfg, rot, outs)


# The default, RK4 with the N-E model (or the rotor plant, which passes model 0) and the ZYX sequence, gets its own
# compiled copy of the loop with the tableau, the model and the axes as compile-time constants (literals): about
# twice the generic copy's speed.  Each copy is compiled when a flight first needs it (fbl.sim.fused.block_kernel
# picks it), so a command that flies the default never compiles the generic copy, and the reverse.


@compiled_only(cache=True, error_model="numpy")
def _run_pair_default(p: int, n_flights: int, k0: int, n_ticks: int, refs: np.ndarray, state: LoopState, gains, veh,
                      cfg, rot, outs) -> None:
    """:func:`_run_pair` with RK4, model 0 and ZYX as literals (here, not in the parallel loop's body: the parfor
    hands its body's constants over as run-time arguments, which would compile the generic copy instead; and
    loose, not in a :class:`~fbl.kernels.handover.PlantModel`: numba types a named tuple's fields built of
    constants as plain integers, not literals)."""
    _run_pair(p, n_flights, k0, n_ticks, refs, state, (2, 1, 0), 2, 0, gains, veh, cfg, rot, outs)


@njit(cache=True, error_model="numpy", parallel=True)
def _run_block_default(k0: int, n_ticks: int, refs: np.ndarray, state: LoopState, plant_model: PlantModel, gains,
                       veh, cfg, rot, outs, n_flights: int) -> None:
    """:func:`_run_block` for RK4, model 0 and ZYX (``plant_model`` must be those; the copy does not read it)."""
    for p in prange(n_flights):
        _run_pair_default(np.int64(p), n_flights, k0, n_ticks, refs, state, gains, veh, cfg, rot, outs)


@njit(cache=True, error_model="numpy")
def _run_block_default_serial(k0: int, n_ticks: int, refs: np.ndarray, state: LoopState, plant_model: PlantModel,
                              gains, veh, cfg, rot, outs, n_flights: int) -> None:
    """:func:`_run_block_default` in the calling thread."""
    for p in range(n_flights):
        _run_pair_default(p, n_flights, k0, n_ticks, refs, state, gains, veh, cfg, rot, outs)


def block_kernel(method: int, model: int, ax: np.ndarray, n_flights: int):
    """The block kernel that flies a fused loop of ``n_flights`` flights with integrator ``method``, model
    ``model`` and axes ``ax``: the default's own copy (RK4, model 0, ZYX) or the generic one, in parallel over
    the flights, or in the calling thread for one flight (a worker's wake-up per block costs more)."""
    default = method == MethodId.RK4 and model == ModelId.NE and tuple(int(a) for a in ax) == (2, 1, 0)
    if default:
        return _run_block_default_serial if n_flights == 1 else _run_block_default
    return _run_block_serial if n_flights == 1 else _run_block
