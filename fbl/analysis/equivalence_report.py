"""The open-loop equivalence study's outputs (:mod:`fbl.analysis.equivalence`): the paper's Tables 1-2 as
Markdown and CSV, and the trajectories figure."""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from fbl.analysis.equivalence import QUANTITIES, UNITS, EquivalenceResult

__all__ = ["markdown_table", "csv_table", "plot_trajectories", "trajectories_figure"]

_LATEX = {"p": "RMSE_p", "eta": "RMSE_eta", "dp": "RMSE_p_dot", "deta": "RMSE_eta_dot"}
_LABEL = {"ne": "N-E", "el": "E-L", "cel": "c-E-L", "mujoco": "MuJoCo"}


def _eng(v: float | None) -> str:
    """Engineering notation like the paper's tables: 67.976 × 10^-6."""
    if v is None:
        return "n/a"
    if v == 0:
        return "0"
    e = int(math.floor(math.log10(abs(v)) / 3) * 3)
    m = v / 10.0**e
    if round(abs(m), 3) >= 1000:
        e += 3
        m = v / 10.0**e
    return f"{m:.3f}" if e == 0 else f"{m:.3f} × 10^{e}"


def markdown_table(summary: dict) -> str:
    """The summary as Markdown: one table per step, laid out like the paper's Tables 1-2.

    Parameters
    ----------
    summary : dict
        :attr:`EquivalenceResult.summary` (what :func:`equivalence_study` returns).

    Returns
    -------
    str
    """
    ref = summary["reference"]
    models = list(summary["rmse"])
    lines = [
        f"# Open-loop model equivalence (paper Sec. 4.1, Tables {'1-2' if ref == 'ne' else '3-4'}): "
        f"reference {_LABEL.get(ref, ref)}",
        "",
        f"Vehicle `{summary['vehicle']}`, input `{summary['input']}`, integrator `{summary['integrator']}`, "
        f"horizon {summary['horizon_s']:g} s, Euler sequence {summary['sequence']}, from rest at the origin.",
        "",
        f"RMSE definition: {summary['rmse_definition']}.",
        "",
    ]
    if summary.get("vehicle_notes"):
        lines += [f"Vehicle: {summary['vehicle_notes']}", ""]
    for i, h in enumerate(summary["steps"]):
        lines += [f"**Comparison with {_LABEL.get(ref, ref)} ({h * 1000:g} ms)**", "",
                  "| | " + " | ".join(_LABEL.get(m, m) for m in models) + " |",
                  "|---|" + "---|" * len(models)]
        for k in QUANTITIES:
            cells = [_eng(summary["rmse"][m][k][i]) for m in models]
            lines.append(f"| {_LATEX[k]} [{UNITS[k]}] | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["Runs:", ""]
    for label, infos in summary["runs"].items():
        for info in infos:
            lines.append(f"- {_LABEL.get(label, label)}, h = {info['step_s']:g} s: {info['reason']}"
                         f" (max |phi| = {info['max_abs_phi_rad']:.3f} rad, "
                         f"max |theta| = {info['max_abs_theta_rad']:.3f} rad)")
    if summary.get("notes"):
        lines += ["", "Notes:", ""] + [f"- {n}" for n in summary["notes"]]
    return "\n".join(lines) + "\n"


def csv_table(summary: dict) -> str:
    """One row per (model, step): the four RMSE values, the window and the run's status.

    Parameters
    ----------
    summary : dict
        :attr:`EquivalenceResult.summary` (what :func:`equivalence_study` returns).

    Returns
    -------
    str
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["model", "reference", "step_s", "rmse_p_m", "rmse_eta_rad", "rmse_dp_m_s", "rmse_deta_rad_s",
                "window_s", "status", "t_end_s", "reason"])
    for m, vals in summary["rmse"].items():
        for i, h in enumerate(summary["steps"]):
            info = summary["runs"][m][i]
            w.writerow([m, summary["reference"], repr(h)] + ["" if vals[k][i] is None else repr(vals[k][i])
                                                             for k in QUANTITIES]
                       + [repr(summary["window_s"][m][i]), info["status"], repr(info["t_end_s"]), info["reason"]])
    return buf.getvalue()


def plot_trajectories(result: EquivalenceResult, step_index: int = -1) -> bytes:
    """PNG (bytes) of :func:`trajectories_figure` (what ``fbl equivalence --out`` writes).

    Parameters
    ----------
    result : EquivalenceResult
        What :func:`run_equivalence` returned.
    step_index : int, default -1
        Which of the study's steps to plot (default the last, the finest).

    Returns
    -------
    bytes
    """
    import matplotlib.pyplot as plt

    fig = trajectories_figure(result, step_index)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def trajectories_figure(result: EquivalenceResult, step_index: int = -1):
    """The matplotlib Figure of p, eta, their rates and the error norms against the reference, at one step:
    six panels (so no ``ax=``).

    Parameters
    ----------
    result : EquivalenceResult
        What :func:`run_equivalence` returned.
    step_index : int, default -1
        Which of the study's steps to plot (default the last, the finest).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    s = result.summary
    ref = s["reference"]
    labels = [ref] + [m for m in s["rmse"] if m != ref]
    styles = {"el": "--", "cel": ":", "ne": "-.", ref: "-"}
    widths = {"el": 1.0, "cel": 1.4, "ne": 1.0, ref: 2.2}
    err_color = {"el": "tab:red", "cel": "tab:blue", "ne": "tab:green"}
    comp = ("tab:blue", "tab:orange", "tab:green")
    fig, axes = plt.subplots(3, 2, figsize=(12, 10), sharex=True)
    rt = result.runs[ref][step_index]
    panels = ((axes[0, 0], 0, ("x", "y", "z")), (axes[0, 1], 6, ("phi", "theta", "psi")),
              (axes[1, 0], 3, ("vx", "vy", "vz")), (axes[1, 1], 9, ("dphi", "dtheta", "dpsi")))
    for label in labels:
        tr = result.runs[label][step_index]
        stride = max(1, len(tr.t) // 4000)
        tt, q = tr.t[::stride], tr.q[::stride]
        ls, lw = styles.get(label, "-."), widths.get(label, 1.0)
        for ax, j0, _ in panels:
            for j in range(3):
                ax.plot(tt, q[:, j0 + j], color=comp[j], ls=ls, lw=lw)
        if label != ref:
            K = min(len(tr.t), len(rt.t))
            for ax, sl, what in ((axes[2, 0], slice(0, 3), "p"), (axes[2, 1], slice(6, 9), "eta")):
                e = np.linalg.norm(tr.q[:K, sl] - rt.q[:K, sl], axis=1)[::stride]
                ax.semilogy(tr.t[:K:stride], np.maximum(e, 1e-18), color=err_color.get(label, "k"),
                            ls=styles.get(label, "-."),
                            label=f"|{what} {_LABEL.get(label, label)} - {what} {_LABEL.get(ref, ref)}|")
    model_keys = [Line2D([], [], color="k", ls=styles.get(m, "-."), lw=widths.get(m, 1.0),
                         label=_LABEL.get(m, m)) for m in labels]
    for ax, _, names in panels:
        comp_keys = [Line2D([], [], color=comp[j], lw=2, label=names[j]) for j in range(3)]
        ax.legend(handles=comp_keys + model_keys, fontsize=7, ncol=2)
    axes[0, 0].set_ylabel("p [m]")
    axes[0, 1].set_ylabel("eta [rad]")
    axes[1, 0].set_ylabel("p_dot [m/s]")
    axes[1, 1].set_ylabel("eta_dot [rad/s]")
    axes[2, 0].set_ylabel("position error norm [m]")
    axes[2, 1].set_ylabel("attitude error norm [rad]")
    for ax in axes[2]:
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=8)
    fig.suptitle(f"{s['vehicle']}, input {s['input']}, {s['integrator']} h = {rt.step:g} s "
                 f"(c-E-L lies on N-E; E-L departs)")
    fig.tight_layout()
    return fig
