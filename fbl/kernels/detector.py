"""The divergence detector's kernels: the growth-rate fit of one envelope row, and the early-verdict rule.

One fit, :func:`_log_fit_k`, serves both the final verdict (:func:`fbl.sim.detector.growth_rate`, through
:func:`_growth_rates_b`) and the early rule (:func:`_early_k`, inside both fused loops and
:func:`fbl.sim.detector.early_decision`): the least-squares slope of ``log(envelope)`` against the windows'
mid times and its standard error from the residuals.  Its sums are numpy's pairwise summation
(:func:`_pairwise_k`, the order ``ndarray.sum`` adds a row in), so the fit gives the numbers the detector's
numpy formulation gave, bit for bit.  The rules themselves are described in :mod:`fbl.sim.detector`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.kernels.handover import EarlyConstants
from fbl.kernels.jit import compiled_only

# what _pairwise_k sums: the entries of a row of the fit (zero where a window is not used)
_T, _Y, _SXY, _SXX, _RES = range(5)
#: numpy's pairwise summation: blocks up to this many entries are summed with 8 accumulators
_PW_BLOCK = 128


@compiled_only(cache=True, error_model="numpy")
def _entry_k(kind: int, env: np.ndarray, w: int, start: int, window: float, tm: float, ym: float,
             slope: float) -> float:
    """Entry w of the fit's row ``kind`` (``_T`` mid times [s], ``_Y`` log envelope, ``_SXY``, ``_SXX``, ``_RES``
    the centred products and squared residuals); 0 where window w is not fitted (before ``start``, not finite
    or not positive)."""
    v = env[w]
    use = w >= start and np.isfinite(v) and v > 0
    t = (w + 0.5) * window
    y = np.log(v) if use else 0.0
    if kind == _T:
        return t if use else 0.0
    if kind == _Y:
        return y
    dt = t - tm if use else 0.0
    if kind == _SXY:
        return dt * (y - ym)
    if kind == _SXX:
        return dt * dt
    r = y - ym - slope * dt
    return r * r if use else 0.0


@compiled_only(cache=True, error_model="numpy")
def _block_sum_k(kind: int, env: np.ndarray, lo: int, n: int, start: int, window: float, tm: float, ym: float,
                 slope: float) -> float:
    """numpy's sum of a block of n <= ``_PW_BLOCK`` entries: sequential below 8, else 8 accumulators."""
    if n < 8:
        s = 0.0
        for w in range(lo, lo + n):
            s += _entry_k(kind, env, w, start, window, tm, ym, slope)
        return s
    r0 = _entry_k(kind, env, lo, start, window, tm, ym, slope)
    r1 = _entry_k(kind, env, lo + 1, start, window, tm, ym, slope)
    r2 = _entry_k(kind, env, lo + 2, start, window, tm, ym, slope)
    r3 = _entry_k(kind, env, lo + 3, start, window, tm, ym, slope)
    r4 = _entry_k(kind, env, lo + 4, start, window, tm, ym, slope)
    r5 = _entry_k(kind, env, lo + 5, start, window, tm, ym, slope)
    r6 = _entry_k(kind, env, lo + 6, start, window, tm, ym, slope)
    r7 = _entry_k(kind, env, lo + 7, start, window, tm, ym, slope)
    i = 8
    while i < n - n % 8:
        r0 += _entry_k(kind, env, lo + i, start, window, tm, ym, slope)
        r1 += _entry_k(kind, env, lo + i + 1, start, window, tm, ym, slope)
        r2 += _entry_k(kind, env, lo + i + 2, start, window, tm, ym, slope)
        r3 += _entry_k(kind, env, lo + i + 3, start, window, tm, ym, slope)
        r4 += _entry_k(kind, env, lo + i + 4, start, window, tm, ym, slope)
        r5 += _entry_k(kind, env, lo + i + 5, start, window, tm, ym, slope)
        r6 += _entry_k(kind, env, lo + i + 6, start, window, tm, ym, slope)
        r7 += _entry_k(kind, env, lo + i + 7, start, window, tm, ym, slope)
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        s += _entry_k(kind, env, lo + i, start, window, tm, ym, slope)
        i += 1
    return s


@compiled_only(cache=True, error_model="numpy")
def _half_k(n: int) -> int:
    """Where numpy splits n > ``_PW_BLOCK`` entries: half, rounded down to a multiple of 8."""
    n2 = n // 2
    return n2 - n2 % 8


@compiled_only(cache=True, error_model="numpy")
def _pairwise_k(kind: int, env: np.ndarray, lo: int, n: int, start: int, window: float, tm: float, ym: float,
                slope: float) -> float:
    """The sum of entries lo .. lo + n - 1 of row ``kind`` in numpy's pairwise order (``np.add.reduce``):
    blocks of up to ``_PW_BLOCK`` by :func:`_block_sum_k`, larger ranges split in two (:func:`_half_k`) and the
    halves' sums added.  Written with an explicit stack, not recursion (numba's cache cannot reload a recursive
    kernel)."""
    if n <= _PW_BLOCK:
        return _block_sum_k(kind, env, lo, n, start, window, tm, ym, slope)
    f_lo = np.empty(64, np.int64)  # frames: range, stage (0 new, 1 left half running, 2 right half running)
    f_n = np.empty(64, np.int64)
    f_stage = np.zeros(64, np.int64)
    f_left = np.zeros(64)
    depth = 0
    f_lo[0], f_n[0], f_stage[0] = lo, n, 0
    v = 0.0
    while depth >= 0:
        if f_n[depth] <= _PW_BLOCK:
            v = _block_sum_k(kind, env, f_lo[depth], f_n[depth], start, window, tm, ym, slope)
            depth -= 1
            while depth >= 0:  # hand v up: to a frame waiting for its left half, or add it to a left half
                if f_stage[depth] == 1:
                    f_left[depth] = v
                    f_stage[depth] = 2
                    n2 = _half_k(f_n[depth])
                    f_lo[depth + 1], f_n[depth + 1], f_stage[depth + 1] = f_lo[depth] + n2, f_n[depth] - n2, 0
                    depth += 1
                    break
                v = f_left[depth] + v
                depth -= 1
        else:
            f_stage[depth] = 1
            f_lo[depth + 1], f_n[depth + 1], f_stage[depth + 1] = f_lo[depth], _half_k(f_n[depth]), 0
            depth += 1
    return v


@njit(cache=True, error_model="numpy")
def _fit_start_k(n: int, fit_from: float) -> int:
    """The first window fitted of n: ``floor(fit_from n)``, but at least the last 3 (short runs that stopped)."""
    return min(int(np.floor(fit_from * n)), max(n - 3, 0))


@njit(cache=True, error_model="numpy")
def _log_fit_k(env: np.ndarray, start: int, n: int, window: float):
    """(slope [1/s], its standard error [1/s], windows fitted m) of log(env) over windows start .. n-1 of one axis.

    ``env`` (>= n,) the axis's windowed maxima [rad], window w centred at ``(w + 0.5) window`` [s]; windows
    that are not finite or not positive are skipped.  Least squares: slope = S_ty / S_tt of the centred sums;
    SE = sqrt(sum(residual^2) / max(m - 2, 1) / S_tt).  Fewer than 3 windows: NaN slope and SE.
    """
    m = 0
    for w in range(start, n):
        if np.isfinite(env[w]) and env[w] > 0:
            m += 1
    if m < 3:
        return np.nan, np.nan, m
    zero = m - m  # the rows' kinds and the first window as run-time int64, not Literal[int]: one compiled sum
    tm = _pairwise_k(_T + zero, env, zero, n, start, window, 0.0, 0.0, 0.0) / m
    ym = _pairwise_k(_Y + zero, env, zero, n, start, window, 0.0, 0.0, 0.0) / m
    sxx = _pairwise_k(_SXX + zero, env, zero, n, start, window, tm, ym, 0.0)
    slope = _pairwise_k(_SXY + zero, env, zero, n, start, window, tm, ym, 0.0) / sxx
    res = _pairwise_k(_RES + zero, env, zero, n, start, window, tm, ym, slope)
    return slope, np.sqrt(res / max(m - 2, 1) / sxx), m


@njit(cache=True, error_model="numpy")
def _growth_rates_b(env: np.ndarray, window: float, fit_from: float, out: np.ndarray) -> None:
    """out[r] = the growth rate [1/s] of row r of env (R, W): the fit over the last (1 - fit_from) of the row's
    valid (finite, positive) windows, at least the last 3; NaN with fewer than 3."""
    for r in range(env.shape[0]):
        row = env[r]
        n_valid = 0
        for w in range(row.shape[0]):
            if np.isfinite(row[w]) and row[w] > 0:
                n_valid += 1
        out[r] = _log_fit_k(row, _fit_start_k(n_valid, fit_from), row.shape[0], window)[0]


@compiled_only(cache=True, error_model="numpy")
def _early_k(env: np.ndarray, n: int, window: float, c: EarlyConstants) -> int:
    """The early decision for one member: 0 fly on, 1 certainly stable, 2 certainly unstable.

    ``env`` (3, W) its envelope with windows 0 .. n-1 complete; ``c`` the rule's constants
    (:meth:`fbl.sim.detector.DetectorSettings.early_constants`).  The fit is :func:`_log_fit_k` over the
    windows :func:`fbl.sim.detector.growth_rate` fits of those n.
    """
    if not c.early or n < c.n_min:
        return 0
    stable_axes = 0
    for i in range(3):
        last = env[i, n - 1]
        if not np.isfinite(last):
            return 0
        if last <= c.floor:
            stable_axes += 1
            continue
        slope, se, m = _log_fit_k(env[i], _fit_start_k(n, c.fit_from), n, window)
        if m < 3:
            return 0
        peak = 0.0
        for w in range(n):
            peak = max(peak, env[i, w])
        if last > c.amplitude and slope - c.z * se > c.sigma_tol:
            return 2
        if last <= c.decay * peak and slope + c.z * se < -c.margin:
            stable_axes += 1
    return 1 if stable_axes == 3 else 0
