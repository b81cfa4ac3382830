"""How the K_i boundary falls with the tilt of the helix, for both compensations.

On a yaw-tangent helix of radius r at angular rate W the reference attitude is
constant up to a steady yaw rate (a relative equilibrium) tilted by
``atan(r W^2 / g)``.  For each tilt the whole sampled closed loop is linearised
there (:func:`fbl.analysis.theory.linear_boundary`) and its K_i boundary found; some
tilts can be checked by simulation (:func:`fbl.analysis.boundary.simulated_boundary`).
With E-L compensation the plant realises ``eta'' = G v + ...`` with
``G = W^-1 J^-1 W^T J W`` (:func:`fbl.analysis.theory.el_gain_matrix`), not ``v``; the
eigenvalues of G at the tilted attitude are reported alongside: ``{1, e^{+-i tilt}}``, a rotation.

``decompose=True`` splits E-L's loss into its sources, each a linearised boundary of the whole loop:
``el_inertia_error`` (E-L's map of the commanded eta_ddot, c-E-L's Coriolis term) and
``el_coriolis_error`` (the reverse), from :mod:`fbl.control.compensation`; and ``rotation_modal``, the sampled
axis loop with its commanded acceleration turned by the tilt (:func:`fbl.analysis.theory.rotated_axis_boundary`):
what the rotation alone does with nothing else of the loop (no outer position loop, no Coriolis terms).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from fbl.analysis import theory
from fbl.analysis.boundary import simulated_boundary
from fbl.analysis.linear_engine import Group, LoopSettings, default_linear_plant, ki_boundaries, linearize_groups
from fbl.analysis.penalty import check_tilts_deg
from fbl.control.controller import Gains
from fbl.control.flatness import desired_attitude
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import check_positive
from fbl.io.results import provenance, save_figure, write_json
from fbl.sim.setup import FlightSetup
from trajectories.shapes import Helix, helix_rate_for_tilt

__all__ = ["TiltStudy", "tilt_study", "plot_tilt", "write_tilt"]


@dataclass
class TiltStudy:
    tilt_deg: np.ndarray
    helix_rate: np.ndarray
    radius: float
    linear: dict[str, np.ndarray]
    simulated: dict[str, dict[float, float]] = field(default_factory=dict)
    gain_eigenvalues: np.ndarray | None = None
    kp: float = float(Gains.kp)
    kd: float = float(Gains.kd)
    rate: float = 1000.0
    decomposition: dict[str, np.ndarray] = field(default_factory=dict)
    plant: str = "analytic"

    def as_dict(self) -> dict:
        return {"tilt_deg": self.tilt_deg, "helix_rate_rad_s": self.helix_rate, "radius_m": self.radius,
                "plant": self.plant,
                "linear_boundary": self.linear, "kp": self.kp, "kd": self.kd, "rate_hz": self.rate,
                "decomposition": self.decomposition,
                "simulated_boundary": {c: [{"tilt_deg": t, "ki": v} for t, v in d.items()]
                                       for c, d in self.simulated.items()},
                "el_gain_eigenvalues_real": None if self.gain_eigenvalues is None else self.gain_eigenvalues.real,
                "routh_hurwitz": self.kp * self.kd,
                "sampled_axis": theory.sampled_boundary(self.kp, self.kd, self.rate)}


def check_tilts(name: str, tilts: npt.ArrayLike, vehicle: Vehicle | None = None) -> np.ndarray:
    """``tilts`` [deg] as a float array of distinct tilts, each in [0, 90) and below what ``vehicle``'s thrust
    holds; else :class:`ParameterError` naming ``name`` (:func:`fbl.analysis.penalty.check_tilts_deg`; an empty
    list is allowed here: no tilts to simulate)."""
    if np.size(tilts) == 0:
        return np.zeros(0)
    return check_tilts_deg(name, tilts, vehicle)


def tilt_study(vehicle: Vehicle, tilt_deg: np.ndarray, radius: float = 5.0, climb: float = 0.5,
               kp: float = float(Gains.kp), kd: float = float(Gains.kd), kp_pos: float = float(Gains.kp_pos),
               kd_pos: float = float(Gains.kd_pos), rate: float = 1000.0,
               comps: tuple[str, ...] = ("el", "cel"), simulate_at: tuple[float, ...] = (),
               sim_duration: float = 4.0, rtol: float = 1e-4, decompose: bool = False,
               plant: str | None = None) -> TiltStudy:
    """Linearised (and optionally simulated) K_i boundary against helix tilt [deg] (``decompose``: see above), on
    ``plant`` (linearised and flown; None: the vehicle's own rotor physics,
    :func:`fbl.analysis.linear_engine.default_linear_plant`).

    Tilts (``tilt_deg`` and ``simulate_at``) must lie in [0, 90) deg: the tilt of a
    level helix is ``atan(r W^2 / g)``, 90 deg only in the limit W -> infinity.
    """
    from fbl.control.compensation import el_coriolis_error, el_inertia_error

    tilt_deg = check_tilts("tilt_deg", tilt_deg, vehicle)
    check_tilts("simulate_at", simulate_at, vehicle)
    check_positive("radius", radius)
    plant = default_linear_plant(vehicle) if plant is None else plant
    settings = LoopSettings.of(vehicle, plant_name=plant, rate=rate)
    W = helix_rate_for_tilt(np.radians(tilt_deg), radius, vehicle.gravity)

    named = list(comps) + ([el_inertia_error, el_coriolis_error] if decompose else [])
    # every (compensation, tilt) is one cell of one batched linearisation (fbl.analysis.linear_engine)
    groups = [Group(Helix(radius, w, climb), c, np.array([float(kp)]), np.array([float(kd)]), float(kp_pos),
                    float(kd_pos)) for c in named for w in W]
    ki = ki_boundaries(linearize_groups(settings, groups), rtol).ki.reshape(len(named), -1)
    linear = {c: ki[i] for i, c in enumerate(comps)}
    dec: dict[str, np.ndarray] = {}
    if decompose:
        dec["el_inertia_error"] = ki[len(comps)]
        dec["el_coriolis_error"] = ki[len(comps) + 1]
        dec["rotation_modal"] = np.array([theory.rotated_axis_boundary(kp, kd, rate, np.radians(t)) for t in tilt_deg])
    eig = []
    for w in W:
        r = Helix(radius, w, climb)(0.0)
        d = desired_attitude(r.a, r.j, r.s, r.psi, r.psi_dot, r.psi_ddot, vehicle.mass, vehicle.gravity)
        eig.append(np.sort(np.linalg.eigvals(theory.el_gain_matrix(d.eta[0], vehicle.inertia))))
    sim: dict[str, dict[float, float]] = {c: {} for c in comps}
    for t in simulate_at:
        w = float(helix_rate_for_tilt(np.radians(t), radius, vehicle.gravity))
        setup = FlightSetup(vehicle, Helix(radius, w, climb), duration=sim_duration, plant_name=plant, rate=rate)
        for c in comps:
            sim[c][float(t)] = simulated_boundary(setup, c, kp, kd, kp_pos, kd_pos, rtol=1e-3).ki_boundary
    return TiltStudy(tilt_deg, W, float(radius), linear, sim, np.array(eig), kp, kd, rate, dec, plant)


def plot_tilt(s: TiltStudy, ax: Any = None):
    """Linearised (and simulated) K_i boundary against tilt, both compensations; returns the Figure
    (``ax``: draw into these matplotlib Axes instead of a new figure)."""
    import matplotlib.pyplot as plt

    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
    else:
        fig = ax.figure
    for c, vals in s.linear.items():
        line = ax.plot(s.tilt_deg, vals, "-", label=f"{c}: linearised closed loop")[0]
        if s.simulated.get(c):
            t, v = zip(*sorted(s.simulated[c].items()), strict=True)
            ax.plot(t, v, "o", color=line.get_color(), label=f"{c}: simulated (bisection)")
    styles = {"el_inertia_error": ("--", "E-L inertia error only (linearised loop)"),
              "el_coriolis_error": (":", "E-L Coriolis error only (linearised loop)"),
              "rotation_modal": ("-.", r"rotation $e^{i\,\mathrm{tilt}}$ of the commanded $\ddot\eta$ alone "
                                       "(axis loop)")}
    for key, vals in s.decomposition.items():
        ls, label = styles[key]
        ax.plot(s.tilt_deg, vals, ls, lw=1.2, label=label)
    ax.axhline(s.kp * s.kd, color="gray", ls="--", lw=0.8, label=r"Routh-Hurwitz $K_p K_d$")
    ax.set_xlabel("helix tilt [deg]  (atan(r W$^2$/g), yaw along the path)")
    ax.set_ylabel(r"largest stable $K_i$ [1/s$^3$]")
    ax.set_title(f"K_i boundary against helix tilt ($K_p$ = {s.kp:g}, $K_d$ = {s.kd:g}, r = {s.radius:g} m)",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if own:
        fig.tight_layout()
    return fig


def write_tilt(s: TiltStudy, out: str | Path, config: dict) -> list[Path]:
    import matplotlib.pyplot as plt

    out = Path(out)
    fig = plot_tilt(s)
    paths = save_figure(fig, out / "tilt")
    plt.close(fig)
    paths.append(write_json(out / "tilt.json", s.as_dict() | {"config": config, "provenance": provenance()}))
    return paths
