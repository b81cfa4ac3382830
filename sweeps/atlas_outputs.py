"""The atlas's outputs (:mod:`sweeps.atlas`): a labelled dataset, the figure, and the files of ``fbl atlas``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fbl.analysis.linear_engine import STATUS_NO_STABLE
from fbl.analysis.penalty import COMPS
from fbl.io.dataset import Dataset
from fbl.io.results import provenance, save_figure, staged_files, write_json
from sweeps.atlas import Atlas

__all__ = ["atlas_dataset", "plot_atlas", "write_atlas", "penalty_norm", "penalty_ticks", "DATASET_FILE", "NETCDF_FILE",
           "CSV_FILE", "RESULT_FILES", "PAPER_VEHICLES", "PENALTY_LINEAR_BELOW"]

DATASET_FILE = "atlas.npz"
NETCDF_FILE = "atlas.nc"
CSV_FILE = "atlas.csv"
#: Every file :func:`write_atlas` can write: the set a new atlas replaces as a whole in its folder.
RESULT_FILES = (DATASET_FILE, NETCDF_FILE, CSV_FILE, "atlas.png", "atlas.pdf", "summary.json")


def atlas_dataset(a: Atlas, config: dict | None = None) -> Dataset:
    """The atlas as a labelled dataset: dims tilt, kp, kd, comp; every setting as attributes.

    Parameters
    ----------
    a : Atlas
        The atlas.
    config : dict, optional
        The command's configuration, stored as an attribute.
    """
    d = a.as_dict()
    attrs = {k: v for k, v in d.items() if k not in ("tilts_deg", "kp", "kd", "ki_boundary", "status", "penalty",
                                                      "flyable", "orbit_residual")}
    attrs |= {"vehicle_parameters": a.vehicle.as_dict(),
              "config": config or {}, "provenance": provenance(),
              "penalty_definition": "1 - ki_boundary(el) / ki_boundary(cel); NaN where c-E-L has no stable K_i",
              "flyable_definition": "c-E-L has a stable K_i > 0 and K_p e_ref <= alpha_max (e_ref = 0.02 rad)"}
    data = {"ki_boundary": (("tilt", "kp", "kd", "comp"), a.ki),
            "status": (("tilt", "kp", "kd", "comp"), a.status.astype("U16")),
            "penalty": (("tilt", "kp", "kd"), a.penalty),
            "flyable": (("tilt", "kp", "kd"), a.flyable)}
    if a.residual is not None:  # a periodic path: each boundary's largest periodic-orbit closing error
        data["orbit_residual"] = (("tilt", "kp", "kd", "comp"), a.residual)
        attrs["orbit_residual_definition"] = ("the largest max_j |Phi_j(y0) - y0_j| / max(|y0_j|, 1) of the periodic "
                                              "orbits the boundary's search found (fbl.analysis.floquet)")
        attrs["tilt_definition"] = "the path's peak tilt [deg], max over the reference of atan(|a_xy| / (g + a_z))"
    coords = {"tilt": a.tilts_deg, "kp": a.kp, "kd": a.kd, "comp": np.array(COMPS)}
    return Dataset(data, coords, attrs)


#: The vehicles whose atlas marks the paper's assumed attitude gains 400/40 (NOTES: assumed, not published).
PAPER_VEHICLES = ("paper", "paper-x", "paper-x-jr0")
#: Penalties below this magnitude are drawn on a linear scale, above it on a logarithmic one (both signs).
PENALTY_LINEAR_BELOW = 0.01
_MARK_COLOURS = ("tab:olive", "tab:purple", "tab:cyan", "tab:pink")  # one per published tuning


def penalty_norm(lowest: float):
    """The colour scale of the penalty: symmetric about 0 (a -10 % penalty as strong a blue as +10 % is a red),
    linear within +-1 % and logarithmic beyond, to +-1 (or to the most negative penalty where that is below -1;
    the penalty never exceeds 1).

    Parameters
    ----------
    lowest : float
        The most negative penalty drawn (NaN: none).
    """
    from matplotlib.colors import SymLogNorm

    span = max(1.0, -lowest) if np.isfinite(lowest) else 1.0
    return SymLogNorm(linthresh=PENALTY_LINEAR_BELOW, linscale=0.5, vmin=-span, vmax=span, base=10)


def penalty_ticks(span: float = 1.0) -> tuple[list[float], list[str]]:
    """Colour-bar ticks on both sides of 0: +-1 %, +-10 %, +-100 % (and +-span beyond 1), with their labels."""
    mags = [0.01, 0.1, 1.0] + ([span] if span > 1.0 else [])
    ticks = [-m for m in reversed(mags)] + [0.0] + mags
    return ticks, [("0" if v == 0 else f"{100 * v:+.4g} %") for v in ticks]


def _marks_of(a: Atlas, marks: list[dict] | None) -> list[dict]:
    if marks is not None:
        return marks
    from sweeps.atlas import PUBLISHED_TUNINGS

    return [{"label": label, "kp": kp, "kd": kd} for label, kp, kd, _ in PUBLISHED_TUNINGS.get(a.vehicle.name, [])]


def plot_atlas(a: Atlas, marks: list[dict] | None = None, reference: list[dict | None] | None = None):
    """Penalty maps, one panel per tilt; returns the Figure (a matplotlib Figure made without pyplot, so being a
    notebook cell's value does not show it: draw it, ``fig.savefig(buf, format="png")``, and display the PNG,
    ``IPython.display.Image(buf.getvalue())``, as notebooks/05_vehicle_atlas.ipynb does).

    Drawn: the penalty on a colour scale centred at 0 (:func:`penalty_norm`; ticks on both sides), the flyable
    region outlined, no-stable-K_i cells hatched, the vehicle's reference tuning at each tilt (a star,
    :func:`sweeps.atlas_tuning.reference_tuning`), its published tunings (triangles; one outside the plane at its edge,
    pointing down) and, on the paper's vehicles only, the paper's assumed 400/40 (a circle).

    Parameters
    ----------
    a : Atlas
        The atlas.
    marks : list of dict, optional
        Published tunings to mark (``label``, ``kp``, ``kd``); default those of the vehicle
        (:data:`sweeps.atlas.PUBLISHED_TUNINGS`).
    reference : list of dict or None, optional
        The reference tuning per tilt (:func:`sweeps.atlas_tuning.reference_tuning`); computed when not given.
    """
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from sweeps.atlas_tuning import reference_tuning

    marks = _marks_of(a, marks)
    if reference is None:
        reference = reference_tuning(a)
    T = a.tilts_deg.size
    fig = Figure(figsize=(3.3 * T + 1.6, 4.6))
    axes = fig.subplots(1, T, sharey=True, squeeze=False)[0]
    pen = a.penalty
    lowest = float(np.nanmin(pen)) if np.isfinite(pen).any() else np.nan
    norm = penalty_norm(lowest)  # blue: E-L better; red: E-L worse
    paper = a.vehicle.name in PAPER_VEHICLES and a.kp[0] <= 400.0 <= a.kp[-1] and a.kd[0] <= 40.0 <= a.kd[-1]
    mesh = None
    for t, ax in enumerate(axes):
        mesh = ax.pcolormesh(a.kd, a.kp, pen[t], norm=norm, cmap="RdBu_r", shading="nearest", rasterized=True)
        none_cel = a.status[t, ..., 1] == STATUS_NO_STABLE
        none_el = (a.status[t, ..., 0] == STATUS_NO_STABLE) & ~none_cel
        if none_cel.any():
            ax.contourf(a.kd, a.kp, none_cel.astype(float), levels=[0.5, 1.5], colors="0.85", hatches=["////"])
        if none_el.any():
            ax.contourf(a.kd, a.kp, none_el.astype(float), levels=[0.5, 1.5], colors="none", hatches=[".."])
        fly = a.flyable[t].astype(float)
        if 0 < fly.sum() < fly.size:
            ax.contour(a.kd, a.kp, fly, levels=[0.5], colors="tab:green", linewidths=1.8)
        if paper:
            ax.plot(40, 400, "o", mfc="none", mec="k", ms=8, mew=1.5)
        for i, m in enumerate(marks):
            kd_m = min(max(m["kd"], a.kd[0]), a.kd[-1])
            kp_m = min(max(m["kp"], a.kp[0]), a.kp[-1])
            ax.plot(kd_m, kp_m, "^" if (kd_m, kp_m) == (m["kd"], m["kp"]) else "v",
                    color=_MARK_COLOURS[i % len(_MARK_COLOURS)], ms=8, mec="k")
        r = reference[t] if t < len(reference) else None
        if r is not None:
            ax.plot(r["kd"], r["kp"], "*", color="gold", mec="k", ms=14, mew=1.0)
            ax.annotate(f"{r['kp']:.4g}/{r['kd']:.4g}: {100 * r['penalty']:+.1f} %", (r["kd"], r["kp"]),
                        xytext=(0, -14), textcoords="offset points", ha="center", va="top", fontsize=7,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("K_d [1/s]")
        ax.set_title(f"{'tilt' if a.is_helix else 'peak tilt'} {a.tilts_deg[t]:g} deg", fontsize=10)
    axes[0].set_ylabel("K_p [1/s^2]")
    handles = [Line2D([], [], color="tab:green", lw=1.8), Patch(facecolor="0.85", hatch="////", edgecolor="k"),
               Patch(facecolor="white", hatch="..", edgecolor="k")]
    labels = ["flyable region", "no stable K_i (c-E-L)", "no stable K_i (E-L only: penalty 1)"]
    if any(r is not None for r in reference):
        grids = {r["grid"] for r in reference if r is not None}
        refined = all(r["refined"] for r in reference if r is not None)
        handles.append(Line2D([], [], ls="none", marker="*", color="gold", mec="k", ms=12))
        labels.append("reference tuning (K_p/K_d: penalty; " + ("refined off the grid)" if refined else
                                                                  f"from the {', '.join(sorted(grids))} grid)"))
    if paper:
        handles.append(Line2D([], [], ls="none", marker="o", mfc="none", mec="k", ms=8))
        labels.append("the paper's assumed 400/40")
    for i, m in enumerate(marks):
        handles.append(Line2D([], [], ls="none", marker="^", color=_MARK_COLOURS[i % len(_MARK_COLOURS)], mec="k",
                              ms=8))
        labels.append(f"{m['label']} {m['kp']:g}/{m['kd']:g}")
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 3), fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.3, top=0.86, left=0.07, right=0.86, wspace=0.08)
    cax = fig.add_axes((0.88, 0.3, 0.015, 0.56))
    assert mesh is not None  # the atlas has at least one tilt
    cb = fig.colorbar(mesh, cax=cax, label="E-L penalty 1 - K_i,EL / K_i,cEL")
    ticks, tick_labels = penalty_ticks(float(-norm.vmin))
    cb.set_ticks(ticks)
    cb.set_ticklabels(tick_labels)
    cb.ax.tick_params(labelsize=7)
    path = "yaw-tangent helix" if a.is_helix else f"{a.trajectory} of size {a.radius:g} m, Floquet theory"
    fig.suptitle(f"{a.vehicle.name}, {path}: E-L's loss of stable K_i ({a.settings.plant} plant, motor lag "
                 f"{1e3 * a.vehicle.motor_time_constant:g} ms, {a.settings.rate:g} Hz, Euler sequence "
                 f"{a.settings.sequence})", fontsize=11)
    return fig


def write_atlas(a: Atlas, out: str | Path, config: dict, summary: dict, marks: list[dict] | None = None,
                formats: tuple[str, ...] = ("png",), reference: list[dict | None] | None = None) -> list[Path]:
    """Write atlas.npz (and atlas.nc where xarray is installed), atlas.csv, the figure and summary.json into
    ``out``, all or none: into a hidden folder first, then moved into ``out`` together, where they replace the
    files of an earlier atlas as a whole (:data:`RESULT_FILES`: one the new set lacks, an ``atlas.nc`` or
    ``atlas.pdf``, is removed; :func:`fbl.io.results.staged_files`).  A failure while writing, Ctrl-C included,
    leaves ``out`` as it was.  Returns the paths written.

    Parameters
    ----------
    a : Atlas
        The atlas.
    out : str or Path
        Output directory (exists).
    config : dict
        The command's configuration.
    summary : dict
        The JSON summary (everything the command reports), written with the configuration and provenance.
    marks : list of dict, optional
        Published tunings to mark.
    formats : tuple of str, default ("png",)
        Figure formats.
    reference : list of dict or None, optional
        The reference tuning per tilt, drawn (computed when not given).
    """
    out = Path(out)
    ds = atlas_dataset(a, config)
    with staged_files(out, RESULT_FILES) as stage:
        paths = [ds.save(stage / DATASET_FILE)]
        paths += ds.netcdf_copy(stage / NETCDF_FILE)  # xarray is optional (pip install "fbl[xarray]")
        ds.to_csv(stage / CSV_FILE, ("tilt", "kp", "kd", "comp"))
        paths.append(stage / CSV_FILE)
        paths += save_figure(plot_atlas(a, marks, reference), stage / "atlas", formats)
        paths.append(write_json(stage / "summary.json", summary | {"config": config, "provenance": provenance()}))
    return [out / p.name for p in paths]
