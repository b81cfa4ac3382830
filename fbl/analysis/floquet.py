"""Floquet theory of the sampled closed loop on a periodic reference: periodic orbits, monodromy, K_i boundaries.

On a reference that repeats after P control ticks (a figure-eight, a circle flown at a constant heading, a
lemniscate) the tick map of controller + plant changes from tick to tick, ``y_{k+1} = F_k(y_k)`` with
``F_{k+P} = F_k`` (:class:`fbl.analysis.linear_engine.BatchTick` with the reference rows of tick k and k + 1, in the
same coordinates: errors in the heading frame, eta with eta_2 - psi_ref, xi, the controller's previous rotor speeds
and, on ``analytic-rotors``, the actual ones).  The closed loop is then a periodic system:

1. **The periodic orbit** is the fixed point of the stroboscopic map ``Phi = F_{P-1} o ... o F_0``, found by
   Newton's method on ``Phi(y) - y`` (single shooting) from the flatness solution, with the monodromy matrix as
   its Jacobian.  For c-E-L on the N-E plant it is the reference up to the sampling; for E-L the inversion error
   makes it depend on the gains (K_i included), so every (cell, K_i) gets its own orbit, warm-started from the
   cell's last one.  Its relative residual ``max |Phi(y) - y| / max(|y|, 1)`` is reported.
2. **The monodromy matrix** ``M = J_{P-1} ... J_0`` is the product of the tick Jacobians along the orbit (central
   differences at every tick, the stencil of :func:`fbl.analysis.linear_engine.stencil_jacobians`).
3. **Stability**: the orbit is stable when the spectral radius of M is below 1 (Floquet multipliers inside the
   unit circle).  The K_i boundary of every cell is searched at once on ``log rho(M(K_i))`` with the engine's
   signed search (:func:`fbl.analysis.bisection.solve_signed`, the statuses of
   :func:`fbl.analysis.linear_engine.ki_boundaries`).  By default the search runs on a model of the monodromy at
   any K_i built from the tick Jacobians kept along a few orbits (:class:`OrbitLinearization`: affine in K_i along
   an orbit that stays put, the secant between two orbits where it moves), and only the final brackets' ends are
   solved exactly (:func:`floquet_boundaries`, ``method="relinearized"``).

A relative equilibrium (hover, the yaw-tangent helix) is the special case whose tick map is the same at every tick
in these coordinates: its monodromy over P ticks is ``A^P`` and its boundary is the engine's
(``tests/analysis/test_floquet.py``).  The engine here is generic in the tick (:func:`monodromy_pass`,
:func:`periodic_orbit` take any batched periodic map) and is tested against a linear periodic system whose
monodromy is known in closed form.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fbl.analysis.bisection import NO_STABLE_VALUE, NO_UNSTABLE_VALUE, OK, check_rtol, solve_signed
from fbl.analysis.linear_engine import (
    LAG_BASE,
    NEWTON_TOL,
    STATUS_NO_STABLE,
    STATUS_NO_UPPER,
    STATUS_OF_CODE,
    BatchTick,
    Group,
    LoopSettings,
    fd_steps,
    flatness_guess,
    relative_residual,
    stencil_jacobians,
    stencil_points,
)
from fbl.control.feasibility import rotor_demand
from fbl.errors import ParameterError, check_choice
from fbl.kernels.handover import PassOutputs
from fbl.kernels.tick_map import CENTRAL, DIVERGED, FORWARD, ORBIT, _model_monodromy, _periodic_pass
from trajectories.reference import trajectory_name

__all__ = ["PeriodicOrbits", "monodromy_pass", "orbit_pass", "periodic_orbit", "PeriodicLoop", "FloquetBoundaries",
           "OrbitLinearization", "METHODS", "period_ticks", "periodic_boundary", "floquet_boundaries",
           "check_flyable_tables", "growth_rates", "floquet_multipliers", "JACOBIAN_STRIDE", "check_stride"]

#: The search's tick Jacobians by the stencil at every 16th tick, the others interpolated (:class:`PeriodicLoop`):
#: ln rho(M) within about 1e-5 of every tick's (:data:`fbl.kernels.tick_map.INTERPOLATION_RTOL`;
#: ``tests/analysis/test_floquet_stride.py``), a boundary within 1e-5 over d ln rho / d ln K_i.
JACOBIAN_STRIDE = 16


def check_stride(stride: object) -> int:
    """``stride`` as an int >= 1, else :class:`ParameterError` naming ``jacobian_stride``.

    Parameters
    ----------
    stride : int
        Ticks between the tick Jacobians taken by finite differences (:class:`PeriodicLoop`).
    """
    if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or int(stride) < 1:
        raise ParameterError("jacobian_stride", stride, "an integer >= 1 (ticks between stencil Jacobians)")
    return int(stride)


#: A periodic map: ``step(k, Y)`` maps the members Y (C, m, N) of C cells at tick k to tick k + 1.
PeriodicStep = Callable[[int, np.ndarray], np.ndarray]


@dataclass
class PeriodicOrbits:
    """Periodic orbits of C cells and their monodromy matrices.

    Parameters
    ----------
    y0 : ndarray, shape (C, N)
        Each orbit's point at tick 0.
    monodromy : ndarray, shape (C, N, N)
        The product of the tick Jacobians over one period, at ``y0``.
    residual : ndarray, shape (C,)
        ``max_j |Phi_j(y0) - y0_j| / max(|y0_j|, 1)``: the orbit's relative closing error.
    period : int
        Ticks per period.
    """

    y0: np.ndarray
    monodromy: np.ndarray
    residual: np.ndarray
    period: int

    @property
    def spectral_radius(self) -> np.ndarray:
        """(C,) the largest |Floquet multiplier| (inf where the monodromy is not finite: the orbit diverged)."""
        M = self.monodromy
        ok = np.all(np.isfinite(M), axis=(1, 2))
        rho = np.full(M.shape[0], np.inf)
        if ok.any():
            rho[ok] = np.max(np.abs(np.linalg.eigvals(M[ok])), axis=-1)
        return rho


def newton_steps_of(M: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The shooting Newton steps ``(M - I)^-1 r`` of C cells (M (C, N, N) a monodromy, r (C, N) the closing
    residuals ``Phi(y) - y``); no step (0) for a cell whose ``M - I`` is singular or not finite (a far unstable K_i
    whose model monodromy overflowed, or a Floquet multiplier exactly 1): that cell stays where it is, so its orbit
    is not found (counted unstable, as an orbit Newton's method does not reach), and the others' steps are taken.

    Parameters
    ----------
    M : ndarray, shape (C, N, N)
        The cells' monodromies (or a model's).
    r : ndarray, shape (C, N)
        Their closing residuals.
    """
    A = M - np.eye(M.shape[-1])
    out = np.zeros(r.shape)
    ok = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(r), axis=1)
    try:
        out[ok] = np.linalg.solve(A[ok], r[ok][:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:  # one singular among them: cell by cell
        for c in np.flatnonzero(ok):
            try:
                out[c] = np.linalg.solve(A[c], r[c])
            except np.linalg.LinAlgError:
                pass
    return out


def monodromy_pass(step: PeriodicStep, y0: np.ndarray, period: int, jacobians: np.ndarray | None = None,
                   differences: str = "central", rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One period from ``y0`` (C, N): ``(Phi(y0), M)``, the state after P ticks and the monodromy along the way.

    Each tick evaluates the nominal member and its central-difference stencil (2 N + 1 members per cell) in one
    call of ``step``, and multiplies the tick's Jacobian onto the product.

    Parameters
    ----------
    step : callable
        ``step(k, Y)`` with Y (C, 2 N + 1, N): the members at tick k mapped to tick k + 1.
    y0 : ndarray, shape (C, N)
        Start points.
    period : int
        Ticks P.
    jacobians : ndarray, shape (R, P, N, N), optional
        Filled with every tick's Jacobian ``J_k`` along the way (:class:`OrbitLinearization`), cell c's in row
        ``rows[c]`` (default: row c).
    differences : str, default "central"
        ``"central"`` (2 N + 1 members per cell, the engine's stencil) or ``"forward"`` (N + 1 members: the same
        steps, one side; ``step`` then gets Y (C, N + 1, N)).
    rows : ndarray of int, shape (C,), optional
        The cells' rows of ``jacobians``.
    """
    forward = check_choice("differences", differences, ("central", "forward")) == "forward"
    compiled = getattr(step, "periodic_pass", None)
    if compiled is not None:
        got = compiled(y0, period, jacobians, differences, rows)
        if got is not None and got[1] is not None:
            return got[0], got[1]
    C, N = y0.shape
    rows = np.arange(C) if rows is None else np.asarray(rows)
    idx = np.arange(N)
    M = np.broadcast_to(np.eye(N), (C, N, N)).copy()
    y = y0
    lost = np.zeros(C, bool)  # cells whose orbit left the numbers: ticked from y0 (the plant refuses NaN), then NaN
    with np.errstate(all="ignore"):
        for k in range(period):
            lost |= ~np.all(np.isfinite(y), axis=1) | (np.max(np.abs(y), axis=1) > DIVERGED)
            y_t = np.where(lost[:, None], y0, y)
            if forward:
                eps = fd_steps(y_t)
                Y = np.repeat(y_t[:, None, :], N + 1, axis=1)
                Y[:, idx, idx] += eps
                F = step(k, Y)
                J = np.swapaxes((F[:, :N] - F[:, N:]) / eps[:, :, None], 1, 2)
            else:
                F = step(k, np.concatenate([stencil_points(y_t), y_t[:, None, :]], axis=1))
                J = stencil_jacobians(F[:, :-1], y_t)
            if jacobians is not None:
                jacobians[rows, k] = J
            M = J @ M
            y = F[:, -1]
    lost |= ~np.all(np.isfinite(y), axis=1)
    y[lost], M[lost] = np.nan, np.nan
    return y, M


def orbit_pass(step: PeriodicStep, y0: np.ndarray, period: int) -> np.ndarray:
    """``Phi(y0)`` (C, N): one period of the nominal members only (no stencil), NaN where the state diverged.

    Parameters
    ----------
    step : callable
        ``step(k, Y)`` with Y (C, 1, N).
    y0 : ndarray, shape (C, N)
        Start points.
    period : int
        Ticks P.
    """
    compiled = getattr(step, "periodic_pass", None)
    if compiled is not None:
        got = compiled(y0, period, None, None)
        if got is not None:
            return got[0]
    y = y0
    lost = np.zeros(y0.shape[0], bool)
    with np.errstate(all="ignore"):
        for k in range(period):
            lost |= ~np.all(np.isfinite(y), axis=1) | (np.max(np.abs(y), axis=1) > DIVERGED)
            y = step(k, np.where(lost[:, None], y0, y)[:, None, :])[:, 0]
    lost |= ~np.all(np.isfinite(y), axis=1)
    y = y.copy()
    y[lost] = np.nan
    return y


def periodic_orbit(step: PeriodicStep, y0: np.ndarray, period: int, newton_steps: int = 8,
                   tol: float = NEWTON_TOL, restrict: Callable[[np.ndarray], PeriodicStep] | None = None,
                   differences: str = "central") -> PeriodicOrbits:
    """Newton's method on ``Phi(y) = y`` for C cells at once, the monodromy matrix as Phi's Jacobian.

    Cells whose relative residual is below ``tol`` stop; the others take ``y -= (M - I)^-1 (Phi(y) - y)``.  The
    monodromy returned is that of the last point evaluated (the orbit's, where it converged).

    Parameters
    ----------
    step : callable
        As :func:`monodromy_pass`, for the C cells.
    y0 : ndarray, shape (C, N)
        First guesses.
    period : int
        Ticks P (>= 1).
    newton_steps : int, default 8
        Newton updates at most.
    tol : float, default 1e-13
        Relative residual at which a cell's orbit is accepted.
    restrict : callable, optional
        ``restrict(cells)``: ``step`` for a subset of the cells (indices), so that converged cells stop costing
        ticks; without it every cell is evaluated until all have converged.
    differences : str, default "central"
        The monodromy's stencil, as :func:`monodromy_pass`.
    """
    period = int(period)
    if period < 1:
        raise ParameterError("period", period, "ticks >= 1")
    y = np.array(y0, dtype=float)
    C, N = y.shape
    M = np.empty((C, N, N))
    res = np.full(C, np.inf)
    live = np.arange(C)
    for it in range(newton_steps + 1):
        sub = step if (restrict is None or live.size == C) else restrict(live)
        ev = live if restrict is not None else np.arange(C)
        phi, M_ev = monodromy_pass(sub, y[ev], period, differences=differences)
        with np.errstate(all="ignore"):
            r_ev = relative_residual(phi, y[ev])
        upd = np.isin(ev, live)
        M[ev[upd]], res[ev[upd]] = M_ev[upd], r_ev[upd]
        go = np.flatnonzero(upd & ~(r_ev < tol) & np.all(np.isfinite(M_ev), axis=(1, 2)) & np.isfinite(r_ev))
        if go.size == 0 or it == newton_steps:
            break
        with np.errstate(all="ignore"):
            dy = newton_steps_of(M_ev[go], phi[go] - y[ev[go]])
        y[ev[go]] -= dy
        live = ev[go]
    return PeriodicOrbits(y, M, res, period)


class PeriodicLoop:
    """The closed loop's tick maps along a periodic reference for a batch of (cell, K_i) members.

    Parameters
    ----------
    settings : LoopSettings
        Vehicle, plant and timing.
    tables : ndarray, shape (G, P + 1, 18)
        Each group's reference rows at ticks 0..P (row P equal to row 0 up to the heading's turns).
    group, kp, kd, ki : ndarray, shape (C,)
        Each cell's group, gains [1/s^2], [1/s], [1/s^3].
    comps : list
        Each cell's compensation.
    kp_pos, kd_pos : ndarray, shape (C,)
        Position gains.
    stride : int, default 1
        The compiled pass's tick Jacobians by the stencil at every tick (1) or at every ``stride``-th tick, the
        others interpolated by cubics through four of them (:func:`fbl.kernels.tick_map._sampled_ticks`; the
        intervals near a tick whose rotors clipped are taken at every tick, those where the cubic would err beyond
        :data:`fbl.kernels.tick_map.INTERPOLATION_RTOL` at a quarter stride or every tick).  The Python
        composition of a user compensation takes every tick's.
    """

    def __init__(self, settings: LoopSettings, tables: np.ndarray, group: np.ndarray, comps: Sequence,
                 kp: np.ndarray, kd: np.ndarray, ki: np.ndarray, kp_pos: np.ndarray, kd_pos: np.ndarray,
                 stride: int = 1) -> None:
        self.settings, self.tables, self.group = settings, tables, np.asarray(group)
        self.stride = check_stride(stride)
        self.comps, self.kp, self.kd, self.ki = list(comps), kp, kd, ki
        self.kp_pos, self.kd_pos = kp_pos, kd_pos
        self.N = settings.dim()
        self._tick: BatchTick | None = None
        self._m = 0
        self._tables: np.ndarray | None = None
        self._kernel: tuple | None = None  # the compiled tick map's bundles (:meth:`periodic_pass`), () for none
        self._group64 = np.ascontiguousarray(self.group, dtype=np.int64)

    def restrict(self, cells: np.ndarray) -> PeriodicLoop:
        """The same loop for ``cells`` only.

        Parameters
        ----------
        cells : ndarray of int
            Indices of this loop's cells.
        """
        c = np.asarray(cells)
        return PeriodicLoop(self.settings, self.tables, self.group[c], [self.comps[i] for i in c], self.kp[c],
                            self.kd[c], self.ki[c], self.kp_pos[c], self.kd_pos[c], self.stride)

    def _build(self, m: int) -> BatchTick:
        rep = np.repeat(np.arange(self.kp.size), m)
        comps = self.comps
        same = all(c is comps[0] or c == comps[0] for c in comps)
        rows = self.tables[self.group[rep], 0]
        return BatchTick(self.settings, rows, rows, [comps[0]] if same else [comps[i] for i in rep], self.kp[rep],
                          self.ki[rep], self.kd[rep], self.kp_pos[rep], self.kd_pos[rep])

    def periodic_pass(self, y0: np.ndarray, period: int, jacobians: np.ndarray | None = None,
                      differences: str | None = "central", rows: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray | None] | None:
        """One period of every cell from ``y0`` (C, N) in one compiled call
        (:func:`fbl.kernels.tick_map._periodic_pass`): ``(Phi(y0), M)`` as :func:`monodromy_pass` gives them
        (``differences`` None: the nominal members only, as :func:`orbit_pass`, M None); None where a cell's
        compensation is a user callable (the tick is then Python's, :meth:`__call__`).

        Parameters
        ----------
        y0 : ndarray, shape (C, N)
            Start points, one per cell.
        period : int
            Ticks P (at most the tables' length).
        jacobians : ndarray, shape (R, P, N, N), optional
            Filled with every tick's Jacobian (C-contiguous float), cell c's in row ``rows[c]``.
        differences : {"central", "forward"} or None
            The stencil.
        rows : ndarray of int, shape (C,), optional
            Each cell's row of ``jacobians`` (default ``0 .. C - 1``).
        """
        if self._kernel is None:
            self._kernel = self._build(1).kernel_bundles() or ()
        if not self._kernel:
            return None
        C, N = y0.shape
        stencil = ORBIT if differences is None else (CENTRAL if differences == "central" else FORWARD)
        if self._tables is None or self._tables.shape[1] != period + 1:
            self._tables = np.ascontiguousarray(self.tables[:, :period + 1], dtype=float)
        jac = _NO_JACOBIANS if jacobians is None else jacobians
        rows = np.arange(C) if rows is None else np.asarray(rows, dtype=np.int64)
        if jac.size and not (jac.shape[1:] == (period, N, N) and jac.flags.c_contiguous and jac.flags.writeable
                             and rows.shape == (C,) and np.all((rows >= 0) & (rows < jac.shape[0]))):
            raise ParameterError("jacobians", jac.shape, f"a writable C-contiguous array of shape (R, {period}, {N}, "
                                 f"{N}) with a row for each of the {C} cells")
        phi = np.empty((C, N))
        M = np.empty((C, N, N) if stencil != ORBIT else (0, 0, 0))
        _periodic_pass(np.ascontiguousarray(y0, dtype=float), self._tables, self._group64, stencil, self.stride,
                       PassOutputs(phi, M, jac, rows), *self._kernel)
        return phi, (M if stencil != ORBIT else None)

    def __call__(self, k: int, Y: np.ndarray) -> np.ndarray:
        C, m, N = Y.shape
        if self._tick is None or self._m != m:
            self._tick, self._m = self._build(m), m
        g = np.repeat(self.group, m)
        self._tick.retarget(self.tables[g, k], self.tables[g, k + 1])
        return self._tick(Y.reshape(-1, N)).reshape(C, m, N)


@dataclass
class FloquetBoundaries:
    """K_i boundaries of cells on a periodic reference.

    Parameters
    ----------
    ki, lower, upper : ndarray, shape (C,)
        The boundary (middle of the final bracket; 0 for "no stable K_i", the ceiling for "no upper bound") and
        the final bracket [1/s^3].
    status : ndarray of str, shape (C,)
        :data:`fbl.analysis.linear_engine.STATUSES`.
    residual : ndarray, shape (C,)
        The largest residual of the orbits found at the cell's evaluated K_i (each below ``orbit_tol``).
    orbits_not_found : ndarray of int, shape (C,)
        Evaluations whose orbit Newton's method did not find (diverged or above ``orbit_tol``): counted unstable
        (far above a boundary the orbit of a violently unstable loop leaves the numbers).
    period : int
        Ticks per period.
    evaluations : int
        (cell, K_i) orbits solved.
    model_evaluations : int
        (cell, K_i) monodromies of :class:`OrbitLinearization` taken (``method="relinearized"``).
    fallback_cells : int
        Cells ``"relinearized"`` left to ``"orbit-per-ki"``.
    """

    ki: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    status: np.ndarray
    residual: np.ndarray
    orbits_not_found: np.ndarray
    period: int
    evaluations: int
    model_evaluations: int = 0
    fallback_cells: int = 0


def _tables(settings: LoopSettings, groups: Sequence[Group], period: int) -> np.ndarray:
    h = 1.0 / float(settings.rate)
    return np.stack([g.trajectory.tabulate(np.arange(period + 1) * h)[:, 0] for g in groups])


#: The integral state's coordinates in the tick map (``xi``, three axes).
XI = slice(12, 15)
#: Ticks between rescalings of a product of tick Jacobians (a far unstable K_i would overflow it).
_RESCALE = 32

#: Each thread's rows of tick Jacobians (:func:`_jacobian_rows`): at most one pool per thread, that of its last
#: search (a Dask worker may run two chunks at once, in two threads).
_POOLS = threading.local()


def _jacobian_rows(capacity: int, period: int, n: int) -> _JacobianRows:
    """Free rows for a search, (capacity, period, n, n): this thread's last pool where it has that shape and room,
    so that consecutive searches (an atlas's chunks, one after the other in a worker process) write the same pages,
    else a new pool (the old one released)."""
    pool = getattr(_POOLS, "pool", None)
    if pool is not None:
        R, P, N, _ = pool.J.shape
        if (P, N) == (period, n) and R >= capacity:
            pool.keep_only(np.empty(0, np.int64))
            return pool
        _POOLS.pool = None
    pool = _JacobianRows(capacity, period, n)
    _POOLS.pool = pool
    return pool


#: No tick Jacobians (the compiled kernels' empty array).
_NO_JACOBIANS = np.empty((0, 0, 0, 0))


class _JacobianRows:
    """The tick Jacobians of one search, rows of one (R, P, N, N) array handed out and given back.

    A row holds the P tick Jacobians of one orbit (P N^2 8 bytes: 13 MB at P = 3060, N = 23).  The search keeps a
    model's rows and writes each stage's orbits into free ones, so the memory is written once and reused: a fresh
    array per stage (and a copy per model) made the kernel zero new pages, about a fifth of a periodic map's time
    (docs/floquet.md, "The pages of the tick Jacobians").  Rows are handed out lowest first, so only the rows in
    use at the search's busiest stage are ever touched.

    Parameters
    ----------
    capacity : int
        Rows R; :meth:`take` refuses more at once than are free.
    period : int
        Ticks P.
    n : int
        State dimension N.
    """

    def __init__(self, capacity: int, period: int, n: int) -> None:
        self.J = np.empty((int(capacity), int(period), int(n), int(n)))
        self._free = np.ones(int(capacity), bool)

    def take(self, count: int) -> np.ndarray:
        """(count,) free rows, now in use (the lowest free ones).

        Parameters
        ----------
        count : int
            Rows wanted.
        """
        rows = np.flatnonzero(self._free)[:count]
        if rows.size < count:
            raise RuntimeError(f"_JacobianRows: {count} rows asked, {rows.size} free of {self._free.size}")
        self._free[rows] = False
        return rows

    def give(self, rows: np.ndarray) -> None:
        """Rows no longer read (negative entries ignored).

        Parameters
        ----------
        rows : ndarray of int
            Rows from :meth:`take`.
        """
        rows = np.asarray(rows, dtype=np.int64)
        self._free[rows[rows >= 0]] = True

    def keep_only(self, rows: np.ndarray) -> None:
        """Give back every row but ``rows`` (negative entries ignored).

        Parameters
        ----------
        rows : ndarray of int
            The rows still read.
        """
        rows = np.asarray(rows, dtype=np.int64)
        self._free[:] = True
        self._free[rows[rows >= 0]] = False


class OrbitLinearization:
    """The tick Jacobians of C cells along their periodic orbits at ``ki_ref``, and the monodromy they give at any K_i.

    K_i acts on the tick only through ``v = ... + K_i (xi + h e(q))`` (:mod:`fbl.control.controller`:
    ``xi <- xi + h e``, no clamp; each axis's K_i is the cell's times the same factor, 1 or the yaw ratio's r^3,
    so the ratio K_i / K_i,ref is one number per cell).  Along an orbit whose (q, K_i xi, rotor speeds) stay the
    same, the rows of the tick Jacobian other than xi's change with K_i as

        ``J_k(K_i) = J_k + (K_i / K_i,ref - 1) Z_k X_k``,

    with ``Z_k = J_k[:, xi]`` (xi's rows zeroed: the plant's and controller's response to K_i xi, divided by
    K_i,ref) and ``X_k = J_k[xi, :]`` (xi's own rows, ``[h de/dq, I, 0]``, independent of K_i).  That is exact at a
    relative equilibrium (the engine's fact 2, :mod:`fbl.analysis.linear_engine`).  On a periodic reference the
    orbit itself moves with K_i where the attitude error along it is not zero (E-L's inversion error, the sampling):
    the formula is then a first-order model of the monodromy about ``ki_ref``, exact at ``ki_ref`` and accurate to
    the orbit's displacement (``tests/analysis/test_floquet.py``), which :func:`floquet_boundaries` re-linearises
    near each boundary.

    Given the Jacobians along a second orbit of each cell (``secant``), the model is instead the secant
    ``J_k(K_i) = J_k + t (J'_k - J_k)``, ``t = (K_i - K_i,ref) / (K'_i - K_i,ref)``: exact where the Jacobian is
    affine in K_i (a fixed orbit), and to first order also where the orbit moves (its error second order in the
    distances): the model of a cell whose orbit moves much with K_i (x500 on ``analytic-rotors``).

    Parameters
    ----------
    jacobians : ndarray, shape (C, P, N, N)
        ``J_k`` along each orbit (:func:`monodromy_pass`), taken over (not copied) where there is no secant.
    ki_ref : ndarray, shape (C,)
        The K_i [1/s^3] of the orbits.
    secant : (ndarray, ndarray), optional
        ``(J', K'_i)``: the tick Jacobians of a second orbit of each cell (C, P, N, N) and its K_i (C,); a cell
        whose K'_i is NaN (or equal to K_i,ref) keeps the affine model.
    """

    def __init__(self, jacobians: np.ndarray, ki_ref: np.ndarray,
                 secant: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        J = np.ascontiguousarray(jacobians, dtype=float)
        C = J.shape[0]
        row_b, ki_b = np.full(C, -1), np.full(C, np.nan)
        if secant is not None:
            J = np.concatenate([J, np.asarray(secant[0], dtype=float)])
            row_b, ki_b = C + np.arange(C), np.asarray(secant[1], dtype=float)
        self._set(J, np.arange(C), ki_ref, row_b, ki_b)

    @classmethod
    def on_rows(cls, J: np.ndarray, row: np.ndarray, ki_ref: np.ndarray, row_b: np.ndarray,
                ki_b: np.ndarray) -> OrbitLinearization:
        """The model of C cells whose Jacobians are rows of ``J`` (:class:`_JacobianRows`), none copied.

        Parameters
        ----------
        J : ndarray, shape (R, P, N, N)
            The rows.
        row : ndarray of int, shape (C,)
            Each cell's orbit (-1: a cell the model does not hold).
        ki_ref : ndarray, shape (C,)
            Its K_i [1/s^3].
        row_b : ndarray of int, shape (C,)
            Each cell's second orbit, the secant's (-1: none, the affine model).
        ki_b : ndarray, shape (C,)
            Its K_i [1/s^3] (NaN: none).
        """
        model = cls.__new__(cls)
        model._set(J, row, ki_ref, row_b, ki_b)
        return model

    def _set(self, J: np.ndarray, row: np.ndarray, ki_ref: np.ndarray, row_b: np.ndarray, ki_b: np.ndarray) -> None:
        self.J = J
        self.row = np.asarray(row, dtype=np.int64).copy()
        self.ki_ref = np.asarray(ki_ref, dtype=float).copy()
        ki_b = np.asarray(ki_b, dtype=float)
        with np.errstate(invalid="ignore", divide="ignore"):
            has = (np.asarray(row_b) >= 0) & np.isfinite(ki_b) & (np.abs(ki_b / self.ki_ref - 1.0) > 1e-9)
        self.row_b = np.where(has, row_b, -1).astype(np.int64)
        self.ki_b = np.where(has, ki_b, np.nan)
        self.evaluations = 0

    @property
    def rows_in_use(self) -> np.ndarray:
        """The rows of J the model reads (its orbits and its secants')."""
        return np.concatenate([self.row[self.row >= 0], self.row_b[self.row_b >= 0]])

    def _factors(self, cells: np.ndarray, ki: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(t, r)`` of entries at ``ki`` of ``cells``: the secant's factor t (0 for a cell without one) and the
        factor r of the affine part ``r Z_k X_k`` (0 for a cell with a secant)."""
        ref = self.ki_ref[cells]
        r = ki / ref - 1.0
        sec = self.row_b[cells] >= 0
        kb = self.ki_b[cells]
        t = np.where(sec, (ki - ref) / np.where(sec, kb - ref, 1.0), 0.0)
        return t, np.where(sec, 0.0, r)

    def jacobian(self, k: int, ki: np.ndarray) -> np.ndarray:
        """(C, N, N) the model's tick Jacobian ``J_k(K_i)`` at tick k and each cell's K_i.

        Parameters
        ----------
        k : int
            The tick.
        ki : ndarray, shape (C,)
            K_i [1/s^3].
        """
        t, r = self._factors(np.arange(self.row.size), np.asarray(ki, dtype=float))
        J_a = self.J[self.row, k]
        Jk = J_a.copy()
        sec = self.row_b >= 0
        Jk[sec] += t[sec, None, None] * (self.J[self.row_b[sec], k] - Jk[sec])
        X = J_a[:, XI, :]
        Z = J_a[:, :, XI].copy()
        Z[:, XI, :] = 0.0  # xi's own rows [h de/dq, I, 0] do not move with K_i
        return Jk + r[:, None, None] * (Z @ X)

    def monodromy(self, cells: np.ndarray, ki: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(M, log_scale)``: the model's monodromy at ``ki`` for ``cells`` (indices, repeats allowed) as
        ``exp(log_scale) M``, M (m, N, N) rescaled every few ticks so that a far unstable K_i does not overflow.

        Parameters
        ----------
        cells : ndarray of int, shape (m,)
            The cells.
        ki : ndarray, shape (m,)
            K_i [1/s^3] per entry.
        """
        cells = np.asarray(cells, dtype=np.int64)
        ki = np.asarray(ki, dtype=float)
        m, N = cells.size, self.J.shape[2]
        t, r = self._factors(cells, ki)
        M = np.empty((m, N, N))
        log_scale = np.empty(m)
        self.evaluations += m
        _model_monodromy(self.J, self.row[cells], self.row_b[cells], t, r, M, log_scale, _RESCALE)
        return M, log_scale

    def log_rho(self, cells: np.ndarray, ki: np.ndarray) -> np.ndarray:
        """(m,) ``log rho`` of the model's monodromy at ``ki`` (+inf where it is not finite).

        Parameters
        ----------
        cells : ndarray of int, shape (m,)
            The cells.
        ki : ndarray, shape (m,)
            K_i [1/s^3].
        """
        return _log_rho(*self.monodromy(cells, ki))


def _log_rho(M: np.ndarray, log_scale: np.ndarray | float = 0.0) -> np.ndarray:
    ok = np.all(np.isfinite(M), axis=(1, 2))
    out = np.full(M.shape[0], np.inf)
    if ok.any():
        with np.errstate(divide="ignore"):
            out[ok] = np.log(np.max(np.abs(np.linalg.eigvals(M[ok])), axis=-1))
    return out + log_scale


@dataclass
class _Flat:
    """The cells of :func:`floquet_boundaries` flattened over groups."""

    settings: LoopSettings
    tables: np.ndarray
    group: np.ndarray
    comps: list
    kp: np.ndarray
    kd: np.ndarray
    kpp: np.ndarray
    kdp: np.ndarray
    guess: np.ndarray
    period: int
    stride: int = 1

    def loop(self, idx: np.ndarray, ki: np.ndarray) -> PeriodicLoop:
        return PeriodicLoop(self.settings, self.tables, self.group[idx], [self.comps[c] for c in idx], self.kp[idx],
                            self.kd[idx], np.asarray(ki, dtype=float), self.kpp[idx], self.kdp[idx], self.stride)


def check_flyable_tables(settings: LoopSettings, groups: Sequence[Group], tables: np.ndarray) -> None:
    """:class:`ParameterError` naming ``trajectory`` where a group's reference asks the vehicle's rotors for speeds
    the controller clips at some tick of the period (:func:`fbl.control.feasibility.rotor_demand`): the reference is
    then no orbit of the loop, and the monodromy along whatever orbit the clipped loop has is no K_i boundary of
    the reference (a lemniscate flown nose first too small for the yaw's drag torque: docs/floquet.md).

    Parameters
    ----------
    settings : LoopSettings
        Vehicle, plant and timing.
    groups : sequence of Group
        The cells' groups.
    tables : ndarray, shape (G, P + 1, 18)
        Each group's reference rows at the ticks of one period and the next tick.
    """
    veh = settings.vehicle
    seen: set[int] = set()
    for g, table in zip(groups, tables, strict=True):
        if id(g.trajectory) in seen:
            continue
        seen.add(id(g.trajectory))
        demand = rotor_demand(veh, table[:-1], settings.sequence)
        if not demand.flyable:
            name = trajectory_name(g.trajectory)
            raise ParameterError("trajectory", name, f"a reference {veh.name}'s rotors can fly at every tick (a "
                                 "larger or gentler path: fbl.control.feasibility.check_flyable gives the range)",
                                 f"along its period the {name} " + demand.describe(veh) + "; the reference is no "
                                 "orbit of the loop and Floquet theory has nothing to linearise about")


def _flat(settings: LoopSettings, groups: Sequence[Group], period: int, stride: int = 1) -> _Flat:
    tables = _tables(settings, groups, period)
    check_flyable_tables(settings, groups, tables)
    veh = settings.vehicle
    hover_w = veh.rotor_speeds(np.array([veh.weight]), np.zeros((1, 3)))[0]
    group = np.concatenate([np.full(g.kp.size, i) for i, g in enumerate(groups)])
    guess = np.stack([flatness_guess(settings, g.trajectory, tables[i, :1], hover_w) for i, g in enumerate(groups)])
    return _Flat(settings, tables, group, [g.compensation for g in groups for _ in range(g.kp.size)],
                 np.concatenate([g.kp for g in groups]), np.concatenate([g.kd for g in groups]),
                 np.concatenate([np.full(g.kp.size, float(g.kp_pos)) for g in groups]),
                 np.concatenate([np.full(g.kp.size, float(g.kd_pos)) for g in groups]), guess[group].copy(), period,
                 stride)


@dataclass
class _Out:
    """Per-cell results of a search (indices of :class:`_Flat`)."""

    lower: np.ndarray
    upper: np.ndarray
    code: np.ndarray
    worst: np.ndarray
    lost: np.ndarray
    orbits: int = 0
    linear: int = 0


def _search_per_ki(flat: _Flat, idx: np.ndarray, out: _Out, rtol: float, lo: np.ndarray, hi: np.ndarray,
                   floor: np.ndarray, ceiling: np.ndarray, newton_steps: int, orbit_tol: float,
                   differences: str = "central") -> None:
    """The search with an orbit and a monodromy pass per (cell, K_i) evaluated (``method="orbit-per-ki"``, its
    monodromies with the stencil ``differences``)."""
    last_y = flat.guess[idx].copy()
    last_ki = np.full(idx.size, np.nan)

    def signed(cells: np.ndarray, ki: np.ndarray) -> np.ndarray:
        cells = np.asarray(cells)
        ki = np.asarray(ki, dtype=float)
        y0 = last_y[cells].copy()
        known = np.isfinite(last_ki[cells])
        # keep K_i xi from the cell's last orbit (every axis's K_i scales with the cell's: the yaw ratio cancels)
        y0[known, XI] *= (last_ki[cells][known] / ki[known])[:, None]
        loop = flat.loop(idx[cells], ki)
        orb = periodic_orbit(loop, y0, flat.period, newton_steps, orbit_tol, restrict=loop.restrict,
                             differences=differences)
        out.orbits += cells.size
        ok = orb.residual < orbit_tol
        rho = orb.spectral_radius
        rho[~ok] = np.inf
        np.maximum.at(out.worst, idx[cells[ok]], orb.residual[ok])
        np.add.at(out.lost, idx[cells[~ok]], 1)
        # remember converged orbits for the next warm start (a cell evaluated twice keeps one of its two)
        done = np.flatnonzero(ok)
        last_y[cells[done]] = orb.y0[done]
        last_ki[cells[done]] = ki[done]
        with np.errstate(divide="ignore"):
            return np.log(rho)

    br = solve_signed(signed, lo, hi, rtol, floor, ceiling, shrink=4.0, grow=2.0)
    out.lower[idx], out.upper[idx], out.code[idx] = br.lower, br.upper, br.status


def _orbits_with_jacobians(flat: _Flat, idx: np.ndarray, ki: np.ndarray, y: np.ndarray, M_chord: np.ndarray | None,
                           steps: int, tol: float, differences: str, store: _JacobianRows, retry: bool = True
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The periodic orbits of cells ``idx`` at ``ki`` and the tick Jacobians along them.

    Newton's method on ``Phi(y) = y`` whose Jacobian is, where ``M_chord`` gives one (a model's monodromy at this
    K_i, :class:`OrbitLinearization`), that fixed matrix (chord steps: one nominal member per cell and tick), else
    the monodromy of a stencil pass; once a point's residual is below ``tol`` a stencil pass at it gives the exact
    monodromy and the tick Jacobians (the same nominal member: the same residual), each cell's into its own row of
    ``store``.  A point whose stencil pass leaves the numbers starts again, once, from the flatness guess; so does
    (``retry``) a warm start whose Newton's method ends without an orbit.  Returns ``(y0, M, rows, residual,
    found)``, ``rows`` (C,) the cells' rows of ``store`` (the caller gives them back).
    """
    C, N, P = idx.size, flat.guess.shape[1], flat.period
    y = np.array(y, dtype=float)
    warm = np.any(y != flat.guess[idx], axis=1)  # not started from the flatness guess
    rows = store.take(C)
    M_out = np.full((C, N, N), np.nan)
    res = np.full(C, np.inf)
    found = np.zeros(C, bool)
    live = np.ones(C, bool)
    has = np.zeros(C, bool) if M_chord is None else np.all(np.isfinite(M_chord), axis=(1, 2))
    Mc = np.full((C, N, N), np.nan) if M_chord is None else np.array(M_chord, dtype=float)
    ready = np.zeros(C, bool)  # a point whose residual is below tol: its stencil pass is due
    restarted = np.zeros(C, bool)
    with np.errstate(all="ignore"):
        rounds = 2 * steps + 2
        for it in range(rounds):
            cheap = np.flatnonzero(live & has & ~ready) if it < rounds - 1 else np.empty(0, int)
            if cheap.size:
                phi = orbit_pass(flat.loop(idx[cheap], ki[cheap]), y[cheap], P)
                r = relative_residual(phi, y[cheap])
                # a chord step that did not gain a factor 10 (or left the numbers): Newton's from here
                slow = ~(r < 0.1 * res[cheap]) & ~(r < tol)
                res[cheap] = r
                ready[cheap[r < tol]] = True
                go = cheap[~(r < tol) & np.isfinite(r) & ~slow]
                has[cheap[slow]] = False
                if go.size:
                    sel = np.isin(cheap, go)
                    y[go] -= newton_steps_of(Mc[go], phi[sel] - y[go])
            # the stencil passes of ready points wait for the chord steps of the others: one pass for them all
            waiting = bool(np.any(live & has & ~ready)) and it < rounds - 1
            sten = np.flatnonzero(live & (~has | (ready & ~waiting)))
            if sten.size:
                # each cell's tick Jacobians straight into its row (a cell not yet on its orbit is written over by
                # its next pass; one whose orbit is not found is not read)
                phi, M = monodromy_pass(flat.loop(idx[sten], ki[sten]), y[sten], P, store.J, differences,
                                        rows=rows[sten])
                r = relative_residual(phi, y[sten])
                res[sten] = r
                fin = np.all(np.isfinite(M), axis=(1, 2)) & np.isfinite(r)
                ok = (r < tol) & fin
                M_out[sten[ok]] = M[ok]
                found[sten[ok]] = True
                live[sten[ok]] = False
                # a point whose period left the numbers starts again from the flatness guess, once: a warm start
                # (the cell's last Newton point, far from this K_i's orbit) may lie outside its basin
                again = sten[~fin & ~restarted[sten]]
                y[again], restarted[again] = flat.guess[idx[again]], True
                live[sten[~fin & ~np.isin(sten, again)]] = False
                go = ~ok & fin
                if go.any():  # a Newton step with the exact monodromy, then chord steps with it
                    g = sten[go]
                    Mc[g], has[g], ready[g] = M[go], True, False
                    y[g] -= newton_steps_of(M[go], phi[go] - y[g])
            if not live.any():
                break
    again = np.flatnonzero(~found & ~restarted & warm) if retry else np.empty(0, np.int64)
    if again.size:  # a warm start (the cell's last Newton point, its K_i xi carried to this K_i: far from it where
        # the K_i is far) may lie outside this K_i's basin, as where the pass overflowed: once more from the guess
        store.give(rows[again])
        y[again], M_out[again], rows[again], res[again], found[again] = _orbits_with_jacobians(
            flat, idx[again], ki[again], flat.guess[idx[again]].copy(), None, steps, tol, differences, store, False)
    return y, M_out, rows, res, found


def _search_relinearized(flat: _Flat, idx: np.ndarray, out: _Out, rtol: float, lo0: np.ndarray, hi0: np.ndarray,
                         floor: np.ndarray, ceiling: np.ndarray, newton_steps: int, orbit_tol: float,
                         store: _JacobianRows, max_stages: int = 8, differences: str = "forward") -> np.ndarray:
    """The search of ``method="relinearized"`` for cells ``idx``; returns the cells it leaves to the other method.

    A model (:class:`OrbitLinearization`) proposes where to evaluate; exact evaluations (an orbit and its monodromy,
    :func:`_orbits_with_jacobians`) decide, as in ``"orbit-per-ki"``: a cell is done when its largest K_i found
    stable (orbit found, rho < 1) and its smallest found unstable (rho >= 1, or no orbit found) are within ``rtol``,
    when it is unstable at the floor with no stable K_i found ("no stable K_i"), or stable at the ceiling ("no
    upper bound").

    Stage 0 takes the tick Jacobians along one period from the flatness guess at K_0, the middle of the starting
    bracket (not an orbit: a model only), and a Newton step towards the orbit; a cell whose pass left the numbers
    takes its orbit at the floor instead (:func:`_settle_diverged`: "no stable K_i" where that is unstable, else
    its model and the stable end of its bracket).  Each stage runs the signed search
    of :func:`fbl.analysis.bisection.solve_signed` on the last model (from the starting bracket at stage 0, else
    from the cell's exact bracket, widened gently) and evaluates, in one batch, ``K (1 - rtol / 4)`` and
    ``K (1 + rtol / 4)`` about its boundary K (only the side whose exact end is not yet that near; where the model
    and the exact bracket disagree, the bracket's geometric middle; the floor or the ceiling for the statuses).
    The orbits evaluated give the next model: the secant between the cell's two newest orbits, or the affine model
    of one.  Newton's method at each point starts from the cell's last orbit with K_i xi kept, with the last
    model's monodromy as its Jacobian.
    """
    C = idx.size
    st = _SearchState(C)
    K0 = 0.5 * (lo0 + hi0)
    model, st.y_last, st.K_last, fin = _first_model(flat, idx, K0, differences, store)
    joined = _settle_diverged(flat, idx, np.flatnonzero(~fin), st, model, floor, ceiling, rtol, newton_steps,
                              orbit_tol, out, differences, store)
    live = np.union1d(np.flatnonzero(fin), joined)
    for stage in range(max_stages):
        if not live.size:
            break
        cell, pts = _proposals(model, st, live, stage, lo0, hi0, floor, ceiling, rtol, out)
        # the exact evaluations, Newton's Jacobian the model's monodromy there
        Mn, sc = model.monodromy(cell, pts)
        out.linear += cell.size
        y0 = st.y_last[cell].copy()
        y0[:, XI] *= (st.K_last[cell] / pts)[:, None]
        with np.errstate(over="ignore"):  # a far unstable point's chord overflows: Newton's own Jacobian there
            M_chord = Mn * np.exp(sc)[:, None, None]
        y_o, M, rows, res, found = _orbits_with_jacobians(flat, idx[cell], pts, y0, M_chord, newton_steps,
                                                          orbit_tol, differences, store)
        out.orbits += cell.size
        np.add.at(out.lost, idx[cell[~found]], 1)
        np.maximum.at(out.worst, idx[cell[found]], res[found])
        f = np.where(found, _log_rho(np.where(found[:, None, None], M, 0.0)), np.inf)
        st.record(cell, pts, f)
        live = _settle(st, live, idx, floor, ceiling, rtol, out)
        if not live.size or stage == max_stages - 1:
            break
        model = _next_model(model, st, live, cell, pts, found, rows, y_o, store)
    store.keep_only(np.empty(0, np.int64))
    return idx[live]


def _settle_diverged(flat: _Flat, idx: np.ndarray, cells: np.ndarray, st: _SearchState, model: OrbitLinearization,
                     floor: np.ndarray, ceiling: np.ndarray, rtol: float, newton_steps: int, orbit_tol: float,
                     out: _Out, differences: str, store: _JacobianRows) -> np.ndarray:
    """Cells ``cells`` whose first model left the numbers (so violently unstable at K_0 that one period from the
    flatness guess overflows: E-L at high K_p and low K_d): their orbit at the floor and its tick Jacobians (the
    search's stencil).  An unstable one (or none found) settles "no stable K_i" at once; a stable one becomes the
    cell's model (its rows of ``model`` taken over, its exact bracket's stable end the floor) and the cell joins the
    search, whose live cells it returns."""
    if not cells.size:
        return cells
    y, M, rows, res, found = _orbits_with_jacobians(flat, idx[cells], floor[cells], flat.guess[idx[cells]].copy(),
                                                    None, newton_steps, orbit_tol, differences, store)
    out.orbits += cells.size
    np.add.at(out.lost, idx[cells[~found]], 1)
    np.maximum.at(out.worst, idx[cells[found]], res[found])
    f = np.where(found, _log_rho(np.where(found[:, None, None], M, 0.0)), np.inf)
    stable = f < 0.0
    st.u_K[cells[~stable]], st.u_f[cells[~stable]] = floor[cells[~stable]], np.inf
    _settle(st, cells[~stable], idx, floor, ceiling, rtol, out)
    join = cells[stable]
    store.give(np.concatenate([model.row[join], rows[~stable]]))
    model.row[join] = rows[stable]
    model.ki_ref[join] = floor[join]
    st.y_last[join], st.K_last[join] = y[stable], floor[join]
    st.s_K[join], st.s_f[join] = floor[join], f[stable]
    st.model_exact[join] = True
    return join


class _SearchState:
    """The exact brackets of :func:`_search_relinearized`'s C cells and where their models stand."""

    def __init__(self, C: int) -> None:
        self.s_K, self.s_f = np.full(C, np.nan), np.full(C, np.nan)  # the largest K_i evaluated stable, its log rho
        self.u_K, self.u_f = np.full(C, np.nan), np.full(C, np.nan)  # the smallest evaluated unstable (inf: no orbit)
        self.y_last = np.empty((C, 0))  # each cell's last orbit (or Newton point) ...
        self.K_last = np.full(C, np.nan)  # ... and its K_i
        self.model_exact = np.zeros(C, bool)  # the cell's model is that of an orbit
        self.stalled = np.zeros(C, bool)  # cells whose last stage found no orbit

    def record(self, cell: np.ndarray, pts: np.ndarray, f: np.ndarray) -> None:
        """Narrow the exact brackets with the evaluations ``f`` (log rho; inf: no orbit) at ``pts`` of ``cell``
        (at most two points per cell)."""
        stable = f < 0.0
        # sign +1: the largest K_i found stable; -1: the smallest found unstable
        for side, K, F, sign in ((stable, self.s_K, self.s_f, 1.0), (~stable, self.u_K, self.u_f, -1.0)):
            c, k, fs = cell[side], pts[side], f[side]
            if not c.size:
                continue
            order = np.lexsort((sign * k, c))  # per cell, its best point last
            last = np.r_[c[order][1:] != c[order][:-1], True]
            c, k, fs = c[order][last], k[order][last], fs[order][last]
            better = ~(sign * K[c] >= sign * k)  # none yet (NaN), or beyond the one known
            K[c[better]], F[c[better]] = k[better], fs[better]


def _first_model(flat: _Flat, idx: np.ndarray, K0: np.ndarray, differences: str, store: _JacobianRows):
    """Stage 0: the tick Jacobians along one period from the flatness guess at ``K0`` (a model, not an orbit) and
    a Newton step towards the orbit; returns (model, the Newton points, K0, the cells whose pass stayed finite)."""
    P = flat.period
    rows = store.take(idx.size)
    y_g = flat.guess[idx].copy()
    phi, M = monodromy_pass(flat.loop(idx, K0), y_g, P, store.J, differences, rows=rows)
    fin = np.all(np.isfinite(M), axis=(1, 2)) & np.all(np.isfinite(phi), axis=1)
    y_last = y_g.copy()
    with np.errstate(all="ignore"):
        y_last[fin] -= newton_steps_of(M[fin], phi[fin] - y_g[fin])
    model = OrbitLinearization.on_rows(store.J, rows, K0, np.full(idx.size, -1), np.full(idx.size, np.nan))
    return model, y_last, K0.copy(), fin


def _proposals(model: OrbitLinearization, st: _SearchState, live: np.ndarray, stage: int, lo0: np.ndarray,
               hi0: np.ndarray, floor: np.ndarray, ceiling: np.ndarray, rtol: float, out: _Out):
    """Where to evaluate next: (cells, K_i), ``K (1 -+ rtol / 4)`` about the model's boundary K for each live cell
    (the side whose exact end is not yet that near; the floor or the ceiling for the statuses; where the model and
    the exact bracket disagree, the bracket's geometric middle or a step out of its one known end)."""
    s_K, u_K = st.s_K, st.u_K
    known_s, known_u = np.isfinite(s_K[live]), np.isfinite(u_K[live])
    ref = model.ki_ref[live]
    if stage == 0:
        lo, hi, widen = lo0[live], hi0[live], 4.0
    else:
        lo = np.where(known_s, s_K[live], np.maximum(ref * (1.0 - 2.0 * rtol), floor[live]))
        hi = np.where(known_u, u_K[live], np.minimum(ref * (1.0 + 2.0 * rtol), ceiling[live]))
        hi = np.maximum(hi, lo * (1.0 + 4.0 * rtol))
        widen = 1.25
    def model_log_rho(c: np.ndarray, k: np.ndarray) -> np.ndarray:
        return model.log_rho(live[c], k)

    br = solve_signed(model_log_rho, lo, hi, rtol, floor[live], ceiling[live], shrink=widen, grow=min(widen, 2.0))
    out.linear += br.evaluations
    Kh = 0.5 * (br.lower + br.upper)
    p_s = np.where(br.status == OK, Kh * (1.0 - 0.25 * rtol), np.nan)
    p_u = np.where(br.status == OK, Kh * (1.0 + 0.25 * rtol), np.nan)
    p_s = np.where(br.status == NO_STABLE_VALUE, floor[live], p_s)  # an unstable floor is the status
    p_u = np.where(br.status == NO_UNSTABLE_VALUE, ceiling[live], p_u)  # a stable ceiling too
    p_s[known_s & (s_K[live] >= p_s)] = np.nan  # that side is already near enough
    p_u[known_u & (u_K[live] <= p_u)] = np.nan
    # where the model contradicts the exact bracket: its geometric middle (or a step out of the one known end)
    lo_x = np.where(known_s, s_K[live], 0.0)
    hi_x = np.where(known_u, u_K[live], np.inf)
    bad = st.stalled[live] | ((br.status == NO_STABLE_VALUE) & known_s) | ((br.status == NO_UNSTABLE_VALUE) & known_u)
    bad |= ~np.isfinite(p_s) & ~np.isfinite(p_u)
    for p in (p_s, p_u):
        bad |= np.isfinite(p) & ~((p > lo_x) & (p < hi_x)) & ~((p == floor[live]) & ~known_s) \
            & ~((p == ceiling[live]) & ~known_u)
    mid = np.where(known_s & known_u, np.sqrt(s_K[live] * u_K[live]),
                   np.where(known_u, np.sqrt(np.maximum(u_K[live], floor[live]) * floor[live]),
                            np.minimum(1.1 * s_K[live], ceiling[live])))
    p_s[bad], p_u[bad] = mid[bad], np.nan
    # only unstable K_i known and the model wrong: the floor too, which settles "no stable K_i" at once where it is
    # unstable (E-L at high K_p and low K_d), and else brackets the boundary between the floor and the unstable end
    down = bad & known_u & ~known_s & (u_K[live] > floor[live] * (1 + 1e-12))
    p_u[down] = floor[live][down]
    cell = np.concatenate([live, live])
    pts = np.concatenate([p_s, p_u])
    use = np.isfinite(pts)
    return cell[use], pts[use]


def _settle(st: _SearchState, live: np.ndarray, idx: np.ndarray, floor: np.ndarray, ceiling: np.ndarray,
            rtol: float, out: _Out) -> np.ndarray:
    """Write the cells whose exact bracket is done (within ``rtol``, unstable at the floor with no stable K_i, or
    stable at the ceiling) into ``out``; returns the live cells left."""
    s_K, u_K = st.s_K, st.u_K
    Ls, Lu = s_K[live], u_K[live]
    ok = np.isfinite(Ls) & np.isfinite(Lu) & (Lu > Ls) & (Lu - Ls <= rtol * Ls)
    none = ~np.isfinite(Ls) & (Lu <= floor[live] * (1 + 1e-12))
    cap = ~np.isfinite(Lu) & (Ls >= ceiling[live] * (1 - 1e-12))
    for mask, code in ((ok, OK), (none, NO_STABLE_VALUE), (cap, NO_UNSTABLE_VALUE)):
        c = live[mask]
        out.lower[idx[c]] = np.where(np.isfinite(s_K[c]), s_K[c], floor[c])
        out.upper[idx[c]] = np.where(np.isfinite(u_K[c]), u_K[c], 2.0 * ceiling[c])
        out.code[idx[c]] = code
    return live[~(ok | none | cap)]


def _next_model(model: OrbitLinearization, st: _SearchState, live: np.ndarray, cell: np.ndarray, pts: np.ndarray,
                found: np.ndarray, rows: np.ndarray, y_o: np.ndarray, store: _JacobianRows) -> OrbitLinearization:
    """The next model: per live cell the orbit found nearest its boundary estimate, and the secant to its other
    orbit (this stage's other point, else the last model's orbit where that was one); a cell that found none keeps
    its model (affine about its orbit) and bisects next.  ``rows`` are this stage's rows of ``store`` (per entry of
    ``cell``); every row the new model does not read is given back."""
    C = model.row.size
    pick = np.full(C, -1)
    other = np.full(C, -1)
    hit = np.flatnonzero(found)  # each cell's first orbit found this stage, and its second (at most two)
    _, at = np.unique(cell[hit], return_index=True)
    is_first = np.zeros(hit.size, bool)
    is_first[at] = True
    pick[cell[hit[is_first]]] = hit[is_first]
    other[cell[hit[~is_first]]] = hit[~is_first]
    keep = live[pick[live] >= 0]
    stay = live[pick[live] < 0]  # nothing found this stage: keep the model, and bisect next
    st.stalled[:] = False
    st.stalled[stay] = True
    if not keep.size:
        store.give(rows)
        return model
    row, ki_a = np.full(C, -1), np.full(C, np.nan)
    row_b, ki_b = np.full(C, -1), np.full(C, np.nan)
    jp = pick[keep]
    row[keep], ki_a[keep] = rows[jp], pts[jp]
    two = other[keep] >= 0
    row_b[keep[two]], ki_b[keep[two]] = rows[other[keep][two]], pts[other[keep][two]]
    prev = keep[~two & st.model_exact[keep]]
    row_b[prev], ki_b[prev] = model.row[prev], model.ki_ref[prev]
    row[stay], ki_a[stay] = model.row[stay], model.ki_ref[stay]  # the old model, affine about its orbit
    new = OrbitLinearization.on_rows(store.J, row, ki_a, row_b, ki_b)
    store.keep_only(new.rows_in_use)
    st.model_exact[keep] = True
    st.y_last[keep], st.K_last[keep] = y_o[jp], pts[jp]
    return new


#: The methods of :func:`floquet_boundaries`.
METHODS = ("relinearized", "orbit-per-ki")


def floquet_boundaries(settings: LoopSettings, groups: Sequence[Group], period: int, rtol: float = 1e-3,
                       bracket: tuple[float, float] = (0.05, 1.2), ki_floor: float = 1e-4, ki_ceiling: float = 1e3,
                       newton_steps: int = 8, orbit_tol: float = 1e-10, method: str = "relinearized",
                       chunk: int = 16, differences: str = "forward",
                       jacobian_stride: int = JACOBIAN_STRIDE) -> FloquetBoundaries:
    """The largest K_i at which each cell's periodic orbit is stable (rho(M) < 1), for all cells at once.

    The search of :func:`fbl.analysis.linear_engine.ki_boundaries` (bracket, floor and ceiling as fractions of
    K_p K_d) on ``log rho``.  An orbit whose residual stays above ``orbit_tol`` counts as unstable at that K_i and
    its residual is reported.

    ``method="orbit-per-ki"``: every evaluation solves the orbit at that K_i (:func:`periodic_orbit`, warm started
    from the cell's previous orbit with ``K_i xi`` kept) and takes its monodromy (a stencil pass per Newton step).
    ``method="relinearized"`` (the default): a few orbits per cell, each with its tick Jacobians, and the whole search
    on the monodromy those give at any K_i (:class:`OrbitLinearization`), re-linearised at the boundary found until
    the model that judges the final bracket was linearised near enough to it (:func:`_search_relinearized`); a cell
    it cannot settle (an orbit not found, too many stages) is searched by the other method, with the same stencil.
    Both give the same boundaries within the search's tolerance (``tests/analysis/test_floquet.py``).

    Parameters
    ----------
    settings : LoopSettings
        Vehicle, plant and timing.
    groups : sequence of Group
        Cells grouped by (trajectory, compensation, position gains); each trajectory must repeat after
        ``period`` ticks.
    period : int
        Ticks per period of the references.
    rtol : float, default 1e-3
        Relative width of the final brackets.
    bracket, ki_floor, ki_ceiling
        As :func:`fbl.analysis.linear_engine.ki_boundaries`.
    newton_steps : int, default 8
        Newton updates per orbit.
    orbit_tol : float, default 1e-10
        The relative residual an orbit must reach.
    method : str, default "relinearized"
        :data:`METHODS`.
    chunk : int, default 16
        Cells searched together by ``"relinearized"``.  Each orbit's P tick Jacobians (P N^2 8 bytes: 13 MB at
        P = 3060, N = 23) are kept in rows of the thread's pool (:class:`_JacobianRows`, four per cell of a chunk:
        830 MB there), reused by the next chunk and the next search of the same shape, and held until a search of
        another shape replaces it or the thread ends; the boundaries do not depend on the chunk
        (``tests/analysis/test_jacobian_rows.py``).
    differences : str, default "forward"
        The tick Jacobians of ``"relinearized"`` (and of the cells it leaves to the other method):
        ``"forward"`` (N + 1 members per cell and tick) or ``"central"`` (2 N + 1, the stencil of
        ``method="orbit-per-ki"``); their boundaries agree to about 1e-8 relative (``tests/analysis/test_floquet.py``).
    jacobian_stride : int, default :data:`JACOBIAN_STRIDE`
        Tick Jacobians by the stencil at every ``jacobian_stride``-th tick, the others interpolated
        (:class:`PeriodicLoop`'s ``stride``; 1: every tick's).

    Returns
    -------
    FloquetBoundaries
    """
    rtol = check_rtol(rtol)
    check_choice("method", method, METHODS)
    check_choice("differences", differences, ("central", "forward"))
    if settings.allocation in LAG_BASE:
        raise ParameterError("allocation", settings.allocation, "an allocation without motor-lag inversion "
                             "(the Floquet engine starts its orbits from the flatness guess)")
    if not groups:
        raise ParameterError("groups", [], "at least one group of cells")
    if int(chunk) < 1:
        raise ParameterError("chunk", chunk, "cells >= 1")
    period = int(period)
    flat = _flat(settings, groups, period, check_stride(jacobian_stride))
    C = flat.kp.size
    out = _Out(np.full(C, np.nan), np.full(C, np.nan), np.full(C, OK, dtype=object), np.zeros(C), np.zeros(C, int))
    kpkd = flat.kp * flat.kd
    lo, hi = bracket[0] * kpkd, bracket[1] * kpkd
    floor, ceiling = ki_floor * kpkd, ki_ceiling * kpkd
    rest = np.arange(C)
    if method == "relinearized":
        left = []
        # each chunk's model holds at most two orbits per cell and a stage evaluates at most two points per cell
        store = _jacobian_rows(4 * min(int(chunk), C), period, flat.guess.shape[1])
        for start in range(0, C, int(chunk)):
            c = np.arange(start, min(start + int(chunk), C))
            left.append(_search_relinearized(flat, c, out, rtol, lo[c], hi[c], floor[c], ceiling[c], newton_steps,
                                             orbit_tol, store, differences=differences))
        rest = np.concatenate(left)
    if rest.size:  # the cells the relinearized search left, with its stencil; the method itself, central
        _search_per_ki(flat, rest, out, rtol, lo[rest], hi[rest], floor[rest], ceiling[rest], newton_steps,
                       orbit_tol, differences if method == "relinearized" else "central")
    status = np.array([STATUS_OF_CODE[s] for s in out.code], dtype=object)
    ki = 0.5 * (out.lower + out.upper)
    ki[status == STATUS_NO_STABLE] = 0.0
    ki[status == STATUS_NO_UPPER] = out.upper[status == STATUS_NO_UPPER]
    return FloquetBoundaries(ki, out.lower, out.upper, status.astype(str), out.worst, out.lost, period, out.orbits,
                             out.linear, int(rest.size) if method == "relinearized" else 0)


def period_ticks(trajectory: object, rate: float) -> int:
    """The reference's period in control ticks, refusing one that is not a whole number of them.

    Parameters
    ----------
    trajectory : Trajectory
        A reference with a ``period`` [s] (the shapes of :mod:`trajectories.shapes`).
    rate : float
        Control rate [Hz].
    """
    T = getattr(trajectory, "period", None)
    if T is None:
        raise ParameterError("trajectory", getattr(trajectory, "name", type(trajectory).__name__),
                             "a periodic reference (a shape with a period) for the Floquet theory")
    ticks = float(T) * float(rate)
    P = int(round(ticks))
    if P < 1 or abs(ticks - P) > 1e-6 * max(ticks, 1.0):
        raise ParameterError("period", f"{T:.9g} s = {ticks:.9g} ticks at {rate:g} Hz",
                             "a whole number of control ticks (--peak-tilt rounds the period to a whole 20 ms)")
    return P


def periodic_boundary(settings: LoopSettings, trajectory: object, compensation: object, kp: float, kd: float,
                      kp_pos: float, kd_pos: float, rtol: float = 1e-4,
                      bracket: tuple[float, float] = (0.05, 1.2)) -> dict:
    """One cell's Floquet K_i boundary on a periodic reference, as the output of ``fbl boundary`` reports it.

    Parameters
    ----------
    settings : LoopSettings
        Vehicle, plant and timing.
    trajectory : Trajectory
        The periodic reference (:func:`period_ticks`).
    compensation : str or callable
        The compensation.
    kp, kd, kp_pos, kd_pos : float
        Attitude and position gains.
    rtol : float, default 1e-4
        Relative width of the final bracket.
    bracket : (float, float), default (0.05, 1.2)
        The starting bracket as fractions of K_p K_d.

    Returns
    -------
    dict
        ``ki`` [1/s^3], ``status``, ``period_ticks``, ``orbit_residual`` (the largest of the orbits found),
        ``orbits`` (evaluated) and ``orbits_not_found``.
    """
    P = period_ticks(trajectory, settings.rate)
    g = Group(trajectory, compensation, np.array([float(kp)]), np.array([float(kd)]), float(kp_pos),  # type: ignore[arg-type]
              float(kd_pos))
    fb = floquet_boundaries(settings, [g], P, rtol=rtol, bracket=bracket)
    return {"ki": float(fb.ki[0]), "status": str(fb.status[0]), "period_ticks": P,
            "orbit_residual": float(fb.residual[0]), "orbits": int(fb.evaluations),
            "orbits_not_found": int(fb.orbits_not_found[0])}


def growth_rates(settings: LoopSettings, trajectory: object, compensation: object, kp: float, kd: float,
                 kp_pos: float, kd_pos: float, ki: np.ndarray, orbit_tol: float = 1e-10) -> np.ndarray:
    """The growth rate ``sigma = ln rho(M) / (P h)`` [1/s] of one cell's periodic orbit at each K_i: the mean
    exponential rate per second at which the worst deviation from the orbit grows over a period (the periodic
    analogue of ``ln rho(tick map) / h`` at a relative equilibrium).

    Parameters
    ----------
    settings, trajectory, compensation, kp, kd, kp_pos, kd_pos
        The cell, as :func:`periodic_boundary` takes it.
    ki : ndarray, shape (K,)
        Integral gains [1/s^3].
    orbit_tol : float, default 1e-10
        The relative residual an orbit must reach; NaN where it is not found.

    Returns
    -------
    ndarray, shape (K,)
    """
    orb = _cell_orbits(settings, trajectory, compensation, kp, kd, kp_pos, kd_pos, ki, orbit_tol)
    with np.errstate(divide="ignore"):
        sigma = np.log(orb.spectral_radius) * settings.rate / orb.period
    return np.where(orb.residual < orbit_tol, sigma, np.nan)


def floquet_multipliers(settings: LoopSettings, trajectory: object, compensation: object, kp: float, kd: float,
                        kp_pos: float, kd_pos: float, ki: np.ndarray, orbit_tol: float = 1e-10) -> np.ndarray:
    """The dominant Floquet multiplier (the monodromy's eigenvalue of largest modulus, ``exp(sigma P h)`` in
    modulus) of one cell's periodic orbit at each K_i: where it leaves the unit circle says how the orbit loses
    stability (a complex pair: a Neimark-Sacker bifurcation, a torus about the orbit; real +1: a fold; real -1:
    period doubling).

    Parameters
    ----------
    settings, trajectory, compensation, kp, kd, kp_pos, kd_pos
        The cell, as :func:`periodic_boundary` takes it.
    ki : ndarray, shape (K,)
        Integral gains [1/s^3].
    orbit_tol : float, default 1e-10
        The relative residual an orbit must reach; NaN where it is not found.

    Returns
    -------
    ndarray of complex, shape (K,)
    """
    orb = _cell_orbits(settings, trajectory, compensation, kp, kd, kp_pos, kd_pos, ki, orbit_tol)
    ev = np.linalg.eigvals(np.where(np.isfinite(orb.monodromy), orb.monodromy, 0.0))
    lam = ev[np.arange(ev.shape[0]), np.argmax(np.abs(ev), axis=1)]
    return np.where(orb.residual < orbit_tol, lam, np.nan + 0j)


def _cell_orbits(settings: LoopSettings, trajectory: object, compensation: object, kp: float, kd: float,
                 kp_pos: float, kd_pos: float, ki: np.ndarray, orbit_tol: float) -> PeriodicOrbits:
    """One cell's periodic orbits at each K_i, from the flatness guess, central differences at every tick."""
    ki = np.atleast_1d(np.asarray(ki, dtype=float))
    P = period_ticks(trajectory, settings.rate)
    g = Group(trajectory, compensation, np.full(ki.size, float(kp)), np.full(ki.size, float(kd)),  # type: ignore[arg-type]
              float(kp_pos), float(kd_pos))
    flat = _flat(settings, [g], P)
    loop = flat.loop(np.arange(ki.size), ki)
    return periodic_orbit(loop, flat.guess.copy(), P, tol=orbit_tol, restrict=loop.restrict)
