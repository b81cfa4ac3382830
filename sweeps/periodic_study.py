"""Does the helix predict E-L's penalty on the periodic paths people fly? (issue 31, item 4)

For each vehicle and periodic reference (the figure-eight ``lissajous`` at a constant heading, the circle flown at a
constant heading, the lemniscate flown nose first) at one peak tilt, E-L's penalty 1 - K_i(E-L) / K_i(c-E-L) over a
gain grid from Floquet theory (:func:`fbl.analysis.penalty.periodic_el_penalty`), beside the helix atlas's penalty
(:func:`fbl.analysis.penalty.el_penalty`) at the same tilt and at the path's RMS tilt
(:func:`trajectories.periodic.rms_tilt`), on the vehicle's own linearised plant
(:func:`fbl.analysis.linear_engine.default_linear_plant`) and its default gain ranges
(:func:`sweeps.atlas.default_gain_ranges`, a coarse grid).  The comparison is over the cells where both c-E-L
boundaries exist and both penalties are numbers (``flyable``): the median and the worst helix-minus-path difference
in percentage points.

``python -m sweeps.periodic_study --out results/periodic_study`` writes ``study.json`` (the table, the grids, the
configuration and the provenance) and ``study.png`` (median penalties per vehicle and path); parse -> spec -> run ->
write, as the ``fbl`` commands.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from fbl.analysis.linear_engine import default_linear_plant
from fbl.analysis.penalty import el_penalty, periodic_el_penalty
from fbl.control.feasibility import check_flyable
from fbl.dynamics.presets import preset
from fbl.errors import FblError, ParameterError, check_choice
from sweeps.atlas import default_gain_ranges
from trajectories.periodic import rms_tilt
from trajectories.registry import TrajectorySpec

__all__ = ["StudySpec", "PATHS", "PRESETS", "compare", "run_study", "main"]

#: The periodic references compared with the helix.
PATHS = ("lissajous", "circle-fixed-heading", "lemniscate")
#: The vehicles of the atlas tables (README).
PRESETS = ("paper-x", "crazyflie", "crazyflie-brushless", "hummingbird", "x500", "iris")


@dataclass(frozen=True)
class StudySpec:
    """What the study compares: ``vehicles`` x ``paths`` at ``peak_tilt_deg`` [deg], the references of size
    ``radius`` [m], on an ``n`` x ``n`` grid of the default gain ranges at ``rate`` [Hz]."""

    vehicles: tuple[str, ...] = PRESETS
    paths: tuple[str, ...] = PATHS
    peak_tilt_deg: float = 20.0
    radius: float = 1.0
    n: int = 4
    rate: float = 1000.0
    out: Path | None = field(default=None)

    def __post_init__(self) -> None:
        for v in self.vehicles:
            preset(v)  # a bad name fails here, naming it
        for p in self.paths:
            check_choice("path", p, PATHS)
        if not (0.0 < float(self.peak_tilt_deg) < 90.0):
            raise ParameterError("peak_tilt_deg", self.peak_tilt_deg, "a peak tilt in (0, 90) deg")
        if not (float(self.radius) > 0.0):
            raise ParameterError("radius", self.radius, "a size > 0 m")
        if int(self.n) < 2:
            raise ParameterError("n", self.n, "an integer >= 2 (gain points per axis)")


def _stats(diff: np.ndarray) -> dict:
    if diff.size == 0:
        return {"median_pp": None, "worst_pp": None}
    return {"median_pp": float(np.median(diff)), "worst_pp": float(diff[np.argmax(np.abs(diff))])}


def compare(vehicle: str, path: str, peak_tilt_deg: float, radius: float = 1.0, n: int = 4,
            rate: float = 1000.0) -> dict:
    """One vehicle and path: the path's Floquet penalty and the helix's at the peak and at the RMS tilt, per cell.

    Parameters
    ----------
    vehicle : str
        A preset name.
    path : str
        One of :data:`PATHS`.
    peak_tilt_deg : float
        The path's peak tilt [deg].
    radius : float, default 1
        The path's size [m] (the registry's radius), also the helix's.
    n : int, default 4
        Gain points per axis of :func:`sweeps.atlas.default_gain_ranges`.
    rate : float, default 1000
        Control rate [Hz].

    Returns
    -------
    dict
        ``kp``, ``kd`` (the cells), ``penalty_path``, ``penalty_helix_peak``, ``penalty_helix_rms`` (fractions, None
        where there is none), ``status_path`` (the path's E-L and c-E-L boundary statuses), ``rms_tilt_deg``,
        ``period_s``, ``plant``, ``flyable`` cells, the ``vs_peak`` and ``vs_rms`` statistics (helix minus path,
        percentage points) and the medians of the three penalties; ``refused``: None, or why the path is one the
        vehicle's rotors cannot fly (:func:`fbl.control.feasibility.check_flyable`; its cells ``"not flyable"``).
    """
    v = preset(vehicle)
    plant = default_linear_plant(v)
    kp, kd, _ = default_gain_ranges(v, rate, n, n)
    KP, KD = (a.ravel() for a in np.meshgrid(kp, kd, indexing="ij"))
    spec = TrajectorySpec(name=path, radius=radius, peak_tilt=float(peak_tilt_deg))
    rms = float(np.degrees(rms_tilt(spec.build(), spec.period, v.gravity)[0]))
    try:  # a path the rotors cannot fly (the nose-first lemniscate too small for the yaw) has no orbit: a row saying so
        check_flyable(v, spec, rate)
        refused = None
    except ParameterError as exc:
        refused = str(exc)
    if refused is None:
        floquet = periodic_el_penalty(v, KP, KD, path, peak_tilt_deg, plant, radius=radius, rate=rate)
        p_path = floquet.penalty[0]
        status_path = {c: floquet.status[0, :, i].tolist() for i, c in enumerate(("el", "cel"))}
    else:
        p_path = np.full(KP.size, np.nan)
        status_path = {c: ["not flyable"] * KP.size for c in ("el", "cel")}
    helix = el_penalty(v, KP, KD, np.array([float(peak_tilt_deg), rms]), plant, radius=radius, rate=rate).penalty
    ok = np.isfinite(p_path) & np.isfinite(helix[0]) & np.isfinite(helix[1])
    pct = 100.0 * np.stack([p_path, helix[0], helix[1]])

    def listed(a: np.ndarray) -> list:
        return [None if not np.isfinite(x) else float(x) for x in a]

    return {"vehicle": vehicle, "path": path, "plant": plant, "peak_tilt_deg": float(peak_tilt_deg),
            "rms_tilt_deg": rms, "period_s": float(spec.period), "radius_m": float(radius),
            "kp": KP.tolist(), "kd": KD.tolist(), "flyable": int(ok.sum()), "cells": int(KP.size),
            "penalty_path": listed(p_path), "penalty_helix_peak": listed(helix[0]),
            "penalty_helix_rms": listed(helix[1]),
            "status_path": status_path, "refused": refused,
            "median_pct": {"path": _median(pct[0][ok]), "helix_peak": _median(pct[1][ok]),
                           "helix_rms": _median(pct[2][ok])},
            "vs_peak": _stats(pct[1][ok] - pct[0][ok]), "vs_rms": _stats(pct[2][ok] - pct[0][ok])}


def _median(a: np.ndarray) -> float | None:
    return float(np.median(a)) if a.size else None


def run_study(spec: StudySpec, say=lambda s: None) -> dict:
    """Every vehicle x path of ``spec`` (:func:`compare`); returns the rows, the configuration and the wall."""
    t0 = time.perf_counter()
    rows = []
    for v in spec.vehicles:
        for p in spec.paths:
            t = time.perf_counter()
            rows.append(compare(v, p, spec.peak_tilt_deg, spec.radius, spec.n, spec.rate))
            say(f"{v} {p}: {time.perf_counter() - t:.0f} s")
    config = {k: (list(x) if isinstance(x, tuple) else x) for k, x in asdict(spec).items() if k != "out"}
    return {"config": config, "rows": rows, "wall_s": time.perf_counter() - t0}


def table(result: dict) -> str:
    """The study as a Markdown table (medians over the flyable cells; differences helix minus path, in points)."""
    lines = ["| vehicle | path | plant | RMS tilt | flyable | path (Floquet) | helix at peak | helix at RMS | "
             "helix at peak minus path: median / worst | helix at RMS minus path: median / worst |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def f(x: float | None, unit: str = " %") -> str:
        return "n/a" if x is None else f"{x:.1f}{unit}"

    for r in result["rows"]:
        m, a, b = r["median_pct"], r["vs_peak"], r["vs_rms"]
        lines.append(f"| {r['vehicle']} | {r['path']} | {r['plant']} | {r['rms_tilt_deg']:.1f} deg | "
                     f"{r['flyable']}/{r['cells']} | {f(m['path'])} | {f(m['helix_peak'])} | {f(m['helix_rms'])} | "
                     f"{f(a['median_pp'], '')} / {f(a['worst_pp'], '')} | {f(b['median_pp'], '')} / "
                     f"{f(b['worst_pp'], '')} |")
    return "\n".join(lines)


def plot(result: dict):
    """Median penalties per vehicle and path: the path's (Floquet) beside the helix at its peak and RMS tilt."""
    from matplotlib.figure import Figure

    rows = result["rows"]
    fig = Figure(figsize=(10, 4))
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(rows))
    for i, (key, label) in enumerate((("path", "path (Floquet)"), ("helix_peak", "helix at the peak tilt"),
                                      ("helix_rms", "helix at the RMS tilt"))):
        y = [np.nan if r["median_pct"][key] is None else r["median_pct"][key] for r in rows]
        ax.bar(x + (i - 1) * 0.27, y, 0.27, label=label)
    ax.set_xticks(x, [f"{r['vehicle']}\n{r['path']}" for r in rows], rotation=90, fontsize=7)
    ax.set_ylabel("median E-L penalty [%]")
    ax.set_title(f"E-L's penalty at {result['config']['peak_tilt_deg']:g} deg peak tilt: periodic paths against the "
                 "helix", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


def write(result: dict, out: Path) -> list[Path]:
    """study.json (with provenance) and study.png into ``out`` (made), each written whole."""
    from fbl.io.results import provenance, save_figure, write_json

    out.mkdir(parents=True, exist_ok=True)
    paths = [write_json(out / "study.json", {**result, "table": table(result), "provenance": provenance()})]
    return paths + save_figure(plot(result), out / "study", ("png",))


def main(argv: list[str] | None = None) -> int:
    """``python -m sweeps.periodic_study [--vehicles ...] [--paths ...] [--peak-tilt DEG] [--radius M] [--n N]
    [--out DIR]``: run the study, print its table, write its files."""
    ap = argparse.ArgumentParser(prog="python -m sweeps.periodic_study", description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", nargs="+", default=list(PRESETS))
    ap.add_argument("--paths", nargs="+", default=list(PATHS))
    ap.add_argument("--peak-tilt", type=float, default=StudySpec.peak_tilt_deg)
    ap.add_argument("--radius", type=float, default=StudySpec.radius)
    ap.add_argument("--n", type=int, default=StudySpec.n)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    try:
        spec = StudySpec(tuple(args.vehicles), tuple(args.paths), args.peak_tilt, args.radius, args.n, out=args.out)
        result = run_study(spec, say=lambda s: print(s, file=sys.stderr))
        print(table(result))
        if spec.out is not None:
            for p in write(result, spec.out):
                print(f"wrote {p}", file=sys.stderr)
    except FblError as exc:
        print(f"python -m sweeps.periodic_study: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
