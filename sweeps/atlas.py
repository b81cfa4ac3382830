"""The atlas: how much K_i the literature E-L model costs, over a vehicle's whole (K_p, K_d) plane and helix tilt.

For every (tilt, K_p, K_d) the sampled closed loop is linearised at the yaw-tangent helix's relative equilibrium
(tilt ``atan(r W^2 / g)`` set by the helix rate W) on the plant named (``analytic``: the paper's N-E plant;
``analytic-rotors``: the same airframe with the vehicle's rotor states, motor lag and the reaction allocation),
for E-L and for c-E-L compensation, and the K_i boundary of each is found (:mod:`fbl.analysis.linear_engine`:
one batched linearisation, the boundary from ``A0 + K_i S``).  The **penalty** is ``1 - K_i,EL / K_i,cEL``: the
fraction of c-E-L's stable K_i range that E-L loses.  Cells where c-E-L has no stable K_i > 0 have no penalty
(``status_cel = "no stable K_i"``); where only E-L has none the penalty is 1 (all of it lost).

**Default ranges** (:func:`default_gain_ranges`) come from the vehicle, not from paper-x:

* the rotor authority ``alpha_max`` (:func:`rotor_authority`): the largest angular acceleration about the
  weaker of the tilt axes x, y that the rotors can give while holding the hover thrust, within
  ``[0, max_rotor_speed]`` (a linear programme over the squared speeds).  Yaw's authority, a drag torque, is
  10-60 times smaller on every preset (paper-x 11.9 against 143 rad/s^2, the Iris 1.7 against 26); it is
  reported, not used: it bounds the yaw error a gain can correct without clipping, which vehicles tune apart,
  and the small-signal boundary the atlas maps does not depend on it;
* ``K_p,auth = alpha_max / e_ref``, the K_p at which an attitude error ``e_ref`` (0.02 rad, the kick of the
  boundary flights) asks for all of it;
* the motor lag tau: a first-order lag caps the single-axis continuous loop at ``K_i < K_p K_d - tau K_p^2``,
  which needs ``K_d > tau K_p``; with ``K_p >= K_d^2 / 4`` (damping ratio <= 1) that leaves ``K_d < 4 / tau``;
* the sampling: ``K_d h <= 0.2``.

``K_d`` spans ``[K_d,hi / 100, K_d,hi]`` with ``K_d,hi = min(0.2 / h, 4 / tau)``, and ``K_p`` spans
``[K_p,hi / 300, K_p,hi]`` with ``K_p,hi = min(4 K_p,auth, 2 K_d,hi / tau)``, both log-spaced.  A cell is
**flyable** when c-E-L has a stable K_i > 0 there (the lag, the outer loop and the sampling included, as the
plant has them), ``K_p e_ref <= alpha_max`` (an e_ref error does not saturate the rotors), and the attitude
loop is at least as fast as the position loop it serves: every root of ``s^3 + K_d s^2 + K_p s + K_i`` (K_i at
half the c-E-L boundary) has a real part <= -sqrt(K_p,pos) (2 rad/s by default; overdamped corners of the plane,
K_p << K_d^2, have modes of many seconds there, no usable attitude loop and no decidable simulation).

**Reference tuning** (:func:`sweeps.atlas_tuning.reference_tuning`): at each tilt, among flyable cells whose PD part
has a damping ratio ``K_d / (2 sqrt(K_p))`` in [0.6, 1.2] (where the tunings in use sit), the c-E-L gains whose
single-axis loop ``L(s) = (K_d s^2 + K_p s + K_i) / (s^3 (1 + tau s)) e^{-s h / 2}`` at ``K_i`` half its c-E-L
boundary (6 dB of K_i margin) has a phase margin >= 45 deg, with the largest crossover frequency. Published tunings
(:data:`PUBLISHED_TUNINGS`) are evaluated at their own gains, in range or not.

The map and its defaults are here, the reference tuning :mod:`sweeps.atlas_tuning`; the simulated check of its cells
is :mod:`sweeps.atlas_verify`, its dataset, figure and files :mod:`sweeps.atlas_outputs`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fbl.analysis import coupled_axes, theory
from fbl.analysis.linear_engine import STATUS_NO_STABLE, STATUS_OK, LoopSettings
from fbl.analysis.penalty import COMPS, check_peak_tilts_deg, check_tilts_deg, el_penalty, penalty_of
from fbl.control.controller import Gains, resolve_allocation
from fbl.dynamics import kinematics as kin
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError, check_finite
from trajectories.registry import TrajectorySpec
from trajectories.shapes import Helix, helix_rate_for_tilt

__all__ = ["COMPS", "E_REF", "ZETA_BAND", "PUBLISHED_TUNINGS", "Atlas", "rotor_authority", "default_gain_ranges",
           "atlas", "ATLAS_SEQUENCES", "check_atlas_sequence", "published_penalties",
           "rotation_rule", "coupled_rule", "modal_angle_deg", "phase_margin"]

#: The attitude error [rad] the rotor-authority bound refers to: the kick of the boundary flights.
E_REF = 0.02

#: The damping ratio K_d / (2 sqrt(K_p)) of the PD part that a reference tuning must have: the band of the tunings
#: in use (the paper's assumed 400/40: 1.0; RotorPy's Crazyflie 544/46.64: 1.0 and 1030/51: 0.79).
ZETA_BAND = (0.6, 1.2)

#: Published attitude tunings, per preset: (label, K_p [1/s^2], K_d [1/s], source).  RotorPy's gains are in
#: angular-acceleration units (torque = J(-K_p e_R - K_d e_omega) + omega x J omega), the units of fbl's K_p, K_d.
PUBLISHED_TUNINGS: dict[str, list[tuple[str, float, float, str]]] = {
    "crazyflie": [
        ("RotorPy attitude modes", 1030.0, 51.0, "RotorPy (spencerfolk/rotorpy) kp_att, kd_att for the Crazyflie"),
        ("RotorPy SE(3) default", 544.0, 46.64, "RotorPy SE3Control default kp_att, kd_att"),
    ],
}


def rotor_authority(vehicle: Vehicle) -> np.ndarray:
    """The largest angular acceleration [rad/s^2] about each body axis at hover thrust, within the speed limits.

    For each axis a linear programme over the squared speeds ``u = w^2`` (``0 <= u <= max_rotor_speed^2`` where
    the vehicle has a maximum): maximise the torque ``M_i`` with ``[T, M] = A u`` (eq. 3), ``T = m g`` and the
    other two torques 0; both signs, the smaller one; divided by ``J_ii``.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (allocation matrix, mass, inertia, max rotor speed).

    Returns
    -------
    ndarray, shape (3,)
        ``alpha_max`` about x, y, z [rad/s^2].
    """
    from scipy.optimize import linprog

    A = vehicle.allocation
    n = vehicle.n_rotors
    umax = None if vehicle.max_rotor_speed is None else float(vehicle.max_rotor_speed) ** 2
    out = np.empty(3)
    for axis in range(3):
        best = np.inf
        for sign in (1.0, -1.0):
            others = [1 + k for k in range(3) if k != axis]
            A_eq = np.vstack([A[0], A[others]])
            b_eq = np.array([vehicle.weight, 0.0, 0.0])
            res = linprog(-sign * A[1 + axis], A_eq=A_eq, b_eq=b_eq, bounds=[(0.0, umax)] * n, method="highs")
            if res.status != 0:
                raise ParameterError("vehicle", vehicle.name, "a vehicle that can hover within its speed limits",
                                     f"linprog: {res.message}")
            best = min(best, -res.fun)
        out[axis] = best / vehicle.inertia[axis, axis]
    return out


def default_gain_ranges(vehicle: Vehicle, rate: float, n_kp: int = 32, n_kd: int = 32) -> tuple[np.ndarray,
                                                                                                 np.ndarray, dict]:
    """Log-spaced K_p and K_d covering the vehicle's flyable region (module docstring), and how they were chosen.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    rate : float
        Control rate [Hz].
    n_kp, n_kd : int, default 32
        Grid sizes.

    Returns
    -------
    kp, kd : ndarray
        The grids [1/s^2], [1/s].
    rule : dict
        ``alpha_max``, ``kp_authority``, ``motor_time_constant``, ``kd_max``, ``kp_max`` and the rule in words.
    """
    h = 1.0 / float(rate)
    tau = float(vehicle.motor_time_constant)
    alpha = rotor_authority(vehicle)
    kp_auth = float(np.min(alpha[:2])) / E_REF
    kd_hi = 0.2 / h if tau <= 0 else min(0.2 / h, 4.0 / tau)
    kp_hi = 4.0 * kp_auth if tau <= 0 else min(4.0 * kp_auth, 2.0 * kd_hi / tau)
    rule = {"alpha_max_rad_s2": alpha.tolist(), "e_ref_rad": E_REF, "kp_authority": kp_auth,
            "motor_time_constant_s": tau, "kd_max": kd_hi, "kp_max": kp_hi,
            "rule": "K_d in [K_d,max/100, K_d,max], K_d,max = min(0.2/h, 4/tau); K_p in [K_p,max/300, K_p,max], "
                    "K_p,max = min(4 alpha_max/e_ref, 2 K_d,max/tau); alpha_max: rotor authority about the weaker tilt "
                    "axis (x, y) at hover thrust; e_ref = 0.02 rad; log-spaced"}
    return np.geomspace(kp_hi / 300.0, kp_hi, n_kp), np.geomspace(kd_hi / 100.0, kd_hi, n_kd), rule


@dataclass
class Atlas:
    """E-L's penalty over (tilt, K_p, K_d); arrays indexed [tilt, kp, kd] (and [..., comp] for the boundaries).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    settings : LoopSettings
        Plant and timing.
    tilts_deg, kp, kd : ndarray
        The grid.
    ki : ndarray, shape (T, P, D, 2)
        K_i boundary [1/s^3] of E-L (comp 0) and c-E-L (comp 1); 0 where there is none.
    status : ndarray of str, shape (T, P, D, 2)
        The boundary's status (:data:`fbl.analysis.linear_engine.STATUSES`).
    radius, climb : float
        The helix [m], [m/s]; on a periodic path its size [m] (the registry's radius) and 0.
    kp_pos, kd_pos : float
        Position gains.
    ranges : dict
        How the gain ranges were chosen (:func:`default_gain_ranges`, or ``{"rule": "given"}``).
    alpha_max : ndarray, shape (3,)
        Rotor authority [rad/s^2].
    wall_s : float
        Seconds the computation took.
    extra : dict
        More JSON fields (how the cells were run).
    trajectory : str, default "helix"
        ``"helix"`` (``tilts_deg`` are helix tilts) or a periodic reference of
        :data:`sweeps.atlas_periodic.PERIODIC_PATHS` (``tilts_deg`` are its peak tilts; Floquet boundaries).
    residual : ndarray, shape (T, P, D, 2), optional
        On a periodic path: each boundary's largest periodic-orbit closing error (relative).
    period_ticks : ndarray of int, shape (T,), optional
        On a periodic path: control ticks per period at each peak tilt.
    """

    vehicle: Vehicle
    settings: LoopSettings
    tilts_deg: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray
    status: np.ndarray
    radius: float
    climb: float
    kp_pos: float
    kd_pos: float
    ranges: dict
    alpha_max: np.ndarray
    wall_s: float
    extra: dict = field(default_factory=dict)
    trajectory: str = "helix"
    residual: np.ndarray | None = None
    period_ticks: np.ndarray | None = None

    @property
    def is_helix(self) -> bool:
        """Whether the cells are the yaw-tangent helix's (relative equilibria) rather than a periodic path's."""
        return self.trajectory == "helix"

    def reference(self, tilt_index: int) -> Any:
        """The reference of tilt ``tilt_index``: the helix of that tilt (radius, climb), or the periodic path of that
        peak tilt and size (:class:`trajectories.registry.TrajectorySpec` ``peak_tilt``).

        Parameters
        ----------
        tilt_index : int
            Index into ``tilts_deg``.
        """
        if self.is_helix:
            return self.helix(tilt_index)
        return TrajectorySpec(name=self.trajectory, radius=self.radius, peak_tilt=float(self.tilts_deg[tilt_index])
                              ).build()

    def helix(self, tilt_index: int) -> Helix:
        """The yaw-tangent helix of tilt ``tilts_deg[tilt_index]``, radius ``radius`` and climb ``climb``: the
        atlas's reference on the helix, and on a periodic path the helix of the same tilt and size its reference
        tuning is found on (:mod:`sweeps.atlas_tuning`).

        Parameters
        ----------
        tilt_index : int
            Index into ``tilts_deg``.
        """
        w = float(helix_rate_for_tilt(np.radians(float(self.tilts_deg[tilt_index])), self.radius,
                                      self.vehicle.gravity))
        return Helix(self.radius, w, self.climb)

    @property
    def allocation_flown(self) -> str:
        """The controller's allocation with ``"auto"`` resolved for the plant (``reaction`` on the rotor plant when
        J_r > 0, else ``static``; :func:`fbl.control.controller.resolve_allocation`)."""
        return resolve_allocation(self.settings.allocation, self.settings.rotor_states, self.vehicle.rotor_inertia)

    @property
    def penalty(self) -> np.ndarray:
        """(T, P, D): ``1 - K_i,EL / K_i,cEL`` (:func:`fbl.analysis.penalty.penalty_of`)."""
        return penalty_of(self.ki, self.status)

    @property
    def authority_ok(self) -> np.ndarray:
        """(P,): ``K_p e_ref <= alpha_max`` about the weaker of the tilt axes x, y (module docstring)."""
        return self.kp * E_REF <= float(np.min(self.alpha_max[:2]))

    @property
    def fast_enough(self) -> np.ndarray:
        """(T, P, D): every root of ``s^3 + K_d s^2 + K_p s + K_i`` (one axis under exact inversion, K_i at half the
        c-E-L boundary) has a real part <= -sqrt(K_p,pos): the attitude loop is at least as fast as the position
        loop it serves (a cascade's time-scale separation).  False where c-E-L has no boundary."""
        KP, KD = np.meshgrid(self.kp, self.kd, indexing="ij")
        ki = 0.5 * self.ki[..., 1]
        comp = np.zeros(ki.shape + (3, 3))  # companion matrices of the cubic, batched
        comp[..., 0, 0], comp[..., 0, 1], comp[..., 0, 2] = -KD, -KP, -ki
        comp[..., 1, 0] = comp[..., 2, 1] = 1.0
        slowest = np.max(np.linalg.eigvals(comp).real, axis=-1)
        return (self.status[..., 1] == STATUS_OK) & (slowest <= -np.sqrt(self.kp_pos))

    @property
    def flyable(self) -> np.ndarray:
        """(T, P, D): c-E-L has a stable K_i > 0, the rotors have the authority for K_p, and the attitude loop is
        as fast as the position loop (:attr:`fast_enough`)."""
        return (self.status[..., 1] == STATUS_OK) & self.authority_ok[None, :, None] & self.fast_enough

    def penalty_range(self, tilt_index: int) -> tuple[float, float] | None:
        """(min, max) of the penalty over the flyable cells at one tilt; None if none is flyable.

        Parameters
        ----------
        tilt_index : int
            Index into ``tilts_deg``.
        """
        p = self.penalty[tilt_index][self.flyable[tilt_index]]
        return (float(np.min(p)), float(np.max(p))) if p.size else None

    def max_flyable_kpkd(self, tilt_index: int = 0) -> float | None:
        """The largest K_p K_d [1/s^3] among the flyable cells at one tilt (None if none).

        Parameters
        ----------
        tilt_index : int, default 0
            Index into ``tilts_deg``.
        """
        prod = self.kp[:, None] * self.kd[None, :]
        f = self.flyable[tilt_index]
        return float(prod[f].max()) if f.any() else None

    def as_dict(self) -> dict:
        """The JSON form: lists indexed [tilt][kp][kd] (null where there is none)."""
        def nulls(a: np.ndarray, ok: np.ndarray) -> list:
            return np.where(ok, a, np.array(None)).tolist()

        st = self.status
        return {
            "vehicle": self.vehicle.name, "plant": self.settings.plant, "tilts_deg": self.tilts_deg.tolist(),
            "kp": self.kp.tolist(), "kd": self.kd.tolist(),
            "ki_boundary": {c: nulls(self.ki[..., i], st[..., i] == STATUS_OK) for i, c in enumerate(COMPS)},
            "status": {c: st[..., i].tolist() for i, c in enumerate(COMPS)},
            "penalty": nulls(self.penalty, np.isfinite(self.penalty)),
            "flyable": self.flyable.tolist(),
            "gain_ranges": self.ranges, "alpha_max_rad_s2": self.alpha_max.tolist(),
            "radius_m": self.radius, "climb_m_s": self.climb, "kp_pos": self.kp_pos, "kd_pos": self.kd_pos,
            "rate_hz": self.settings.rate, "plant_step_s": self.settings.plant_step,
            "integrator": self.settings.integrator, "sequence": self.settings.sequence,
            "allocation": self.settings.allocation, "allocation_flown": self.allocation_flown,
            "yaw_ratio": self.settings.yaw_ratio, "wall_s": self.wall_s, "trajectory": self.trajectory,
        } | self._periodic_dict() | self.extra

    def _periodic_dict(self) -> dict:
        """The periodic path's fields: its period per peak tilt and each boundary's orbit residual."""
        if self.is_helix or self.residual is None or self.period_ticks is None:
            return {}
        h = 1.0 / self.settings.rate
        return {"size_m": self.radius, "period_ticks": self.period_ticks.tolist(),
                "period_s": (self.period_ticks * h).tolist(),
                "orbit_residual": {c: self.residual[..., i].tolist() for i, c in enumerate(COMPS)}}


def _check_grid(name: str, values: object, unit: str) -> np.ndarray:
    arr = np.atleast_1d(check_finite(name, values)).astype(float)
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(name, values, "a 1-D list of at least one value")
    if np.any(arr <= 0):
        raise ParameterError(name, float(arr[arr <= 0][0]), f"gains > 0 {unit}")
    return arr


#: The sequences the helix atlas maps: E-L needs a Tait-Bryan sequence (:func:`fbl.dynamics.kinematics.check_body_axis`)
#: and the helix's relative equilibrium a first rotation about z
#: (:func:`fbl.analysis.linear_engine.check_relative_equilibrium`).
ATLAS_SEQUENCES = tuple(s for s in kin.TAIT_BRYAN if s[0] == "Z")


def check_atlas_sequence(sequence: str) -> str:
    """Validate the atlas's Euler sequence (one of :data:`ATLAS_SEQUENCES`); return it upper-case.

    Parameters
    ----------
    sequence : str
        Euler sequence.
    """
    seq = kin.check_sequence(sequence)
    if seq not in ATLAS_SEQUENCES:
        raise ParameterError("sequence", sequence, f"one of {', '.join(ATLAS_SEQUENCES)} for the helix atlas (E-L "
                             "needs a Tait-Bryan sequence; with a first rotation about x or y the Euler angles change "
                             "along the helix and its closed loop is periodic, not a relative equilibrium)")
    return seq


def atlas(vehicle: Vehicle, tilts_deg: np.ndarray | tuple = (0.0, 15.0, 30.0, 45.0), kp: np.ndarray | None = None,
          kd: np.ndarray | None = None, plant: str = "analytic-rotors", radius: float = TrajectorySpec.radius,
          climb: float = TrajectorySpec.climb, kp_pos: float = float(Gains.kp_pos), kd_pos: float = float(Gains.kd_pos),
          rate: float = 1000.0, plant_step: float = 1e-3, integrator: str = "rk4",
          sequence: str = kin.DEFAULT_SEQUENCE, allocation: str = "auto", rtol: float | None = None,
          yaw_ratio: float = 1.0, trajectory: str = "helix", *, processes: int = 1, client: Any = None,
          checkpoint: Any = None, resume: bool = False, progress: object | None = None,
          on_chunk: Any = None, chunk_pairs: int | None = None, jacobian_stride: int | None = None) -> Atlas:
    """E-L and c-E-L K_i boundaries over (tilt, K_p, K_d), one batched linearisation (module docstring).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    tilts_deg : array_like, default (0, 15, 30, 45)
        Helix tilts [deg], distinct, each in [0, 90) and below the vehicle's
        :func:`~fbl.analysis.penalty.max_tilt_deg`; on a periodic ``trajectory`` its peak tilts, each > 0.
    kp, kd : ndarray, optional
        The gain grids [1/s^2], [1/s]; default :func:`default_gain_ranges` (32 each on the helix,
        :data:`sweeps.atlas_periodic.PERIODIC_GRID` on a periodic path).
    plant, radius, climb, kp_pos, kd_pos, rate, plant_step, integrator, sequence, allocation
        The loop and the helix, as :func:`fbl.analysis.penalty.el_penalty` takes them (the same defaults; the atlas
        is that penalty over the grid); ``rate`` [Hz] also sets the default grids.  On a periodic ``trajectory``
        ``radius`` is its size [m] and ``climb`` is not used.
    rtol : float, optional
        Relative tolerance of each boundary: 1e-4 on the helix, 1e-3 on a periodic path (the Floquet search's).
    yaw_ratio : float, default 1
        The yaw loop's bandwidth relative to roll and pitch, r (yaw K_p, K_d, K_i = r^2, r, r^3 times the cell's;
        :func:`fbl.control.controller.yaw_scaled`); the grids, boundaries and flyable region are roll/pitch's.
    trajectory : str, default "helix"
        ``"helix"``: the yaw-tangent helix's relative equilibria (one batched linearisation); or a periodic path of
        :data:`sweeps.atlas_periodic.PERIODIC_PATHS`: Floquet boundaries in chunks
        (:mod:`sweeps.atlas_periodic`).
    processes, client, checkpoint, resume, progress, on_chunk, chunk_pairs
        A periodic path's chunks (:func:`sweeps.atlas_periodic.run_periodic_cells`): local processes, a Dask client
        or scheduler address, the checkpoint directory, whether to reuse its chunks, progress, a callback per
        chunk stored, gain pairs per chunk.  Not used on the helix.
    jacobian_stride : int, optional
        A periodic path's tick Jacobians by finite differences every this many ticks, the others interpolated
        (:func:`fbl.analysis.floquet.floquet_boundaries`; default :data:`fbl.analysis.floquet.JACOBIAN_STRIDE`).

    Returns
    -------
    Atlas
    """
    from fbl.analysis.floquet import JACOBIAN_STRIDE, check_stride
    from sweeps.atlas_periodic import PERIODIC_GRID, check_periodic_path

    t0 = time.perf_counter()
    stride = check_stride(JACOBIAN_STRIDE if jacobian_stride is None else jacobian_stride)
    periodic = trajectory != "helix"
    if periodic:
        check_periodic_path(trajectory)
        kin.check_body_axis(sequence)
    else:
        check_atlas_sequence(sequence)
    tilts = (check_peak_tilts_deg("peak_tilts_deg", tilts_deg, vehicle) if periodic
             else check_tilts_deg("tilts_deg", tilts_deg, vehicle))
    if kp is None or kd is None:  # a periodic path's cells cost ~100 helix cells each: 16 x 16 there
        n = PERIODIC_GRID if periodic else 32
        kp_d, kd_d, rule = default_gain_ranges(vehicle, rate, n, n)
        kp = kp_d if kp is None else kp
        kd = kd_d if kd is None else kd
    else:
        rule = {"rule": "given"}
    kp = _check_grid("kp", kp, "1/s^2")
    kd = _check_grid("kd", kd, "1/s")
    KP, KD = np.meshgrid(kp, kd, indexing="ij")
    shape = (tilts.size, kp.size, kd.size, len(COMPS))
    if not periodic:
        pen = el_penalty(vehicle, KP.ravel(), KD.ravel(), tilts, plant, radius=radius, climb=climb, kp_pos=kp_pos,
                         kd_pos=kd_pos, rate=rate, plant_step=plant_step, integrator=integrator, sequence=sequence,
                         allocation=allocation, rtol=1e-4 if rtol is None else rtol, yaw_ratio=yaw_ratio)
        ki, status, settings = pen.ki.reshape(shape), pen.status.reshape(shape), pen.settings
        return Atlas(vehicle, settings, tilts, kp, kd, ki, status, pen.radius, float(climb), float(kp_pos),
                     float(kd_pos), rule, rotor_authority(vehicle), time.perf_counter() - t0)
    return _periodic_atlas(vehicle, tilts, kp, kd, plant, radius, kp_pos, kd_pos, rate, plant_step, integrator,
                           sequence, allocation, 1e-3 if rtol is None else rtol, yaw_ratio, trajectory, rule, t0,
                           dict(processes=processes, client=client, checkpoint=checkpoint, resume=resume,
                                progress=progress, on_chunk=on_chunk), chunk_pairs, stride)


def _periodic_atlas(vehicle: Vehicle, tilts: np.ndarray, kp: np.ndarray, kd: np.ndarray, plant: str, radius: float,
                    kp_pos: float, kd_pos: float, rate: float, plant_step: float, integrator: str, sequence: str,
                    allocation: str, rtol: float, yaw_ratio: float, trajectory: str, rule: dict, t0: float,
                    run: dict, chunk_pairs: int | None, stride: int) -> Atlas:
    """:func:`atlas` on a periodic path: the Floquet boundaries of its cells in chunks."""
    from fbl.analysis.linear_engine import LINEAR_PLANTS
    from fbl.control.feasibility import check_flyable
    from fbl.errors import check_choice
    from sweeps.atlas_periodic import DEFAULT_CHUNK_PAIRS, PeriodicAtlasJob, run_periodic_cells

    check_choice("plant", plant, LINEAR_PLANTS)
    radius = float(radius)
    if not (np.isfinite(radius) and radius > 0):
        raise ParameterError("radius", radius, "a path size > 0 m")
    for tilt in tilts:  # before any chunk: a path the rotors cannot fly has no orbit to linearise about
        check_flyable(vehicle, TrajectorySpec(name=trajectory, radius=radius, peak_tilt=float(tilt)), rate, sequence,
                      tilt_name="peak_tilts_deg")
    settings = LoopSettings.of(vehicle, plant_name=plant, rate=rate, plant_step=plant_step, integrator=integrator,
                               sequence=sequence, allocation=allocation, yaw_ratio=yaw_ratio)
    KP, KD = np.meshgrid(kp, kd, indexing="ij")
    options = (("plant", plant), ("kp_pos", float(kp_pos)), ("kd_pos", float(kd_pos)), ("rate", float(rate)),
               ("plant_step", float(plant_step)), ("integrator", integrator), ("sequence", sequence),
               ("allocation", allocation), ("rtol", float(rtol)), ("yaw_ratio", float(yaw_ratio)),
               ("jacobian_stride", stride))
    job = PeriodicAtlasJob(vehicle, trajectory, radius, tuple(float(t) for t in tilts),
                           tuple(float(x) for x in KP.ravel()), tuple(float(x) for x in KD.ravel()), options,
                           int(chunk_pairs) if chunk_pairs is not None else DEFAULT_CHUNK_PAIRS)
    got = run_periodic_cells(job, **run)
    shape = (tilts.size, kp.size, kd.size, len(COMPS))
    return Atlas(vehicle, settings, tilts, kp, kd, got["ki"].reshape(shape), got["status"].reshape(shape), radius,
                 0.0, float(kp_pos), float(kd_pos), rule, rotor_authority(vehicle), time.perf_counter() - t0,
                 {"chunks": got["run"], "rtol": float(rtol), "jacobian_stride": stride}, trajectory,
                 got["residual"].reshape(shape),
                 got["period_ticks"])


def phase_margin(kp: np.ndarray, ki: np.ndarray, kd: np.ndarray, tau: float, h: float,
                 n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """Phase margin [deg] and crossover [rad/s] of ``L(s) = (K_d s^2 + K_p s + K_i) / (s^3 (1 + tau s)) e^{-s h/2}``.

    The single attitude axis after exact inversion with a first-order motor lag tau [s] and the zero-order
    hold's half-tick delay, evaluated on a log grid up to the Nyquist frequency, batched over the gains.
    Where |L| crosses 1 more than once, the highest crossing is the crossover.

    Not :func:`fbl.analysis.frequency_margins.margins`: that is the margin of the sampled loop linearised at the
    relative equilibrium, position loop and rotor states included, one setup at a time; this is the closed-form
    single-axis model of the reference-tuning rule, thousands of cells in one array operation.  They differ (400
    / 40 / K_i = 4000 at hover: paper-x 73.4 against 71.2 deg, the X500 on its rotor plant 31.7 against 26.3 deg),
    so the rule keeps this one; the atlas's tunings would change with the other.

    Parameters
    ----------
    kp, ki, kd : ndarray, shape (M,)
        Gains [1/s^2], [1/s^3], [1/s].
    tau : float
        Motor time constant [s] (0: ideal).
    h : float
        Control period [s].
    n : int, default 4000
        Frequencies.

    Returns
    -------
    pm_deg, wc : ndarray, shape (M,)
        NaN where |L| never crosses 1 below the Nyquist frequency.
    """
    w = np.geomspace(1e-2, np.pi / h * (1 - 1e-9), n)
    s = 1j * w[None, :]
    kp, ki, kd = (np.asarray(x, dtype=float)[:, None] for x in (kp, ki, kd))
    L = (kd * s ** 2 + kp * s + ki) / (s ** 3 * (1 + tau * s)) * np.exp(-s * h / 2)
    mag = np.abs(L)
    phase = np.unwrap(np.angle(L), axis=1)
    above = mag >= 1.0
    cross = above[:, :-1] & ~above[:, 1:]
    last = np.where(cross.any(axis=1), cross.shape[1] - 1 - np.argmax(cross[:, ::-1], axis=1), -1)
    rows = np.arange(L.shape[0])
    j = np.maximum(last, 0)
    # interpolate log|L| linearly in log w between the two samples
    l0, l1 = np.log(mag[rows, j]), np.log(mag[rows, j + 1])
    f = np.where(l0 != l1, l0 / (l0 - l1), 0.0)
    lw = np.log(w[j]) + f * (np.log(w[j + 1]) - np.log(w[j]))
    ph = phase[rows, j] + f * (phase[rows, j + 1] - phase[rows, j])
    pm = np.degrees(ph) + 180.0
    pm = (pm + 180.0) % 360.0 - 180.0
    ok = last >= 0
    return np.where(ok, pm, np.nan), np.where(ok, np.exp(lw), np.nan)


def modal_angle_deg(tilt_deg: float, sequence: str) -> float:
    """The largest turn [deg] E-L's error gives a mode of the commanded eta_ddot at the helix's bank ``tilt_deg``.

    The largest |arg| of the eigenvalues of G (:func:`fbl.analysis.theory.el_modal_gains`): the tilt itself for ZYX
    (G rotates the pitch-yaw plane by it), 0 for ZXY (G only scales one mode by cos tilt).

    Parameters
    ----------
    tilt_deg : float
        Helix tilt [deg].
    sequence : str
        A Tait-Bryan sequence whose first rotation is about z.
    """
    if sequence == kin.DEFAULT_SEQUENCE:
        return float(tilt_deg)  # ZYX: e^{+-i tilt} exactly (tests/analysis/test_sequences.py checks the eigenvalues)
    return float(np.degrees(np.max(np.abs(np.angle(theory.el_modal_gains(np.radians(tilt_deg), sequence))))))


def rotation_rule(a: Atlas) -> np.ndarray:
    """(T,) fraction of the cells where c-E-L has a boundary in which "E-L has no stable K_i" coincides with "the PD
    loop's phase margin is below the modal angle of E-L's error".

    E-L's model error at the helix attitude multiplies each mode of the commanded eta_ddot by an eigenvalue of G
    (:func:`fbl.analysis.theory.el_modal_gains`).  For ZYX they are ``{1, e^{+-i tilt}}``: a modal loop is
    ``e^{i tilt} L``, which no K_i > 0 stabilises where the phase margin of L as K_i -> 0 (the PD loop,
    :func:`phase_margin` with the motor lag and the hold) is below the tilt.  For ZXY they are real,
    ``{1, 1, cos tilt}``: the modal angle is 0, and the rule predicts that E-L always keeps a stable K_i range
    (with a boundary lowered about cos tilt times, :func:`fbl.analysis.theory.modal_axis_boundary`).  How often the
    whole linearised loop agrees with that single-axis rule says how much of E-L's loss the modal structure explains.
    NaN on a periodic path (the rule needs the helix's constant attitude).

    Parameters
    ----------
    a : Atlas
        The atlas.
    """
    out = np.full(a.tilts_deg.size, np.nan)
    if not a.is_helix:  # the rule is the helix's: one modal rotation at a constant attitude
        return out
    KP, KD = np.meshgrid(a.kp, a.kd, indexing="ij")
    pm, _ = phase_margin(KP.ravel(), 1e-6 * (KP * KD).ravel(), KD.ravel(), float(a.vehicle.motor_time_constant),
                         1.0 / a.settings.rate)
    pm = pm.reshape(KP.shape)
    for t, tilt in enumerate(a.tilts_deg):
        has = a.status[t, ..., 1] == STATUS_OK
        el_none = a.status[t, ..., 0] == STATUS_NO_STABLE
        if has.any():
            out[t] = float(np.mean((el_none == (pm < modal_angle_deg(tilt, a.settings.sequence)))[has]))
    return out


def coupled_rule(a: Atlas) -> np.ndarray:
    """(T,) fraction of the cells where c-E-L has a boundary in which "E-L has no stable K_i" coincides with "the
    coupled PD loop of the three attitude axes is unstable" (:func:`fbl.analysis.coupled_axes.el_has_no_stable_ki`).

    The rule for unequal loops (the atlas's yaw ratio r): at r = 1 it is :func:`rotation_rule`'s modal rule on the
    sampled loop (exact hold and motor lag instead of a half-tick delay); at r != 1 the (pitch, yaw) loops no
    longer decompose into modes and the coupling by G decides (:mod:`fbl.analysis.coupled_axes`).  NaN on a
    periodic path (G is the helix's, at a constant attitude).

    Parameters
    ----------
    a : Atlas
        The atlas.
    """
    out = np.full(a.tilts_deg.size, np.nan)
    if not a.is_helix:  # the rule is the helix's: one gain matrix G at a constant attitude
        return out
    s = a.settings
    v = s.controller_vehicle if s.controller_vehicle is not None else s.vehicle
    KP, KD = np.meshgrid(a.kp, a.kd, indexing="ij")
    for t, tilt in enumerate(a.tilts_deg):
        G = coupled_axes.helix_gain_matrix(np.radians(tilt), v.inertia, s.sequence)
        pred = coupled_axes.el_has_no_stable_ki(KP.ravel(), KD.ravel(), s.rate, G, float(s.vehicle.motor_time_constant),
                                                s.yaw_ratio).reshape(KP.shape)
        has = a.status[t, ..., 1] == STATUS_OK
        el_none = a.status[t, ..., 0] == STATUS_NO_STABLE
        if has.any():
            out[t] = float(np.mean((el_none == pred)[has]))
    return out


def published_penalties(a: Atlas) -> list[dict]:
    """E-L's penalty at the vehicle's published tunings (:data:`PUBLISHED_TUNINGS`) at every tilt of the atlas,
    computed at their own gains (in range or not), on the atlas's plant.

    Parameters
    ----------
    a : Atlas
        The atlas.

    Returns
    -------
    list of dict
        ``label``, ``kp``, ``kd``, ``source``, ``in_range`` and per tilt ``penalty``, ``ki_el``, ``ki_cel``,
        ``status_el``, ``status_cel``.
    """
    rows = []
    for label, kp, kd, source in PUBLISHED_TUNINGS.get(a.vehicle.name, []):
        sub = atlas(a.vehicle, a.tilts_deg, np.array([kp]), np.array([kd]), a.settings.plant, a.radius, a.climb,
                    a.kp_pos, a.kd_pos, a.settings.rate, a.settings.plant_step, a.settings.integrator,
                    a.settings.sequence, a.settings.allocation, yaw_ratio=a.settings.yaw_ratio,
                    trajectory=a.trajectory)
        per = []
        for t in range(a.tilts_deg.size):
            p = float(sub.penalty[t, 0, 0])
            per.append({"tilt_deg": float(a.tilts_deg[t]), "penalty": p if np.isfinite(p) else None,
                        "ki_el": float(sub.ki[t, 0, 0, 0]), "ki_cel": float(sub.ki[t, 0, 0, 1]),
                        "status_el": str(sub.status[t, 0, 0, 0]), "status_cel": str(sub.status[t, 0, 0, 1])})
        in_range = bool(a.kp[0] <= kp <= a.kp[-1] and a.kd[0] <= kd <= a.kd[-1])
        rows.append({"label": label, "kp": kp, "kd": kd, "source": source, "in_range": in_range, "tilts": per})
    return rows
