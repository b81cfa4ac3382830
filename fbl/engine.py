"""The fused closed loop: controller, analytic plant and detector in one numba kernel.

:func:`fbl.simulation.fly` uses it automatically when the plant is an
:class:`~plants.analytic.AnalyticPlant` and every compensation is built in, and
nothing per tick is recorded.  It runs the same per-vehicle kernels as the
step-by-step loop (:func:`fbl.controller._control_k`,
:func:`fbl.integrators._model_step_k`, the conversions of :mod:`fbl.models`) in
the same order, so the two paths give bit-identical results; it only removes
the Python work between ticks and spreads the batch over the cores
(``numba.prange``).  The reference is tabulated block by block (``block``
ticks at a time), so memory stays bounded whatever the horizon.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from fbl.controller import _command_k, _control_k
from fbl.integrators import _model_step_k
from fbl.kinematics import _det3_k, _W_k, _wrap_k
from fbl.models import _from_generalized_k, _to_generalized_k

__all__ = ["run_fused", "STATUS"]

#: status codes of the kernel -> FlightResult.status strings
STATUS = {0: "completed", 1: "non-finite state", 2: "singular attitude", 3: "diverged"}


@njit(cache=True, error_model="numpy", parallel=True)
def _run_block(k0: int, n_ticks: int, refs: np.ndarray, x: np.ndarray, xi: np.ndarray, last_w: np.ndarray,
               status: np.ndarray, stop_tick: np.ndarray, stop_value: np.ndarray,
               kp: np.ndarray, ki: np.ndarray, kd: np.ndarray, kp_pos: np.ndarray, kd_pos: np.ndarray,
               comp: np.ndarray, h: float, nsub: int, method: int, model: int, mass: float, g: float,
               J: np.ndarray, A: np.ndarray, A_pinv: np.ndarray, j_r: float, dirs: np.ndarray, ax: np.ndarray,
               lo: float, hi: float, limit: bool, singular_tol: float, error_bound: float, tpw: int,
               env: np.ndarray, max_err: np.ndarray, final_err: np.ndarray, clipped: np.ndarray) -> None:
    """Advance every live member through ticks k0 .. k0 + len(refs) - 1 (tick n_ticks only measures)."""
    nb = refs.shape[0]
    shared_ref = refs.shape[1] == 1
    n = last_w.shape[1]
    for b in prange(x.shape[0]):
        if status[b] != 0:
            continue
        w = np.empty(n)
        e = np.empty(3)
        v = np.empty(3)
        hs = h / nsub
        for kk in range(nb):
            k = k0 + kk
            q = _to_generalized_k(model, x[b], ax)
            ref = refs[kk, 0] if shared_ref else refs[kk, b]
            finite = True
            for i in range(12):
                if not np.isfinite(q[i]):
                    finite = False
            if not finite:
                status[b], stop_tick[b] = 1, k
                break
            det = abs(_det3_k(_W_k(q[6:9].copy(), ax)))
            if det < singular_tol:
                status[b], stop_tick[b], stop_value[b] = 2, k, det
                break
            if k < n_ticks:
                _, clip = _control_k(q, ref, kp[b], ki[b], kd[b], kp_pos[b], kd_pos[b], xi[b], last_w[b],
                                     comp[b], h, mass, g, J, A_pinv, j_r, dirs, ax, lo, hi, limit, w, e, v)
            else:
                d = _command_k(q, ref, kp_pos[b], kd_pos[b], mass, g, ax)
                for i in range(3):
                    e[i] = _wrap_k(d[1 + i] - q[6 + i])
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
            if k == n_ticks:
                final_err[b] = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
                break
            if clip:
                clipped[b] += 1
            xb = x[b].copy()
            for _ in range(nsub):
                xb = _model_step_k(method, model, xb, w, hs, mass, g, J, A, j_r, dirs, ax)
            x[b] = xb


def _from_q(model: int, q0: np.ndarray, ax: np.ndarray) -> np.ndarray:
    return np.stack([_from_generalized_k(model, np.ascontiguousarray(q), ax) for q in q0])


def run_fused(plant, controller, trajectory, n_ticks: int, q0: np.ndarray, detector, block: int = 1000,
              progress: object | None = None) -> dict:
    """Run the whole flight in the fused kernel; returns the arrays :func:`fbl.simulation.fly` summarises."""
    from fbl import integrators
    from fbl import kinematics as kin
    from plants.analytic import substeps

    veh = controller.vehicle
    B = controller.batch_size
    h = controller.period
    nsub = substeps(h, plant.step_size)
    model = plant.model.model_id
    ax = kin.axes(controller.sequence)
    x = _from_q(model, np.asarray(q0, dtype=float), ax)
    controller.reset()
    xi, last_w = controller.xi, controller._last_w
    tpw = max(1, int(round(detector.window / h)))
    n_windows = max(1, -(-n_ticks // tpw))
    env = np.full((B, 3, n_windows), np.nan)
    status = np.zeros(B, np.int64)
    stop_tick = np.full(B, n_ticks, np.int64)
    stop_value = np.zeros(B)
    max_err = np.zeros(B)
    final_err = np.full(B, np.nan)
    clipped = np.zeros(B, np.int64)
    lo, hi = controller.speed_limits if controller.speed_limits is not None else (0.0, np.inf)
    gains = controller._full_gains
    args = (gains, controller._comp_id, h, nsub, integrators.METHOD_ID[plant.integrator], model, veh.mass,
            veh.gravity, np.ascontiguousarray(veh.inertia), np.ascontiguousarray(veh.allocation),
            np.ascontiguousarray(veh._allocation_pinv), veh.rotor_inertia, np.ascontiguousarray(veh.rotor_directions),
            ax, lo, hi, controller.speed_limits is not None, kin.SINGULAR_TOL, detector.error_bound, tpw)
    for k0 in range(0, n_ticks + 1, block):
        ks = range(k0, min(k0 + block, n_ticks + 1))
        refs = np.ascontiguousarray(np.stack([trajectory(k * h).packed() for k in ks]))
        _run_block(k0, n_ticks, refs, x, xi, last_w, status, stop_tick, stop_value, *args[0], *args[1:],
                   env, max_err, final_err, clipped)
        if progress is not None:
            progress.update(min(len(ks), n_ticks - k0))
        if np.all(status != 0):
            break
    plant.x = x
    plant.time = n_ticks * h
    return {"status": status, "stop_tick": stop_tick, "stop_value": stop_value, "envelope": env,
            "max_error": max_err, "final_error": final_err, "clipped": clipped, "tpw": tpw, "x": x}
