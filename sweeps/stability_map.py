"""Stability over a gain grid: K_i alone, or a K_p x K_i map, both compensations side by side.

All grid points and both compensations are one batched flight.  The theory
drawn on top: the continuous Routh-Hurwitz line K_i = K_p K_d and the
sampled-data boundary of the exact-inversion axis loop (python-control).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fbl import theory
from fbl.boundary import FlightSetup, fly_gains
from fbl.controller import Gains
from fbl.results import provenance, save_figure, write_json

__all__ = ["StabilityMap", "stability_map", "plot_stability_map", "write_stability_map"]


@dataclass
class StabilityMap:
    """Arrays indexed [compensation, kp, ki]."""

    comps: tuple[str, ...]
    kp: np.ndarray
    ki: np.ndarray
    kd: float
    stable: np.ndarray
    growth_rate: np.ndarray
    max_error: np.ndarray
    setup: FlightSetup

    def boundary(self) -> np.ndarray:
        """Largest stable K_i on the grid [comp, kp] below the first unstable one (NaN if none stable)."""
        out = np.full(self.stable.shape[:2], np.nan)
        for c in range(self.stable.shape[0]):
            for p in range(self.stable.shape[1]):
                row = self.stable[c, p]
                first_bad = int(np.argmin(row)) if not row.all() else row.size
                if first_bad > 0:
                    out[c, p] = self.ki[first_bad - 1]
        return out

    def as_dict(self) -> dict:
        return {"comps": list(self.comps), "kp": self.kp, "ki": self.ki, "kd": self.kd, "stable": self.stable,
                "growth_rate_per_s": self.growth_rate, "max_error_rad": self.max_error,
                "grid_boundary_ki": self.boundary(), "plant": self.setup.plant}


def stability_map(setup: FlightSetup, kp: np.ndarray | float, ki: np.ndarray, kd: float = 40.0,
                  comps: tuple[str, ...] = ("el", "cel"), kp_pos: float = 4.0, kd_pos: float = 4.0,
                  progress: object | None = None) -> StabilityMap:
    """Fly every (comp, kp, ki) of the grid in one batch and classify each flight."""
    kp = np.atleast_1d(np.asarray(kp, dtype=float))
    ki = np.atleast_1d(np.asarray(ki, dtype=float))
    C, P, K = len(comps), kp.size, ki.size
    kp_b = np.broadcast_to(kp[None, :, None], (C, P, K)).ravel()
    ki_b = np.broadcast_to(ki[None, None, :], (C, P, K)).ravel()
    comp_b = [c for c in comps for _ in range(P * K)]
    res = fly_gains(setup, Gains(kp=kp_b, ki=ki_b, kd=kd, kp_pos=kp_pos, kd_pos=kd_pos), comp_b, progress=progress)
    shape = (C, P, K)
    return StabilityMap(tuple(comps), kp, ki, float(kd), res.stable.reshape(shape), res.growth_rate.reshape(shape),
                        res.max_error.reshape(shape), setup)


def plot_stability_map(m: StabilityMap):
    """Growth rate against K_i (one K_p) or a K_p x K_i stability map per compensation, theory on top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    C = len(m.comps)
    rate = m.setup.rate
    if m.kp.size == 1:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        kp = float(m.kp[0])
        for c, comp in enumerate(m.comps):
            g = m.growth_rate[c, 0]
            ax.plot(m.ki, np.where(np.isfinite(g), g, np.nan), ".-", label=f"{comp}: growth rate")
            bad = ~m.stable[c, 0]
            ax.plot(m.ki[bad], np.nan_to_num(g[bad], nan=0.0), "x", color=ax.lines[-1].get_color())
        ax.axhline(0.0, color="k", lw=0.6)
        ax.axvline(theory.routh_hurwitz_boundary(kp, m.kd), color="gray", ls="--",
                   label=r"Routh-Hurwitz $K_i = K_p K_d$")
        ax.axvline(theory.sampled_boundary(kp, m.kd, rate), color="gray", ls=":",
                   label=f"sampled-data boundary ({rate:g} Hz)")
        ax.set_xlabel(r"$K_i$ [1/s$^3$]")
        ax.set_ylabel("attitude-error growth rate [1/s]")
        ax.set_title(f"Stability against $K_i$ ($K_p$ = {kp:g}, $K_d$ = {m.kd:g}, {m.setup.plant} plant); "
                     "x: unstable", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        return fig
    fig, axes = plt.subplots(1, C, figsize=(5.5 * C, 4.5), sharey=True, squeeze=False)
    kp_line = np.linspace(m.kp.min(), m.kp.max(), 50)
    sampled = [theory.sampled_boundary(k, m.kd, rate, rtol=1e-4) for k in kp_line]
    for c, comp in enumerate(m.comps):
        ax = axes[0, c]
        ax.pcolormesh(m.kp, m.ki, m.stable[c].T.astype(float), cmap="RdYlGn", vmin=0, vmax=1, shading="nearest")
        ax.plot(kp_line, kp_line * m.kd, "k--", lw=1, label=r"$K_i = K_p K_d$ (continuous)")
        ax.plot(kp_line, sampled, "k:", lw=1.2, label="sampled-data boundary")
        ax.set_xlabel(r"$K_p$ [1/s$^2$]")
        ax.set_title(f"{comp} compensation (green: stable)", fontsize=10)
        ax.set_ylim(m.ki.min(), m.ki.max())
    axes[0, 0].set_ylabel(r"$K_i$ [1/s$^3$]")
    axes[0, 0].legend(fontsize=8, loc="upper left")
    fig.suptitle(f"Stability map, $K_d$ = {m.kd:g}, {m.setup.plant} plant", fontsize=10)
    fig.tight_layout()
    return fig


def write_stability_map(m: StabilityMap, out: str | Path, config: dict) -> list[Path]:
    import matplotlib.pyplot as plt

    out = Path(out)
    fig = plot_stability_map(m)
    paths = save_figure(fig, out / "stability")
    plt.close(fig)
    paths.append(write_json(out / "stability.json", m.as_dict() | {"config": config, "setup": m.setup.as_dict(),
                                                                    "provenance": provenance()}))
    return paths
