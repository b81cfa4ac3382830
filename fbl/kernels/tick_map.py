"""The sampled closed loop's tick map in the linear engines' coordinates, and passes of it along a reference.

One control tick of controller + analytic plant (with or without rotor states) for one member, from the tick-map
coordinates ``y`` at the start of a tick to those at its end (:class:`fbl.analysis.linear_engine.BatchTick` names
them: position and velocity errors in the reference's heading frame, eta with ``eta_2 - psi_ref``, the integral
state xi, the controller's previous rotor speeds and, with rotor states, the actual ones):

    y  -> q, xi, w_prev, w_act  (the frame of the tick's first reference row)
       -> plant state x (eqs. 9-10), the controller's tick (:func:`fbl.kernels.control._control_k`)
       -> the plant over the tick (:func:`fbl.kernels.integrate._advance_into_k` or
          :func:`fbl.kernels.rotors._advance_rotor_k`)
       -> q, xi, w, w_act -> y  (the frame of the tick's last reference row).

The kernels the step-by-step controller and plants run, in the same order: the same numbers as the Python
composition of :class:`fbl.control.controller.Controller` and the plants up to the rounding of the frame rotations.

:func:`_periodic_pass` takes cells through P ticks of a periodic reference in one call (the Floquet engine's passes,
:mod:`fbl.analysis.floquet`): the nominal member alone, or with its forward or central finite-difference stencil at
every tick, the tick Jacobians ``J_k`` (kept where asked) and their product, the monodromy ``M = J_{P-1} ... J_0``.
The Python composition (:meth:`fbl.analysis.linear_engine.BatchTick.__call__`) ticks one batch per call: the
relative-equilibrium engine's single Jacobian per cell, and the same numbers (``tests/analysis/test_floquet.py``
checks them bit for bit); the pass saves its per-tick overhead over the thousands of ticks of a period.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.kernels.algebra import _m3
from fbl.kernels.control import _control_k
from fbl.kernels.dynamics import _from_generalized_t, _to_generalized_t
from fbl.kernels.euler import _wrap_k
from fbl.kernels.handover import KernelGains, PassOutputs, PlantModel, RotorConfig, TickConfig
from fbl.kernels.integrate import _advance_into_k
from fbl.kernels.jit import compiled_only
from fbl.kernels.layout import Q_ETA0, REF_P0, REF_PSI, REF_V0, STATE_SIZE, VehicleArrays
from fbl.kernels.rotors import _advance_rotor_k

__all__ = ["ORBIT", "FORWARD", "CENTRAL", "FD_EPS", "DIVERGED"]

#: :func:`_periodic_pass`'s stencils: the nominal member only, forward differences (N + 1 members), central (2 N + 1)
ORBIT, FORWARD, CENTRAL = 0, 1, 2

#: The finite-difference step of coordinate j at y: ``FD_EPS max(|y_j|, 1)``.
FD_EPS = 1e-6

#: A coordinate beyond this magnitude means the member diverged (rotor speeds are ~1e3 rad/s, angles O(1)).
DIVERGED = 1e8


@compiled_only(cache=True, error_model="numpy")
def _tick_k(y: np.ndarray, out: np.ndarray, ref0: np.ndarray, ref1: np.ndarray, kp, ki, kd, kp_pos, kd_pos,
            comp: int, veh: VehicleArrays, tick: TickConfig, rot: RotorConfig, method: int, model: int, axt,
            q: np.ndarray, x: np.ndarray, xi: np.ndarray, lw: np.ndarray, w: np.ndarray, e: np.ndarray,
            v: np.ndarray, kbuf: np.ndarray, xs: np.ndarray, w_sim: np.ndarray) -> bool:
    """One tick of one member: ``out`` (N,) the tick-map coordinates at the tick's end of ``y`` (N,) at its start,
    the reference rows ``ref0``, ``ref1`` (18,) at the two ends; gains per axis (3,), the compensation code;
    ``q`` (12,), ``x`` (12 [+ n],), ``xi`` (3,), ``lw``, ``w`` (n,), ``e``, ``v`` (3,), ``kbuf`` (4, 13 + n),
    ``xs`` (12 + n,), ``w_sim`` (n,) scratch; ``veh`` the plant's vehicle, ``tick.vehicle`` the controller's.
    Returns whether the tick clipped: a rotor command at its limit, or a servo torque at ``u_max``."""
    n = lw.shape[0]
    dirs = veh.dirs
    # the state in the frame of ref0: p = p_r + R_z(psi) y_p, p_dot = v_r + R_z(psi) y_v, eta_2 + psi
    c, s = np.cos(ref0[REF_PSI]), np.sin(ref0[REF_PSI])
    for o, r in ((0, REF_P0), (3, REF_V0)):
        q[o] = ref0[r] + (c * y[o] - s * y[o + 1])
        q[o + 1] = ref0[r + 1] + (s * y[o] + c * y[o + 1])
        q[o + 2] = ref0[r + 2] + y[o + 2]
    for i in range(6, STATE_SIZE):
        q[i] = y[i]
    q[Q_ETA0 + 2] += ref0[REF_PSI]
    for i in range(3):
        xi[i] = y[12 + i]
    for i in range(n):
        lw[i] = y[15 + i]
    # the plant reset at q (its N-E state, eqs. 9-10), the rotors at their actual speeds
    x0 = _from_generalized_t(model, q, axt)
    for i in range(STATE_SIZE):
        x[i] = x0[i]
    if rot.rotors:
        for i in range(n):
            x[STATE_SIZE + i] = y[15 + n + i] * dirs[i]
    # the controller's tick (advances xi and lw) and the plant through it, the command held
    cv = tick.vehicle
    _, clip = _control_k(q, ref0, kp, ki, kd, kp_pos, kd_pos, xi, lw, comp, tick.h, cv.mass, cv.gravity, cv.J,
                         cv.A_pinv, cv.j_r, cv.dirs, axt, tick.lo, tick.hi, tick.limit, tick.actuator, w, e, v)
    hs = tick.h / tick.substeps
    if rot.rotors:
        sat = _advance_rotor_k(method, x, w, hs, tick.substeps, rot.ideal, veh.mass, veh.gravity, _m3(veh.J),
                               _m3(rot.Ja), veh.A, veh.j_r, dirs, rot.tau_r, rot.u_max, axt, kbuf, xs, w_sim)
        clip = clip or sat
    else:
        _advance_into_k(method, model, x, w, hs, tick.substeps, veh.mass, veh.gravity, veh.J, veh.A, veh.j_r, dirs,
                        axt)
    # observed, in the frame of ref1
    q1 = _to_generalized_t(model, x, axt)
    c, s = np.cos(ref1[REF_PSI]), np.sin(ref1[REF_PSI])
    for o, r in ((0, REF_P0), (3, REF_V0)):
        d0, d1, d2 = q1[o] - ref1[r], q1[o + 1] - ref1[r + 1], q1[o + 2] - ref1[r + 2]
        out[o] = c * d0 + s * d1
        out[o + 1] = -s * d0 + c * d1
        out[o + 2] = d2
    for i in range(6, STATE_SIZE):
        out[i] = q1[i]
    out[Q_ETA0 + 2] = _wrap_k(q1[Q_ETA0 + 2] - ref1[REF_PSI])
    for i in range(3):
        out[12 + i] = xi[i]
    for i in range(n):
        out[15 + i] = lw[i]
    if rot.rotors:
        for i in range(n):
            out[15 + n + i] = x[STATE_SIZE + i] * dirs[i]
    return clip


@compiled_only(cache=True, error_model="numpy")
def _scratch(n: int, rotors: bool):
    """The scratch arrays of :func:`_tick_k` for a vehicle of n rotors."""
    m = STATE_SIZE + (n if rotors else 0)
    return (np.empty(STATE_SIZE), np.empty(m), np.empty(3), np.empty(n), np.empty(n),
            np.empty(3), np.empty(3), np.zeros((4, STATE_SIZE + n + 1)), np.empty(STATE_SIZE + n), np.empty(n))


@compiled_only(cache=True, error_model="numpy")
def _stencil_jacobian_k(yt: np.ndarray, F0: np.ndarray, J: np.ndarray, stencil: int, r0: np.ndarray,
                        r1: np.ndarray, kp, ki, kd, kpp, kdp, comp: int, veh: VehicleArrays, tick: TickConfig,
                        rot: RotorConfig, method: int, model: int, axt, scratch, Yp: np.ndarray, Fp: np.ndarray,
                        Fm: np.ndarray) -> None:
    """``J`` (N, N): the tick map's Jacobian at ``yt`` by the forward (``F0`` its image) or central stencil, the
    step of coordinate j ``FD_EPS max(|yt_j|, 1)``."""
    N = yt.shape[0]
    q, x, xi, lw, w, e, v, kbuf, xs, w_sim = scratch
    for j in range(N):
        eps = FD_EPS * max(abs(yt[j]), 1.0)
        for i in range(N):
            Yp[i] = yt[i]
        Yp[j] = yt[j] + eps
        _tick_k(Yp, Fp, r0, r1, kp, ki, kd, kpp, kdp, comp, veh, tick, rot, method, model, axt, q, x, xi, lw, w, e,
                v, kbuf, xs, w_sim)
        if stencil == CENTRAL:
            Yp[j] = yt[j] - eps
            _tick_k(Yp, Fm, r0, r1, kp, ki, kd, kpp, kdp, comp, veh, tick, rot, method, model, axt, q, x, xi, lw,
                    w, e, v, kbuf, xs, w_sim)
            for i in range(N):
                J[i, j] = (Fp[i] - Fm[i]) / (2.0 * eps)
        else:
            for i in range(N):
                J[i, j] = (Fp[i] - F0[i]) / eps


@njit(cache=True, error_model="numpy")
def _sampled_ticks(P: int, stride: int, clipped: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which ticks' Jacobians a pass of ``stride`` > 1 takes by the stencil, and the interpolation's nodes.

    The nodes are the ticks ``0, stride, 2 stride, ...`` and ``P - 1``.  Tick k between nodes ``s_i < k < s_{i+1}``
    is interpolated by the cubic through the four nodes ``s_l .. s_{l+3}``, ``l = min(max(i - 1, 0), n - 4)``,
    unless one of the ticks ``s_l .. s_{l+3}`` ``clipped`` (a rotor command at its limit, a servo torque at
    ``u_max``: the tick map is not smooth there), when every tick of the interval is taken by the stencil; so is
    every tick where there are fewer than four nodes.  Returns ``exact`` (P,) bool, ``left`` (P,) int64 (the
    interpolated tick's first node index l, -1 where exact) and the nodes."""
    exact = np.zeros(P, np.bool_)
    left = np.full(P, -1, np.int64)
    nodes = np.empty(P // max(stride, 1) + 2, np.int64)
    n = 0
    for k in range(0, P, stride):
        nodes[n] = k
        n += 1
    if nodes[n - 1] != P - 1:
        nodes[n] = P - 1
        n += 1
    if stride <= 1 or n < 4:
        exact[:] = True
        return exact, left, nodes[:n].copy()
    for i in range(n):
        exact[nodes[i]] = True
    for i in range(n - 1):
        lo = min(max(i - 1, 0), n - 4)
        smooth = True
        for k in range(nodes[lo], nodes[lo + 3] + 1):
            if clipped[k]:
                smooth = False
        for k in range(nodes[i] + 1, nodes[i + 1]):
            if smooth:
                left[k] = lo
            else:
                exact[k] = True
    return exact, left, nodes[:n].copy()


#: The largest interpolation error of a tick Jacobian, relative to its largest entry, that :func:`_pass_cell`
#: accepts (estimated by :func:`_interpolation_errors`; an interval beyond it takes nodes every quarter stride
#: where that brings the estimate, 256 times smaller, within it, else every tick).  ln rho(M) then moves by
#: about as much or less (tests/analysis/test_floquet_stride.py): a boundary within 1e-5 over d ln rho / d ln K_i,
#: under a quarter of the search's 1e-3 wherever that slope exceeds 0.04 per period.
INTERPOLATION_RTOL = 1e-5


@njit(cache=True, error_model="numpy")
def _interpolation_errors(J: np.ndarray, nodes: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """Per interval between nodes, the cubic's error estimated relative to the Jacobian's largest entry: the error
    of cubic interpolation at an interval's middle is about ``|Delta^4 J| 9 / 384`` (``(3/2)(1/2)(1/2)(3/2) / 4!``
    times the fourth difference of the nodes about it), the largest over the entries, taken about each of the
    interval's two nodes (the nearest five nodes at the ends).  0 for an interval already taken at every tick
    (``exact`` at its first inner tick) or without inner ticks; inf where there are fewer than five nodes (no
    estimate)."""
    n = nodes.shape[0]
    N = J.shape[1]
    err = np.zeros(max(n - 1, 0))
    for i in range(n - 1):
        if nodes[i + 1] - nodes[i] < 2 or exact[nodes[i] + 1]:
            continue
        if n < 5:
            err[i] = np.inf
            continue
        worst = 0.0
        scale = 0.0
        for centre in (i, i + 1):
            m = min(max(centre, 2), n - 3)
            for a in range(N):
                for b in range(N):
                    d4 = (J[nodes[m - 2], a, b] - 4.0 * J[nodes[m - 1], a, b] + 6.0 * J[nodes[m], a, b]
                          - 4.0 * J[nodes[m + 1], a, b] + J[nodes[m + 2], a, b])
                    worst = max(worst, abs(d4))
                    scale = max(scale, abs(J[nodes[m], a, b]))
        e = worst * (9.0 / 384.0) / scale if scale > 0.0 else np.inf
        err[i] = e if e == e else np.inf  # NaN: no estimate
    return err


@njit(cache=True, error_model="numpy")
def _interpolate_jacobian(J: np.ndarray, k: int, nodes: np.ndarray, lo: int, out: np.ndarray) -> None:
    """``out`` (N, N): tick k's Jacobian from ``J`` (P, N, N) at the four nodes ``nodes[lo .. lo + 3]``, by the
    cubic Lagrange polynomial in k through them (:func:`_sampled_ticks`)."""
    N = out.shape[0]
    wts = np.empty(4)
    for a in range(4):
        w = 1.0
        for b in range(4):
            if b != a:
                w *= (k - nodes[lo + b]) / (nodes[lo + a] - nodes[lo + b])
        wts[a] = w
    for i in range(N):
        for j in range(N):
            acc = 0.0
            for a in range(4):
                acc += wts[a] * J[nodes[lo + a], i, j]
            out[i, j] = acc


@compiled_only(cache=True, error_model="numpy")
def _pass_cell(c: int, y0: np.ndarray, tables: np.ndarray, group: np.ndarray, stencil: int, stride: int,
               out: PassOutputs, gains: KernelGains, veh: VehicleArrays, tick: TickConfig, rot: RotorConfig,
               method: int, model: int, axt) -> None:
    """:func:`_periodic_pass` for cell c: the nominal ticks first (their start points and images kept), then the
    tick Jacobians (every tick's, or with ``stride`` > 1 those :func:`_sampled_ticks` names, the others
    interpolated), then their product."""
    N = y0.shape[1]
    P = tables.shape[1] - 1
    g = group[c]
    jac, M_out, phi_out = out.jacobians, out.M, out.phi
    keep = jac.shape[0] > 0
    kp, ki, kd, kpp, kdp, comp = gains.kp[c], gains.ki[c], gains.kd[c], gains.kp_pos[c], gains.kd_pos[c], gains.comp[c]
    scratch = _scratch(veh.dirs.shape[0], rot.rotors)
    q, x, xi, lw, w, e, v, kbuf, xs, w_sim = scratch
    linear = stencil != ORBIT
    Yt = np.empty((P if linear else 1, N))  # each tick's start point and image (the stencil's)
    F = np.empty((P if linear else 1, N))
    clipped = np.zeros(P if linear else 1, np.bool_)
    y = y0[c].copy()
    yt = np.empty(N)
    F0 = np.empty(N)
    lost = False
    for k in range(P):
        for j in range(N):
            if not (abs(y[j]) <= DIVERGED):  # NaN or beyond: ticked from y0 from here on (the plant refuses NaN)
                lost = True
        for j in range(N):
            yt[j] = y0[c, j] if lost else y[j]
        clip = _tick_k(yt, F0, tables[g, k], tables[g, k + 1], kp, ki, kd, kpp, kdp, comp, veh, tick, rot, method,
                       model, axt, q, x, xi, lw, w, e, v, kbuf, xs, w_sim)
        if linear:
            Yt[k] = yt
            F[k] = F0
            clipped[k] = clip
        for j in range(N):
            y[j] = F0[j]
    for j in range(N):
        if not np.isfinite(y[j]):
            lost = True
    phi_out[c] = y
    if not linear:
        if lost:
            phi_out[c] = np.nan
        return
    Js = jac[out.rows[c]] if keep else np.empty((P, N, N))
    exact, left, nodes = _sampled_ticks(P, stride, clipped)
    Yp, Fp, Fm = np.empty(N), np.empty(N), np.empty(N)
    for k in range(P):
        if exact[k]:
            _stencil_jacobian_k(Yt[k], F[k], Js[k], stencil, tables[g, k], tables[g, k + 1], kp, ki, kd, kpp, kdp,
                                comp, veh, tick, rot, method, model, axt, scratch, Yp, Fp, Fm)
    err = _interpolation_errors(Js, nodes, exact)
    sub = max(stride // 4, 1)
    gain = (stride / sub) ** 4  # the cubic's error at a quarter of the stride
    refined = False
    for i in range(nodes.shape[0] - 1):  # where the cubic would err: nodes every sub ticks, or every tick
        if not (err[i] <= INTERPOLATION_RTOL):
            refined = True
            step = sub if (sub > 1 and err[i] <= INTERPOLATION_RTOL * gain) else 1
            for k in range(nodes[i] + step, nodes[i + 1], step):
                exact[k] = True
                _stencil_jacobian_k(Yt[k], F[k], Js[k], stencil, tables[g, k], tables[g, k + 1], kp, ki, kd, kpp,
                                    kdp, comp, veh, tick, rot, method, model, axt, scratch, Yp, Fp, Fm)
    if refined:  # the interpolated ticks from the four nearest of all the ticks taken
        nodes = np.flatnonzero(exact)
        n = nodes.shape[0]
        i = 0
        for k in range(P):
            if exact[k]:
                continue
            while nodes[i + 1] < k:
                i += 1
            left[k] = min(max(i - 1, 0), n - 4)
    M = np.eye(N)
    M_next = np.empty((N, N))
    for k in range(P):
        if not exact[k]:
            _interpolate_jacobian(Js, k, nodes, left[k], Js[k])
        np.dot(Js[k], M, M_next)  # the product into the other buffer: no array per tick
        M, M_next = M_next, M
    if lost:
        phi_out[c] = np.nan
        M[:] = np.nan
    M_out[c] = M


@njit(cache=True, error_model="numpy")
def _periodic_pass(y0: np.ndarray, tables: np.ndarray, group: np.ndarray, stencil: int, stride: int,
                   out: PassOutputs, gains: KernelGains, veh: VehicleArrays, tick: TickConfig, rot: RotorConfig,
                   plant: PlantModel) -> None:
    """One period of C cells from ``y0`` (C, N), one after the other (the atlas runs chunks of cells on processes):
    ``out.phi`` (C, N) the state after P = ``tables.shape[1] - 1`` ticks (NaN where it diverged), cell c ticking
    from row k to row k + 1 of ``tables[group[c]]`` (G, P + 1, 18) at tick k; with ``stencil`` :data:`FORWARD` or
    :data:`CENTRAL` also the monodromy ``out.M`` (C, N, N) and, where ``out.jacobians`` is not (0, 0, 0, 0), every
    tick's Jacobian, cell c's into its row ``out.rows[c]`` (:class:`~fbl.kernels.handover.PassOutputs`): by the
    stencil at every tick for ``stride`` 1, at every ``stride``-th tick and the others interpolated for more
    (:func:`_sampled_ticks`; denser where :func:`_interpolation_errors` says the cubic would err).  ``gains``
    (:class:`~fbl.kernels.handover.KernelGains`, each (C, 3)) per cell; the vehicle ``veh``, the controller's
    scalars ``tick`` (:class:`~fbl.kernels.handover.TickConfig`), the rotor physics ``rot`` and the plant's
    integrator, model and axes ``plant``."""
    method, model = plant.method, plant.model
    axt = (plant.ax[0], plant.ax[1], plant.ax[2])
    for c in range(y0.shape[0]):
        _pass_cell(c, y0, tables, group, stencil, stride, out, gains, veh, tick, rot, method, model, axt)


@njit(cache=True, error_model="numpy")
def _model_monodromy(J: np.ndarray, row_a: np.ndarray, row_b: np.ndarray, t: np.ndarray, r: np.ndarray,
                     M_out: np.ndarray, log_scale: np.ndarray, rescale: int) -> None:
    """The monodromy of :class:`fbl.analysis.floquet.OrbitLinearization` for m entries: entry e from the tick
    Jacobians ``J[row_a[e]]`` (rows of (R, P, N, N)) along its cell's orbit, each tick's

        ``J_k(K_i) = J_k + t_e (J'_k - J_k) + r_e Z_k X_k``

    (``J'_k`` the secant's, row ``row_b[e]`` of J, or none where that is negative; ``X_k`` the rows 12-14 of J_k,
    xi's; ``Z_k`` its columns 12-14 with those rows zeroed) formed and multiplied onto the product (one matrix
    product per tick, into the other of two buffers), which is rescaled by its largest entry every ``rescale`` ticks
    and at the last: ``M_out[e]`` (m, N, N) times ``exp(log_scale[e])``."""
    P, N = J.shape[1], J.shape[2]
    Jk = np.empty((N, N))
    A = np.empty((N, N))
    B = np.empty((N, N))
    for e in range(row_a.shape[0]):
        c, b, te, re = row_a[e], row_b[e], t[e], r[e]
        A[:, :] = 0.0
        for i in range(N):
            A[i, i] = 1.0
        ls = 0.0
        for k in range(P):
            if b >= 0:
                for i in range(N):
                    for j in range(N):
                        Jk[i, j] = J[c, k, i, j] + te * (J[b, k, i, j] - J[c, k, i, j])
            else:
                Jk[:, :] = J[c, k]
            if re != 0.0:
                for i in range(N):
                    if 12 <= i < 15:
                        continue
                    z0, z1, z2 = re * J[c, k, i, 12], re * J[c, k, i, 13], re * J[c, k, i, 14]
                    for j in range(N):
                        Jk[i, j] += z0 * J[c, k, 12, j] + z1 * J[c, k, 13, j] + z2 * J[c, k, 14, j]
            np.dot(Jk, A, B)
            A, B = B, A
            if k % rescale == rescale - 1 or k == P - 1:
                sc = 0.0
                bad = False
                for i in range(N):
                    for j in range(N):
                        a = abs(A[i, j])
                        if a > sc:
                            sc = a
                        elif not (a <= sc):  # NaN
                            bad = True
                if bad or not (np.isfinite(sc) and sc > 0.0):
                    sc = 1.0
                for i in range(N):
                    for j in range(N):
                        A[i, j] /= sc
                ls += np.log(sc)
        M_out[e] = A
        log_scale[e] = ls
