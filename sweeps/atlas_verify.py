"""Verification of the atlas (:mod:`sweeps.atlas`) by simulated bisection at drawn cells.

:func:`draw_cells` draws cells across the flyable region (high penalty, next to no-stable-K_i cells, uniform);
:func:`verify_cells` flies ``fbl boundary`` at each (:func:`fbl.analysis.boundary.simulated_boundary`) and
compares its boundary with the atlas's; :class:`Verification` holds the rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fbl.analysis.linear_engine import STATUS_OK
from fbl.analysis.penalty import COMPS
from fbl.errors import ParameterError
from sweeps.atlas import Atlas

__all__ = ["Verification", "draw_cells", "verify_cells", "miss_reason", "DETECTOR_GROWTH", "MAX_VERIFY_DURATION",
           "VERIFY_KICK", "VERIFY_PERIODS", "BOUNDED_EFOLDS"]


@dataclass
class Verification:
    """Simulated boundaries (:func:`fbl.analysis.boundary.simulated_boundary`) at atlas cells.

    Parameters
    ----------
    rows : list of dict
        Per cell: ``tilt_deg``, ``kp``, ``kd``, ``comp``, ``atlas`` [1/s^3], ``simulated`` [1/s^3], ``status``
        (the simulation's: "ok", or why its bracket is not confirmed), ``difference`` (simulated / atlas - 1, also
        where the status is not "ok"; None where either is 0), ``why`` (how the cell was drawn), ``duration_s``
        (the first horizon flown), ``dsigma_dlnki`` [1/s] and ``sigma_at_simulated`` [1/s] (the linearised growth
        rate's slope in ln K_i, and its value at the simulated boundary), ``efolds_at_simulated`` (that value times
        the horizon), ``multiplier_at_simulated`` ([re, im] of the dominant Floquet multiplier there, on a
        periodic path where the check misses) and ``miss`` (:func:`miss_reason`).
    tolerance : float
        The agreement asked for (relative).
    duration : float
        The shortest first horizon [s] (each cell's own is in its row).
    """

    rows: list[dict]
    tolerance: float
    duration: float

    @property
    def agree(self) -> list[bool]:
        """Per row: the simulated boundary is within ``tolerance`` of the atlas's, and the simulated bisection ended
        "ok" or "horizon not resolved" (its final bracket flown, a verdict at one end flipping on flights twice as
        long within the detector's resolution: :attr:`unconfirmed`), not "saturated" or without a boundary."""
        return [r["status"] in ("ok", "horizon not resolved") and r["difference"] is not None
                and abs(r["difference"]) <= self.tolerance for r in self.rows]

    @property
    def unconfirmed(self) -> int:
        """Rows whose simulated bisection ended "horizon not resolved"."""
        return sum(r["status"] == "horizon not resolved" for r in self.rows)

    @property
    def passed(self) -> bool:
        """Every row agrees (:attr:`agree`)."""
        return all(self.agree)

    def as_dict(self) -> dict:
        """The JSON form."""
        return {"rows": self.rows, "tolerance": self.tolerance, "duration_s": self.duration, "passed": self.passed,
                "agree": self.agree, "unconfirmed": self.unconfirmed}


def draw_cells(a: Atlas, n: int, seed: int = 0) -> list[tuple[int, int, int, int, str]]:
    """``n`` cells (tilt, kp, kd, comp indices and why) drawn at random across the atlas's flyable region where the
    boundary exists: a third among the highest-penalty cells (top decile), a third next to a no-stable-K_i cell,
    the rest uniform; each third half E-L and half c-E-L where both have cells.

    Parameters
    ----------
    a : Atlas
        The atlas.
    n : int
        How many.
    seed : int, default 0
        The random generator's seed (reproducible draws).
    """
    rng = np.random.default_rng(seed)
    # (T, P, D, 2): the flyable cells' boundaries (the numbers the atlas's answers are made of)
    ok = (a.status == STATUS_OK) & a.flyable[..., None]
    if not ok.any():
        raise ParameterError("verify", n, "an atlas with at least one flyable cell that has a boundary")
    pen = a.penalty
    finite = np.isfinite(pen)
    fly = finite & a.flyable
    top = np.quantile(pen[fly], 0.9) if fly.any() else np.inf
    high = ok & (fly & (pen >= top))[..., None]
    none = (a.status != STATUS_OK).any(axis=-1, keepdims=True)  # either compensation has no boundary
    near = np.zeros_like(ok)
    for axis in (1, 2):  # a neighbour along K_p or K_d
        for shift in (1, -1):
            near |= np.roll(none, shift, axis=axis)
    picks: list[tuple[int, int, int, int, str]] = []
    seen: set[tuple[int, int, int, int]] = set()

    def take(pool: np.ndarray, k: int, why: str) -> None:
        cand = np.argwhere(pool)
        got = 0
        for idx in rng.permutation(len(cand)):
            if got >= k:
                return
            cell = (int(cand[idx][0]), int(cand[idx][1]), int(cand[idx][2]), int(cand[idx][3]))
            if cell not in seen:
                seen.add(cell)
                picks.append((*cell, why))
                got += 1

    comp_is = np.zeros_like(ok)

    def per_comp(pool: np.ndarray, k: int, why: str) -> None:
        """Half the quota from each compensation where it has cells (the rest from the other)."""
        for c in (0, 1):
            comp_is[:] = False
            comp_is[..., c] = True
            take(pool & comp_is, (k + 1 - c) // 2, why)
        take(pool, k - sum(1 for p in picks if p[4] == why), why)

    per_comp(high, n // 3, "high penalty")
    per_comp(ok & near, n // 3, "next to no stable K_i")
    per_comp(ok, n - len(picks), "uniform")
    return picks[:n]


#: The growth over the detector's fitted half of a flight, sigma T / 2, below which a flight near the boundary is
#: called stable (measured: 8 s flights on paper-x put the simulated boundary where the linearised growth rate is
#: +0.0075 1/s at three cells of very different slopes, sigma T / 2 = 0.03).  The detector's resolution in the
#: growth rate is then about 2 DETECTOR_GROWTH / T [1/s].
DETECTOR_GROWTH = 0.03
#: The longest first horizon [s] a verification flight is given.
MAX_VERIFY_DURATION = 300.0
#: The kick [rad] on each Euler angle of the verification flights: small-signal, the atlas's claim.  At the
#: flights' default 0.02 rad, E-L's slowly growing modes next to its no-stable-K_i region saturate into small limit
#: cycles (paper-x, 45 deg, 455/18.6: at K_i 10 % above the boundary the growth rate falls from +0.024 1/s at
#: 0.002 rad to +0.0008 1/s at 0.02 rad over 160 s), which the detector calls stable; and at 45 deg the hummingbird's
#: c-E-L loop (179/11.9) grows at 0.002 rad where it decays at 0.0002 rad and in the linearisation (K_i 0.6 %
#: below the boundary: +0.028 1/s, -0.033 1/s and -0.024 1/s).
VERIFY_KICK = 2e-4
#: The fewest periods a periodic path's check flights span (each horizon a whole number of periods).
VERIFY_PERIODS = 4


def _growth_rates(a: Atlas, traj: object, comp: str, kp: float, kd: float) -> Any:
    """``sigma(ki)`` [1/s] of one cell of the atlas: ``ln rho / h`` of the tick map at the helix's relative
    equilibrium, or ``ln rho(M) / (P h)`` of the monodromy along a periodic path's orbit."""
    from fbl.analysis.floquet import growth_rates
    from fbl.analysis.linear_engine import Group, linearize_groups

    s = a.settings
    if not a.is_helix:
        return lambda ki: growth_rates(s, traj, comp, kp, kd, a.kp_pos, a.kd_pos, ki)
    cell = linearize_groups(s, [Group(traj, comp, np.array([kp]), np.array([kd]), a.kp_pos, a.kd_pos)])  # type: ignore[arg-type]
    h = 1.0 / s.rate
    return lambda ki: np.log(cell.spectral_radius(np.asarray(ki, float), np.zeros(np.size(ki), int))) / h


#: e-folds of the linearised growth over a check's flight beyond which a flight that stayed bounded cannot be the
#: orbit's linear response (e^3 = 20 times the kick): it left the unstable orbit for another bounded response.
BOUNDED_EFOLDS = 3.0


def miss_reason(row: dict, tolerance: float) -> str | None:
    """Why a check's simulated boundary is not within ``tolerance`` of the atlas's, from its row's own numbers
    (:func:`verify_cells`); None where it agrees.

    - "saturated": the flights clipped their rotors (the linear theory knows no clipping);
    - the simulated boundary lies above the atlas's and the orbit there grows by at least :data:`BOUNDED_EFOLDS`
      e-folds over the flight, yet the flight was judged bounded: it left the unstable orbit for a bounded response
      about it, a torus where the dominant Floquet multiplier is one of a complex pair (a supercritical
      Neimark-Sacker bifurcation), else another orbit;
    - the growth at the simulated boundary is under one e-fold over the flight: too slow for the flights to see;
    - otherwise "not explained".
    """
    d = row.get("difference")
    if row.get("status") in ("ok", "horizon not resolved") and d is not None and abs(d) <= tolerance:
        return None
    if row.get("status") == "saturated":
        return "saturated: the simulated flights clipped their rotors"
    ef, lam = row.get("efolds_at_simulated"), row.get("multiplier_at_simulated")
    if d is not None and d > tolerance and ef is not None and ef >= BOUNDED_EFOLDS:
        kind = "another bounded response"
        if lam is not None and abs(lam[1]) > 1e-9 * abs(complex(*lam)):
            kind = (f"a torus (a complex pair of Floquet multipliers, |lambda| {abs(complex(*lam)):.3g} at "
                    f"{np.degrees(abs(np.angle(complex(*lam)))):.3g} deg: Neimark-Sacker)")
        return f"bounded past the orbit's loss of stability: {ef:.3g} e-folds over the flight, on {kind}"
    if ef is not None and abs(ef) < 1.0:
        return f"the growth at the simulated boundary is {ef:.2g} e-folds over the flight: below what it resolves"
    return "not explained"


def verify_cells(a: Atlas, n: int = 24, seed: int = 0, duration: float = 8.0, tolerance: float = 0.01,
                 cells: list[tuple[int, int, int, int, str]] | None = None, progress: Any = None,
                 kick: float = VERIFY_KICK) -> Verification:
    """Check the atlas by simulated bisection at ``n`` cells (:func:`draw_cells`) on the atlas's plant.

    Each cell is ``fbl boundary`` on it: :func:`fbl.analysis.boundary.simulated_boundary` with the flight setup
    of the atlas (vehicle, plant, helix or periodic path, rate, step, integrator, sequence, allocation, yaw ratio),
    relative tolerance
    ``tolerance / 4``, its horizon check on, the bracket starting at [0.8, 1.25] times the atlas's value (and
    widening from there), and a small-signal kick (:data:`VERIFY_KICK`).  **Horizon.**  The detector resolves a
    growth rate of about ``2 DETECTOR_GROWTH / T`` on flights of T seconds.  The horizon check flies
    ``K_i = b (1 -+ rtol / 2)`` for 2 T, whose growth rates are ``+-(d sigma / d ln K_i) rtol / 2``; where the growth
    rate changes slowly with K_i (E-L next to its no-stable-K_i region) 8 s flights cannot tell them apart, nor put
    the boundary within a percent.  Each cell's first horizon is therefore
    ``max(duration, 4 DETECTOR_GROWTH / (rtol d sigma / d ln K_i))`` (twice what resolves them; the slope from the
    cell's linearisation,
    which sets only the experiment's resolution; at most :data:`MAX_VERIFY_DURATION`).  Each row also gives the
    linearised growth rate at the simulated boundary (``sigma_at_simulated``): the disagreement in the detector's
    own units.  **On a periodic path** the flights are the path's (its periodic orbit is the steady response the
    detector's unkicked twin flies), each horizon a whole number of periods and at least :data:`VERIFY_PERIODS`,
    and the growth rate is the monodromy's, ``ln rho(M) / (P h)`` (:func:`fbl.analysis.floquet.growth_rates`).

    Parameters
    ----------
    a : Atlas
        The atlas.
    n : int, default 24
        Cells to check.
    seed : int, default 0
        The draw's seed.
    duration : float, default 8
        Shortest first flight horizon [s].
    tolerance : float, default 0.01
        Relative agreement asked for.
    cells : list, optional
        The cells to check instead of a draw (tuples of :func:`draw_cells`).
    progress : callable, optional
        Called with each finished row.
    kick : float, default 2e-3
        The initial kick [rad] on each Euler angle (:data:`VERIFY_KICK`).

    Returns
    -------
    Verification
    """
    from fbl.analysis.boundary import simulated_boundary
    from fbl.sim.detector import DetectorSettings
    from fbl.sim.setup import FlightSetup

    s = a.settings
    rtol = tolerance / 4  # the simulated bisection's: a quarter of the agreement asked for
    rows = []
    for t, i, j, c, why in (cells if cells is not None else draw_cells(a, n, seed)):
        traj = a.reference(t)
        kp, kd, comp = float(a.kp[i]), float(a.kd[j]), COMPS[c]
        lin = float(a.ki[t, i, j, c])
        sigma = _growth_rates(a, traj, comp, kp, kd)
        sig = sigma(np.array([lin, lin * 1.001]))  # the cell twice
        slope = max((sig[1] - sig[0]) / np.log(1.001), 1e-12) if np.all(np.isfinite(sig)) else 1e-12
        # d sigma / d ln K_i [1/s]; on a periodic path the monodromy's mean rate over a period
        # the horizon check flies K_i = b (1 -+ rtol / 2) for 2 T: their growth rates +-slope rtol / 2 must exceed the
        # detector's resolution there, 2 DETECTOR_GROWTH / (2 T), twice over; the bias is then under rtol / 4
        dur = max(duration, 4 * DETECTOR_GROWTH / (slope * rtol))
        if not a.is_helix:  # a periodic path: whole periods, at least VERIFY_PERIODS of them
            period = float(a.period_ticks[t]) / s.rate if a.period_ticks is not None else float(traj.period)
            dur = period * max(VERIFY_PERIODS, np.ceil(dur / period))
        dur = float(min(dur, MAX_VERIFY_DURATION))
        # the detector calls a growth rate up to sigma_tol stable, which biases the simulated boundary up by
        # sigma_tol / slope in ln K_i: where that exceeds rtol / 4 (E-L next to its no-stable-K_i region, slope
        # ~0.1 1/s: a 1 % bias at the default 1e-3 1/s) the cell's threshold is lowered to slope rtol / 4
        detector = DetectorSettings(sigma_tol=min(DetectorSettings.sigma_tol, slope * rtol / 4))
        setup = FlightSetup(a.vehicle, traj, duration=dur, plant_name=s.plant, rate=s.rate, plant_step=s.plant_step,
                            integrator=s.integrator, sequence=s.sequence, allocation=s.allocation,
                            kick=(kick,) * 3, detector=detector)
        # the bracket starts around the atlas's value (it widens either way if the flights say otherwise): the
        # default [0.25, 1.5] K_p K_d lies far above a boundary of a few % of K_p K_d, whose violently unstable
        # flights clip their rotors on long horizons and make the search lower its kick to nothing
        r = simulated_boundary(setup, comp, kp, kd, a.kp_pos, a.kd_pos, bracket=(0.8 * lin, 1.25 * lin), rtol=rtol,
                               yaw_ratio=s.yaw_ratio)
        sim = float(r.ki_boundary)
        diff = sim / lin - 1.0 if (sim > 0 and lin > 0) else None  # also where the horizon was not confirmed
        sig_sim = float(sigma(np.array([sim]))[0]) if sim > 0 else None
        sig_sim = sig_sim if sig_sim is None or np.isfinite(sig_sim) else None
        row = {"tilt_deg": float(a.tilts_deg[t]), "kp": kp, "kd": kd, "comp": comp, "atlas": lin, "simulated": sim,
               "status": r.status, "difference": diff, "why": why, "duration_s": dur,
               "dsigma_dlnki": float(slope), "sigma_at_simulated": sig_sim,
               "efolds_at_simulated": None if sig_sim is None else sig_sim * dur, "multiplier_at_simulated": None,
               "penalty": None if not np.isfinite(a.penalty[t, i, j]) else float(a.penalty[t, i, j])}
        if not a.is_helix and sim > 0 and not (diff is not None and abs(diff) <= tolerance):
            from fbl.analysis.floquet import floquet_multipliers

            lam = complex(floquet_multipliers(s, traj, comp, kp, kd, a.kp_pos, a.kd_pos, np.array([sim]))[0])
            row["multiplier_at_simulated"] = None if not np.isfinite(lam) else [lam.real, lam.imag]
        row["miss"] = miss_reason(row, tolerance)
        rows.append(row)
        if progress is not None:
            progress(row)
    return Verification(rows, float(tolerance), float(duration))
