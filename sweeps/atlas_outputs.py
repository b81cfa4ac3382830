"""The atlas's outputs (:mod:`sweeps.atlas`): a labelled dataset, the figure, and the files of ``fbl atlas``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fbl.analysis.linear_engine import STATUS_NO_STABLE
from fbl.analysis.penalty import COMPS
from fbl.io.dataset import Dataset
from fbl.io.results import provenance, save_figure, write_json
from sweeps.atlas import Atlas

__all__ = ["atlas_dataset", "plot_atlas", "write_atlas", "DATASET_FILE", "NETCDF_FILE", "CSV_FILE"]

DATASET_FILE = "atlas.npz"
NETCDF_FILE = "atlas.nc"
CSV_FILE = "atlas.csv"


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
                                                      "flyable")}
    attrs |= {"vehicle_parameters": a.vehicle.as_dict(),
              "config": config or {}, "provenance": provenance(),
              "penalty_definition": "1 - ki_boundary(el) / ki_boundary(cel); NaN where c-E-L has no stable K_i",
              "flyable_definition": "c-E-L has a stable K_i > 0 and K_p e_ref <= alpha_max (e_ref = 0.02 rad)"}
    data = {"ki_boundary": (("tilt", "kp", "kd", "comp"), a.ki),
            "status": (("tilt", "kp", "kd", "comp"), a.status.astype("U16")),
            "penalty": (("tilt", "kp", "kd"), a.penalty),
            "flyable": (("tilt", "kp", "kd"), a.flyable)}
    coords = {"tilt": a.tilts_deg, "kp": a.kp, "kd": a.kd, "comp": np.array(COMPS)}
    return Dataset(data, coords, attrs)


def plot_atlas(a: Atlas, marks: list[dict] | None = None):
    """Penalty maps, one panel per tilt: the flyable region outlined, no-stable-K_i cells hatched, the paper's
    400/40 and the vehicle's published tunings (``marks``: label, kp, kd) marked; returns the Figure.

    Parameters
    ----------
    a : Atlas
        The atlas.
    marks : list of dict, optional
        Published tunings to mark (``label``, ``kp``, ``kd``); one outside the plane is drawn at its edge.
    """
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    T = a.tilts_deg.size
    fig = Figure(figsize=(3.3 * T + 1.4, 4.4))
    axes = fig.subplots(1, T, sharey=True, squeeze=False)[0]
    pen = a.penalty
    lowest = float(np.nanmin(pen)) if np.isfinite(pen).any() else 0.0
    norm = TwoSlopeNorm(vmin=min(-0.05, lowest), vcenter=0.0, vmax=1.0)  # blue: E-L better; red/black: E-L worse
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
        if a.kp[0] <= 400 <= a.kp[-1] and a.kd[0] <= 40 <= a.kd[-1]:
            ax.plot(40, 400, "o", mfc="none", mec="k", ms=8, mew=1.5)
        for m in marks or []:
            kd_m = min(max(m["kd"], a.kd[0]), a.kd[-1])
            kp_m = min(max(m["kp"], a.kp[0]), a.kp[-1])
            ax.plot(kd_m, kp_m, "^" if (kd_m, kp_m) == (m["kd"], m["kp"]) else "v", color="tab:olive", ms=8,
                    mec="k")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("K_d [1/s]")
        ax.set_title(f"tilt {a.tilts_deg[t]:g} deg", fontsize=10)
    axes[0].set_ylabel("K_p [1/s^2]")
    handles = [Line2D([], [], color="tab:green", lw=1.8), Patch(facecolor="0.85", hatch="////", edgecolor="k"),
               Patch(facecolor="white", hatch="..", edgecolor="k")]
    labels = ["flyable region", "no stable K_i (c-E-L)", "no stable K_i (E-L only: penalty 1)"]
    if a.kp[0] <= 400 <= a.kp[-1] and a.kd[0] <= 40 <= a.kd[-1]:
        handles.append(Line2D([], [], ls="none", marker="o", mfc="none", mec="k", ms=8))
        labels.append("the paper's assumed 400/40")
    for m in marks or []:
        handles.append(Line2D([], [], ls="none", marker="^", color="tab:olive", mec="k", ms=8))
        labels.append(f"{m['label']} {m['kp']:g}/{m['kd']:g}")
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 3), fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.3, top=0.86, left=0.07, right=0.88, wspace=0.08)
    cax = fig.add_axes((0.9, 0.3, 0.015, 0.56))
    assert mesh is not None  # the atlas has at least one tilt
    fig.colorbar(mesh, cax=cax, label="E-L penalty 1 - K_i,EL / K_i,cEL")
    fig.suptitle(f"{a.vehicle.name}: E-L's loss of stable K_i ({a.settings.plant} plant, motor lag "
                 f"{1e3 * a.vehicle.motor_time_constant:g} ms, {a.settings.rate:g} Hz)", fontsize=11)
    return fig


def write_atlas(a: Atlas, out: str | Path, config: dict, summary: dict, marks: list[dict] | None = None,
                formats: tuple[str, ...] = ("png",)) -> list[Path]:
    """Write atlas.npz (and atlas.nc with xarray), atlas.csv, the figure and summary.json into ``out``.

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
    """
    out = Path(out)
    ds = atlas_dataset(a, config)
    paths = [ds.save(out / DATASET_FILE)]
    try:
        paths.append(ds.to_netcdf(out / NETCDF_FILE))
    except ImportError:  # xarray is optional (pip install "fbl[xarray]")
        pass
    ds.to_csv(out / CSV_FILE, ("tilt", "kp", "kd", "comp"))
    paths.append(out / CSV_FILE)
    paths += save_figure(plot_atlas(a, marks), out / "atlas", formats)
    paths.append(write_json(out / "summary.json", summary | {"config": config, "provenance": provenance()}))
    return paths
