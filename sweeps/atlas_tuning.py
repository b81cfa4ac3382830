"""The atlas's reference tuning refined off the grid: a property of the vehicle, not of the grid it was found on.

:func:`reference_tuning` picks, at each tilt, the grid cell that meets its rule (flyable, PD damping
ratio zeta = K_d / (2 sqrt(K_p)) in :data:`sweeps.atlas.ZETA_BAND`, single-axis phase margin >= 45 deg at K_i half
the c-E-L boundary) with the largest crossover; where no flyable cell reaches 45 deg, the one with the largest
phase margin.  That cell depends on the grid: the X500's tuning is 269/36.2 on the default 32 x 32 grid and
195/25.4 on a 16 x 16 one, with penalties -0.7 % and +7.6 % at 30 deg.  :func:`refine` finds the same rule's optimum
over the continuous (K_p, zeta) plane, each candidate's c-E-L K_i boundary computed by the linear engine at its
own gains (:mod:`fbl.analysis.linear_engine`), independently of the atlas's grid:

* the constraints, as on the grid: c-E-L has a stable K_i > 0, ``K_p e_ref <= alpha_max`` (authority), every root
  of ``s^3 + K_d s^2 + K_p s + K_i/2`` has a real part <= ``-sqrt(K_p,pos)`` (fast enough), zeta in the band, and
  for the main rule a phase margin >= 45 deg (that of :func:`sweeps.atlas.phase_margin`, with the crossover
  solved to 1e-10 by bisection between the samples that bracket it instead of interpolated);
* at a fixed zeta the crossover grows and the phase margin falls with K_p, the authority and phase-margin
  constraints bound K_p above and the speed constraint below; so the main rule's best K_p at that zeta is the
  largest K_p that keeps the upper constraints, and the fallback's (largest phase margin) the smallest K_p that is
  fast enough.  That K_p is found by multisection in log K_p (all zetas and tilts in one batched linearisation per
  round) to :data:`KP_TOL`;
* over zeta the profile is evaluated at :data:`N_ZETA` values across the band (K_p to 1e-2), then maximised by
  golden section in +-1 spacing about the best of them, to :data:`ZETA_TOL`.

The atlas's grid is not used: two atlases of the same vehicle, plant and helix give the same tuning whatever their
grids.  The rule applied is decided the same way: the main rule where some zeta of the band has a K_p that meets
it, else the largest phase margin; where no zeta of the band has a flyable K_p at all, the band is widened to
[0.05, 10] (said in the rule).  Cost: about 3 000 linearised cells for four tilts (the default atlas has 8 192).

**On a periodic path** (an atlas of ``trajectory`` lissajous, circle-fixed-heading or lemniscate) the tuning is
the vehicle's on the yaw-tangent helix of the same tilt and size: the rule's c-E-L boundaries are the helix's,
where the search's thousands of candidates cost one batched linearisation and not thousands of Floquet
boundaries (c-E-L equals N-E, and its boundary moves little with the path: 16 255 on the 2 s figure-eight at 20
deg against 16 256 at hover for paper-x 400/40, docs/floquet.md), while E-L's penalty at the tuning is the path's,
from Floquet theory (:func:`fbl.analysis.penalty.periodic_el_penalty`).  The grid's pick (``grid_cell``) is the
path's own atlas's.
"""

from __future__ import annotations

import numpy as np

from fbl.analysis.linear_engine import STATUS_OK, Group, ki_boundaries, linearize_groups
from fbl.analysis.penalty import el_penalty, periodic_el_penalty
from sweeps.atlas import E_REF, ZETA_BAND, Atlas, default_gain_ranges, phase_margin

__all__ = ["KP_TOL", "ZETA_TOL", "N_ZETA", "reference_tuning", "refine", "exact_phase_margin", "cel_boundary"]

#: The tolerance of the best K_p at each zeta, in log K_p (a relative 1e-4).
KP_TOL = 1e-4
#: The final spacing of the zeta lattice.
ZETA_TOL = 1e-3
#: Damping ratios per lattice.
N_ZETA = 9
#: K_p values per multisection round and zeta (the bracket shrinks by 1 / (N + 1) a round).
_N_SECT = 5
#: The coarse lattice's tolerance in log K_p, and the half-width in log K_p of the bracket about a neighbour's K_p
#: in which the golden-section steps search (the full bracket again where the transition is not inside).
_COARSE_TOL = 1e-2
_NEAR = 0.25
_ZETA_OPEN = (0.05, 10.0)


def exact_phase_margin(kp: np.ndarray, ki: np.ndarray, kd: np.ndarray, tau: float,
                       h: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sweeps.atlas.phase_margin` with the crossover solved, not interpolated.

    The highest crossing of ``|L| = 1`` below the Nyquist frequency is bracketed on phase_margin's log grid, then
    bisected in log w to 1e-10; the phase is the unwrapped grid phase at the lower sample plus the (small) angle
    of ``L(w_c) / L(w_lo)``.

    Parameters
    ----------
    kp, ki, kd : ndarray, shape (M,)
        Gains [1/s^2], [1/s^3], [1/s].
    tau : float
        Motor time constant [s].
    h : float
        Control period [s].

    Returns
    -------
    pm_deg, wc : ndarray, shape (M,)
        NaN where |L| never crosses 1.
    """
    kp, ki, kd = (np.atleast_1d(np.asarray(x, dtype=float))[:, None] for x in (kp, ki, kd))

    def L(w: np.ndarray) -> np.ndarray:
        s = 1j * w
        return (kd * s ** 2 + kp * s + ki) / (s ** 3 * (1 + tau * s)) * np.exp(-s * h / 2)

    w = np.geomspace(1e-2, np.pi / h * (1 - 1e-9), 4000)
    Lg = L(w[None, :])
    above = np.abs(Lg) >= 1.0
    cross = above[:, :-1] & ~above[:, 1:]
    ok = cross.any(axis=1)
    j = np.where(ok, cross.shape[1] - 1 - np.argmax(cross[:, ::-1], axis=1), 0)
    lo, hi = np.log(w[j])[:, None], np.log(w[j + 1])[:, None]
    for _ in range(60):  # log-w bisection: the bracket shrinks 2^60-fold
        mid = 0.5 * (lo + hi)
        big = np.abs(L(np.exp(mid))) >= 1.0
        lo, hi = np.where(big, mid, lo), np.where(big, hi, mid)
    wc = np.exp(0.5 * (lo + hi))
    rows = np.arange(Lg.shape[0])
    phase = np.unwrap(np.angle(Lg), axis=1)[rows, j] + np.angle(L(wc)[:, 0] / Lg[rows, j])
    pm = (np.degrees(phase) + 180.0 + 180.0) % 360.0 - 180.0
    wc = wc[:, 0]
    return np.where(ok, pm, np.nan), np.where(ok, wc, np.nan)


def cel_boundary(a: Atlas, tilt_index: np.ndarray | int, kp: np.ndarray, kd: np.ndarray,
                 rtol: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """c-E-L's K_i boundary [1/s^3] and its status at gain pairs off the grid, at tilts of the atlas (its plant,
    helix, position gains and timing): one batched linearisation, one group per tilt.

    Parameters
    ----------
    a : Atlas
        The atlas.
    tilt_index : int or ndarray of int, shape (M,)
        Index into ``a.tilts_deg`` of each pair.
    kp, kd : ndarray, shape (M,)
        Gain pairs [1/s^2], [1/s].
    rtol : float, default 1e-4
        Relative tolerance of each boundary (the atlas's default).
    """
    kp, kd = np.atleast_1d(np.asarray(kp, float)), np.atleast_1d(np.asarray(kd, float))
    tix = np.broadcast_to(np.asarray(tilt_index, dtype=int), kp.shape)
    groups, order = [], []
    for t in np.unique(tix):
        idx = np.flatnonzero(tix == t)
        # on a periodic path's atlas too: the helix of the same tilt and size (module docstring)
        groups.append(Group(a.helix(int(t)), "cel", kp[idx], kd[idx], a.kp_pos, a.kd_pos))
        order.append(idx)
    b = ki_boundaries(linearize_groups(a.settings, groups), rtol)
    perm = np.concatenate(order)
    ki, status = np.empty(kp.size), np.empty(kp.size, dtype=object)
    ki[perm], status[perm] = np.asarray(b.ki, dtype=float), np.asarray(b.status)
    return ki, status


def _evaluate(a: Atlas, tix: np.ndarray, kp: np.ndarray, zeta: np.ndarray, min_pm_deg: float) -> dict:
    """Every constraint and the loop's numbers at gain pairs (K_p, zeta) at tilt indices ``tix``."""
    kd = 2.0 * zeta * np.sqrt(kp)
    ki_b, status = cel_boundary(a, tix, kp, kd)
    ki = 0.5 * ki_b
    pm, wc = exact_phase_margin(kp, ki, kd, float(a.vehicle.motor_time_constant), 1.0 / a.settings.rate)
    comp = np.zeros(kp.shape + (3, 3))
    comp[:, 0, 0], comp[:, 0, 1], comp[:, 0, 2] = -kd, -kp, -ki
    comp[:, 1, 0] = comp[:, 2, 1] = 1.0
    slowest = np.max(np.linalg.eigvals(comp).real, axis=-1)
    cel_ok = (status == STATUS_OK) & (ki_b > 0) & np.isfinite(wc) & np.isfinite(pm)
    upper = cel_ok & (kp * E_REF <= float(np.min(a.alpha_max[:2])))
    fast = slowest <= -np.sqrt(a.kp_pos)
    # "not_slow" holds above a K_p (where c-E-L has no boundary, the upper predicates decide): the one to bisect
    return {"kp": kp, "kd": kd, "ki": ki, "pm": pm, "wc": wc, "upper": upper, "upper_pm": upper & (pm >= min_pm_deg),
            "fast": fast & cel_ok, "not_slow": fast | ~cel_ok}


def _transition(a: Atlas, tix: np.ndarray, zeta: np.ndarray, lo: np.ndarray, hi: np.ndarray, key: str,
                min_pm_deg: float, below: bool, tol: float) -> np.ndarray:
    """Per (tilt, zeta): log K_p of the transition of the monotone predicate ``key`` in [lo, hi] (log K_p), to
    ``tol``: with ``below`` the largest K_p where it holds (it holds below), else the smallest (it holds above);
    NaN where it holds nowhere in the bracket; an end of the bracket where it holds everywhere."""
    ends = _evaluate(a, np.concatenate([tix, tix]), np.exp(np.concatenate([lo, hi])), np.concatenate([zeta, zeta]),
                     min_pm_deg)[key]
    at_lo, at_hi = ends[: lo.size], ends[lo.size:]
    good_end = np.where(below, at_hi, at_lo)  # holds over the whole bracket
    none = np.where(below, ~at_lo, ~at_hi)
    lo, hi = lo.copy(), hi.copy()
    live = ~good_end & ~none
    while np.any(live) and np.max((hi - lo)[live]) > tol:
        f = np.arange(1, _N_SECT + 1) / (_N_SECT + 1)
        pts = lo[live, None] + (hi - lo)[live, None] * f[None, :]
        n = pts.shape[1]
        ok = _evaluate(a, np.repeat(tix[live], n), np.exp(pts.ravel()), np.repeat(zeta[live], n),
                       min_pm_deg)[key].reshape(-1, n)
        holds_at = ok if below else ~ok  # True on the low side of the transition
        # the low side ends at the last point where it holds (monotone: the first point where it does not)
        k = np.where(holds_at.all(axis=1), n, np.argmin(holds_at, axis=1))
        grid = np.concatenate([lo[live, None], pts, hi[live, None]], axis=1)
        rows = np.arange(grid.shape[0])
        lo[live], hi[live] = grid[rows, k], grid[rows, k + 1]
    out = np.where(below, lo, hi)
    out = np.where(good_end, np.where(below, hi, lo), out)
    return np.where(none, np.nan, out)


def _profile(a: Atlas, tix: np.ndarray, zeta: np.ndarray, lo: np.ndarray, hi: np.ndarray, rule: str,
             min_pm_deg: float, tol: float = KP_TOL) -> dict:
    """At each (tilt, zeta), the rule's best K_p (searched in [lo, hi], log K_p) and the loop's numbers there:
    ``value`` (the crossover for the main rule, the phase margin for the fallback; -inf where none), ``x`` (log
    K_p; NaN where none) and ``at_end`` (the transition is at an end of the bracket: it may lie outside)."""
    if rule == "pm":  # the largest K_p keeping authority and 45 deg, then fast enough there
        x = _transition(a, tix, zeta, lo, hi, "upper_pm", min_pm_deg, below=True, tol=tol)
        need = "fast"
    else:  # the smallest K_p fast enough, then within authority there
        x = _transition(a, tix, zeta, lo, hi, "not_slow", min_pm_deg, below=False, tol=tol)
        need = "upper"
    have = np.isfinite(x)
    e = _evaluate(a, tix, np.exp(np.where(have, x, lo)), zeta, min_pm_deg)
    ok = have & e[need] & e["upper"]
    e["value"] = np.where(ok, e["wc"] if rule == "pm" else e["pm"], -np.inf)
    e["x"] = np.where(have, x, np.nan)
    e["at_end"] = have & ((x <= lo) | (x >= hi))
    e["zeta"] = zeta
    return e


def _profile_near(a: Atlas, tix: np.ndarray, zeta: np.ndarray, centre: np.ndarray, full: tuple[float, float],
                  rule: str, min_pm_deg: float) -> dict:
    """:func:`_profile` in a bracket of +-:data:`_NEAR` about ``centre`` (log K_p), and again in the ``full``
    bracket where the transition is at its end or nowhere in it."""
    lo, hi = np.maximum(centre - _NEAR, full[0]), np.minimum(centre + _NEAR, full[1])
    e = _profile(a, tix, zeta, lo, hi, rule, min_pm_deg)
    again = (e["at_end"] & ((e["x"] > full[0]) & (e["x"] < full[1]))) | ~np.isfinite(e["x"])
    if again.any():
        f = _profile(a, tix[again], zeta[again], np.full(again.sum(), full[0]), np.full(again.sum(), full[1]), rule,
                     min_pm_deg)
        for k in e:
            e[k] = np.array(e[k], copy=True)
            e[k][again] = f[k]
    return e


def refine(a: Atlas, min_pm_deg: float = 45.0) -> list[dict | None]:
    """The reference tuning at every tilt of the atlas, off the grid (module docstring).

    Parameters
    ----------
    a : Atlas
        The atlas (its vehicle, plant, helix and timing; its grid is not used).
    min_pm_deg : float, default 45
        The least phase margin [deg] of the main rule.

    Returns
    -------
    list of dict or None
        Per tilt: ``kp``, ``kd``, ``ki`` (half the c-E-L boundary), ``pm_deg``, ``crossover_rad_s``, ``zeta`` and
        ``rule`` (``"pm"``; ``"largest phase margin (none reaches 45 deg)"``; either with ``", outside the damping
        band"``); None at a tilt where no K_p of any zeta in [0.05, 10] is flyable.
    """
    kp_v, _, _ = default_gain_ranges(a.vehicle, a.settings.rate, n_kp=2, n_kd=2)
    full = (float(np.log(kp_v[0] / 3.0)), float(np.log(kp_v[-1] * 3.0)))
    T = a.tilts_deg.size
    out: list[dict | None] = [None] * T
    todo = list(range(T))
    gr = (np.sqrt(5.0) - 1.0) / 2.0
    for box, suffix in ((ZETA_BAND, ""), (_ZETA_OPEN, ", outside the damping band")):
        for rule in ("pm", "largest"):
            if not todo:
                break
            n = len(todo)
            tix = np.repeat(todo, N_ZETA)
            zeta = np.tile(np.linspace(box[0], box[1], N_ZETA), n)
            e = _profile(a, tix, zeta, np.full(zeta.size, full[0]), np.full(zeta.size, full[1]), rule, min_pm_deg,
                         tol=_COARSE_TOL)
            v = e["value"].reshape(n, N_ZETA)
            found = np.isfinite(v).any(axis=1)
            if not found.any():
                continue
            ts = np.array([t for t, f in zip(todo, found, strict=True) if f])
            k = np.argmax(v[found], axis=1)
            rows = np.arange(ts.size)
            z0 = zeta.reshape(n, N_ZETA)[found][rows, k]
            centre = e["x"].reshape(n, N_ZETA)[found][rows, k]
            spacing = (box[1] - box[0]) / (N_ZETA - 1)
            # golden section on the profile in [z0 - spacing, z0 + spacing] (each tilt its own bracket)
            lo, hi = np.maximum(z0 - spacing, box[0]), np.minimum(z0 + spacing, box[1])
            c, d = hi - gr * (hi - lo), lo + gr * (hi - lo)
            both = _profile_near(a, np.concatenate([ts, ts]), np.concatenate([c, d]), np.concatenate([centre, centre]),
                                 full, rule, min_pm_deg)
            fc = {key: val[: ts.size] for key, val in both.items()}
            fd = {key: val[ts.size:] for key, val in both.items()}
            while np.max(hi - lo) > ZETA_TOL:
                left = fc["value"] >= fd["value"]  # the maximum is in [lo, d]
                hi, lo = np.where(left, d, hi), np.where(left, lo, c)
                new_z = np.where(left, hi - gr * (hi - lo), lo + gr * (hi - lo))
                f = _profile_near(a, ts, new_z, np.where(left, fc["x"], fd["x"]), full, rule, min_pm_deg)
                f["x"] = np.where(np.isfinite(f["x"]), f["x"], centre)
                for key in fc:
                    old_c, old_d = fc[key], fd[key]
                    fc[key] = np.where(left, f[key], old_d)
                    fd[key] = np.where(left, old_c, f[key])
                c, d = np.where(left, new_z, d), np.where(left, c, new_z)
            best = {key: np.where(fc["value"] >= fd["value"], fc[key], fd[key]) for key in fc}
            name = "pm" if rule == "pm" else f"largest phase margin (none reaches {min_pm_deg:g} deg)"
            for i, t in enumerate(ts):
                if not np.isfinite(best["value"][i]):
                    continue
                out[t] = {"kp": float(best["kp"][i]), "kd": float(best["kd"][i]), "ki": float(best["ki"][i]),
                          "pm_deg": float(best["pm"][i]), "crossover_rad_s": float(best["wc"][i]),
                          "zeta": float(best["zeta"][i]), "rule": name + suffix}
            todo = [t for t in todo if out[t] is None]
    return out


def reference_tuning(a: Atlas, min_pm_deg: float = 45.0, refine: bool = True) -> list[dict | None]:
    """Per tilt, the flyable c-E-L gains with a PD damping ratio in :data:`ZETA_BAND`, phase margin >= ``min_pm_deg``
    and the largest crossover (module docstring), with E-L's penalty there; None at a tilt with no such cell.

    By default the tuning is then found off the grid (``refine``, :func:`refine`: the same rule
    over the continuous (K_p, zeta) plane, each candidate's boundary from the linear engine), so that it is the
    vehicle's and not the grid's; the grid's pick stays beside it (``grid_cell``).  Where the refinement finds
    nothing flyable, the grid's cell is kept (``refined`` False, ``grid`` says which grid gave it).

    Parameters
    ----------
    a : Atlas
        The atlas.
    min_pm_deg : float, default 45
        The least phase margin [deg].
    refine : bool, default True
        Refine the grid's pick off the grid (False: the grid's cell, as before issue 30).

    Returns
    -------
    list of dict or None
        Per tilt: ``kp``, ``kd``, ``ki`` (half the c-E-L boundary), ``pm_deg``, ``crossover_rad_s``, ``penalty`` and
        ``rule``: ``"pm"``; ``"pm, outside the damping band"`` where no flyable cell is in the band; or, where no
        cell reaches ``min_pm_deg``, the flyable cell with the largest phase margin, said so.  Also ``refined``
        (whether the values are the refined ones; then also ``zeta``), ``grid`` (``"P x D"``, the atlas's grid) and
        ``grid_cell`` (the grid's pick: ``kp``, ``kd``, ``penalty``, and its ``rule`` where refined).
    """
    KP, KD = np.meshgrid(a.kp, a.kd, indexing="ij")
    tau = float(a.vehicle.motor_time_constant)
    h = 1.0 / a.settings.rate
    zeta = KD / (2.0 * np.sqrt(KP))
    in_band = (zeta >= ZETA_BAND[0]) & (zeta <= ZETA_BAND[1])
    out: list[dict | None] = []
    for t in range(a.tilts_deg.size):
        fly = a.flyable[t] & np.isfinite(a.penalty[t])
        rule = "pm"
        f = fly & in_band
        if not f.any():
            f, rule = fly, "pm, outside the damping band"
        if not f.any():
            out.append(None)
            continue
        ki = 0.5 * a.ki[t, ..., 1][f]
        pm, wc = phase_margin(KP[f], ki, KD[f], tau, h)
        good = pm >= min_pm_deg
        if good.any():
            k = int(np.flatnonzero(good)[np.argmax(wc[good])])
        else:  # no cell has the phase margin: the one with the most, said so
            k, rule = int(np.nanargmax(pm)), f"largest phase margin (none reaches {min_pm_deg:g} deg)"
        i, j = (int(x[k]) for x in np.nonzero(f))
        row = {"kp": float(a.kp[i]), "kd": float(a.kd[j]), "ki": float(ki[k]), "pm_deg": float(pm[k]),
               "crossover_rad_s": float(wc[k]), "penalty": float(a.penalty[t, i, j]), "rule": rule,
               "refined": False, "grid": f"{a.kp.size} x {a.kd.size}",
               "grid_cell": {"kp": float(a.kp[i]), "kd": float(a.kd[j]), "penalty": float(a.penalty[t, i, j])}}
        out.append(row)
    return _refined(a, out, min_pm_deg) if refine else out


def _refined(a: Atlas, grid: list[dict | None], min_pm_deg: float) -> list[dict | None]:
    """The tunings refined off the grid (:func:`refine`), with E-L's penalty at their gains
    and the grid's pick beside them (``grid_cell``)."""
    out: list[dict | None] = []
    for t, (g, r) in enumerate(zip(grid, refine(a, min_pm_deg), strict=True)):
        if r is None:
            out.append(g)
            continue
        s = a.settings
        common = {"kp_pos": a.kp_pos, "kd_pos": a.kd_pos, "rate": s.rate, "plant_step": s.plant_step,
                  "integrator": s.integrator, "sequence": s.sequence, "allocation": s.allocation,
                  "yaw_ratio": s.yaw_ratio}
        if a.is_helix:
            p = el_penalty(a.vehicle, r["kp"], r["kd"], float(a.tilts_deg[t]), s.plant, radius=a.radius,
                           climb=a.climb, **common)
        else:  # E-L's penalty at the tuning on the path itself
            p = periodic_el_penalty(a.vehicle, r["kp"], r["kd"], a.trajectory, float(a.tilts_deg[t]), s.plant,
                                    radius=a.radius, rtol=float(a.extra.get("rtol", 1e-3)),
                                    jacobian_stride=a.extra.get("jacobian_stride"), **common)
        out.append(r | {"penalty": float(p.penalty.ravel()[0]), "refined": True, "grid": f"{a.kp.size} x {a.kd.size}",
                        "grid_cell": None if g is None else g["grid_cell"] | {"rule": g["rule"]},
                        "tuned_on": "helix" if a.is_helix else "the helix of the same tilt and size"})
    return out
