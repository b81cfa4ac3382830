"""Stability margins of the attitude loop broken at the body-torque input, predicted by linear theory.

**Predicted (linear theory, python-control).**  The sampled closed loop of
:func:`fbl.analysis.theory.closed_loop_linearization` (controller + N-E plant, one
control tick linearised by central differences at the relative equilibrium of
hover or the yaw-tangent helix, in reference-turning coordinates) is given an
input and an output: a torque d [N m] added to the commanded body torque
before allocation (the plant receives ``M_cmd + d``) and the commanded torque
``M_cmd`` itself (the compensation's output, eq. 12 or 32).  Linearised,
``y+ = A y + B d``, ``M_cmd = C y`` (no feed-through: the torque of tick k
depends on the state measured at tick k), so the loop opened at the torque
input is ``y+ = (A - B C) y + B u``, ``M_cmd = C y``; with the negative-feedback
convention of :func:`control.stability_margins` the loop transfer is
``L(z) = -C (zI - A + B C)^-1 B`` (3 x 3, discrete, dt = h).

* Loop at a time (:func:`loop_margins`): channel i (roll, pitch, yaw = M_x,
  M_y, M_z) broken, the other two closed: lower and upper gain margins (the
  factors below and above 1 the channel's loop gain can take; None where there
  is none), phase margin [deg] at its gain crossover [rad/s], and the delay
  margin [s] = PM / omega_c: the extra pure delay the channel tolerates on top
  of what the sampled loop already contains (the zero-order hold's h/2 is in
  L(z), so it is accounted for).  The gain margins are checked against the
  closed-loop poles (spectral radius of ``A - (1 - k) B_i C_i``).
* MIMO (:func:`disk_margin`): the symmetric (balanced, skew 0) disk margin
  alpha = 1 / max_omega mu(S - I/2), S = (I + L)^-1, for simultaneous
  independent complex perturbations of the three channels; it guarantees the
  gain interval [(1 - alpha/2)/(1 + alpha/2), (1 + alpha/2)/(1 - alpha/2)] and
  the phase +-2 atan(alpha/2).  mu of a 3 x 3 matrix with three scalar complex
  blocks equals its D-scaled upper bound (at most three blocks, Doyle 1982), so
  it is computed exactly by minimising sigma_max(D M D^-1) over positive
  diagonal D.  (``control.disk_margins`` needs slycot for MIMO; the SISO case is
  cross-checked against it in the tests.)

The perturbation wrappers are in :mod:`fbl.analysis.composition`, the simulated margins in
:mod:`fbl.analysis.simulated_margins`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import control as ct
import numpy as np

from fbl.analysis.bisection import bisect, scan
from fbl.analysis.composition import CHANNELS, channel_index, compensation_name
from fbl.analysis.linear_engine import (
    LINEAR_PLANTS,
    Group,
    LoopSettings,
    TabulatedTrajectory,
    default_linear_plant,
    single_gain_set,
    torque_jacobians,
)
from fbl.control.compensation import Compensation
from fbl.control.controller import Gains
from fbl.dynamics import kinematics as kin
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import FblError, check_choice
from trajectories.reference import Trajectory

__all__ = [
    "NoEquilibrium",
    "TorqueLoop",
    "torque_loop",
    "loop_margins",
    "disk_margin",
    "Margins",
    "margins",
]


# ----------------------------------------------------------------------------- the loop broken at the torque input
@dataclass
class TorqueLoop:
    """The sampled closed loop linearised with a torque input d and the commanded torque as output.

    ``y+ = A y + B d``, ``M_cmd = C y`` (state as in :class:`fbl.analysis.theory.ClosedLoopLinearization`:
    [dp, dv (heading frame), eta0, eta1, eta2 - psi_ref, eta_dot, xi, w_prev]).

    Parameters
    ----------
    A : ndarray, shape (N, N)
        State Jacobian of one tick.
    B : ndarray, shape (N, 3)
        Jacobian in the torque input d [N m].
    C : ndarray, shape (3, N)
        Jacobian of the commanded torque M_cmd [N m].
    h : float
        The tick [s].
    y_eq : ndarray, shape (N,)
        The relative equilibrium.
    M_eq : ndarray, shape (3,)
        The commanded torque [N m] there.
    residual : float
        max |F(y_eq) - y_eq| of the tick map at the equilibrium.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    h: float
    y_eq: np.ndarray
    M_eq: np.ndarray
    residual: float

    @property
    def closed_loop_spectral_radius(self) -> float:
        """max |eig(A)|: the loop is stable iff < 1."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A))))

    def loop(self, channel: str | int | None = None) -> ct.StateSpace:
        """L(z) in the negative-feedback convention (the closed loop is ``feedback(L)`` at unit gain).

        Parameters
        ----------
        channel : {"roll", "pitch", "yaw"}, int or None
            None: the 3 x 3 loop broken at all three torque channels; a channel:
            that channel broken, the other two closed (loop at a time, SISO).

        Returns
        -------
        control.StateSpace
            Discrete, dt = h.
        """
        if channel is None:
            return ct.ss(self.A - self.B @ self.C, self.B, -self.C, np.zeros((3, 3)), self.h)
        i = channel_index(channel)
        Ai = self.A - np.outer(self.B[:, i], self.C[i])
        return ct.ss(Ai, self.B[:, i:i + 1], -self.C[i:i + 1], np.zeros((1, 1)), self.h)

    def spectral_radius_with_gain(self, channel: str | int | None, k: float) -> float:
        """Spectral radius of the closed loop with the loop gain of ``channel`` multiplied by k.

        Parameters
        ----------
        channel : {"roll", "pitch", "yaw"}, int or None
            The torque channel (index 0, 1, 2); None: all three.
        k : float
            The gain factor (1: the nominal loop).

        Returns
        -------
        float
        """
        if channel is None:
            return float(np.max(np.abs(np.linalg.eigvals(self.A - (1.0 - k) * self.B @ self.C))))
        i = channel_index(channel)
        return float(np.max(np.abs(np.linalg.eigvals(self.A - (1.0 - k) * np.outer(self.B[:, i], self.C[i])))))

    def spectral_radius_with_delay(self, channel: str | int | None, ticks: int) -> float:
        """Spectral radius of the closed loop with ``ticks`` whole ticks of delay on ``channel``.

        Parameters
        ----------
        channel : {"roll", "pitch", "yaw"}, int or None
            The torque channel (index 0, 1, 2); None: all three.
        ticks : int
            Extra delay in control ticks, >= 0.

        Returns
        -------
        float
        """
        n = self.A.shape[0]
        chans = range(3) if channel is None else [channel_index(channel)]
        Ao = self.A - self.B @ self.C
        if ticks == 0:
            return self.closed_loop_spectral_radius
        # augmented state [y, z_1 .. z_ticks] per delayed channel: u_i = z_ticks, z_1+ = M_i, z_j+ = z_{j-1}
        m = len(chans) * ticks
        Abig = np.zeros((n + m, n + m))
        Abig[:n, :n] = Ao
        for c in range(3):
            if c not in chans:
                Abig[:n, :n] += np.outer(self.B[:, c], self.C[c])
        for j, c in enumerate(chans):
            base = n + j * ticks
            Abig[:n, base + ticks - 1] += self.B[:, c]
            Abig[base, :n] = self.C[c]
            for s in range(1, ticks):
                Abig[base + s, base + s - 1] = 1.0
        return float(np.max(np.abs(np.linalg.eigvals(Abig))))


class NoEquilibrium(FblError):
    """The tick map has no relative equilibrium to linearise about (Newton's residual stayed above tolerance): a
    result of the loop (a steep tilt, a saturated allocation), not a mistake in the input."""


def torque_loop(vehicle: Vehicle, compensation: str | Compensation, gains: Gains, trajectory: Trajectory,
                rate: float = 1000.0, plant_step: float = 1e-3, integrator: str = "rk4",
                sequence: str = kin.DEFAULT_SEQUENCE, eps_torque: float = 1e-6,
                controller_vehicle: Vehicle | None = None, newton_steps: int = 10, *,
                plant: str = "analytic", allocation: str = "auto") -> TorqueLoop:
    """Linearise the sampled closed loop with a torque input and output at its relative equilibrium.

    One cell of the batched engine (:func:`fbl.analysis.linear_engine.torque_jacobians`) on ``plant``: the paper's
    N-E plant, or the vehicle's rotor states (motor lag, rotor momentum, reaction torque), whose coordinates add the
    actual rotor speeds.  The fixed point is Newton's on the tick; the Jacobians are central differences of the same
    tick flown through a :class:`TorqueModifier` (the controller's Python compensation path, the same formulas).
    ``eps_torque`` [N m] is the difference step in d (the state steps are the engine's).  ``controller_vehicle``:
    the vehicle the controller believes in (mass, inertia ...) when it is not ``vehicle``, the plant's.  Yaw-scaled
    gains (:meth:`fbl.control.controller.Gains.with_yaw_ratio`) fly the engine's yaw ratio
    (:func:`fbl.analysis.linear_engine.single_gain_set`).

    Parameters
    ----------
    vehicle, gains, trajectory, rate, plant_step, integrator, sequence
        The loop and its equilibrium, as :func:`fbl.analysis.theory.closed_loop_linearization` takes them.
    compensation : str or callable
        ``"el"``, ``"cel"``, ``"inertia"`` or a compensation callable.
    eps_torque : float, default 1e-6
        Central-difference step in d [N m].
    controller_vehicle : Vehicle, optional
        The controller's model when it is not ``vehicle``.
    newton_steps : int, default 10
        Newton iterations for that model's fixed point.
    plant : {"analytic", "analytic-rotors"}, default "analytic"
        The plant linearised (:data:`fbl.analysis.linear_engine.LINEAR_PLANTS`).
    allocation : str, default "auto"
        The controller's allocation on ``analytic-rotors`` (``auto``: resolved for the plant as in a flight).

    Returns
    -------
    TorqueLoop
    """

    check_choice("plant", plant, LINEAR_PLANTS)
    return _engine_torque_loop(vehicle, compensation, gains, trajectory, rate, plant_step, integrator, sequence,
                               eps_torque, controller_vehicle, newton_steps, plant, allocation)


def _engine_torque_loop(vehicle: Vehicle, compensation: str | Compensation, gains: Gains, trajectory: Trajectory,
                        rate: float, plant_step: float, integrator: str, sequence: str, eps_torque: float,
                        controller_vehicle: Vehicle | None, newton_steps: int, plant: str,
                        allocation: str) -> TorqueLoop:
    """:func:`torque_loop`: one cell of the batched engine (:func:`linear_engine.torque_jacobians`)."""
    kp, ki, kd, kp_pos, kd_pos, r = single_gain_set(gains)
    settings = LoopSettings.of(vehicle, plant_name=plant, rate=rate, plant_step=plant_step, integrator=integrator,
                               sequence=sequence, allocation=allocation, controller_vehicle=controller_vehicle,
                               yaw_ratio=r)
    group = Group(cast(TabulatedTrajectory, trajectory), compensation, np.array([kp]), np.array([kd]), kp_pos, kd_pos)
    tj = torque_jacobians(settings, group, ki, eps_torque, newton_steps)
    if not tj.residual < 1e-8:
        raise NoEquilibrium(f"{compensation_name(compensation)}: no equilibrium of the tick map on the {plant} plant "
                       f"through the Python compensation path (relative residual {tj.residual:.3g}); the "
                       "linearisation would be wrong")
    return TorqueLoop(tj.A, tj.B, tj.C, tj.h, tj.y_eq, tj.M_eq, tj.residual)


def _frequency_grid(h: float, n: int = 3000) -> np.ndarray:
    """Log-spaced frequencies [rad/s] from 1e-2 rad/s to just below the Nyquist frequency pi / h."""
    return np.geomspace(1e-2, np.pi / h * (1 - 1e-9), n)


def _siso_response(L: ct.StateSpace, w: np.ndarray) -> np.ndarray:
    """L(e^{j w h}) for a discrete SISO state-space L, by python-control (one linear solve per frequency)."""
    return np.asarray(L(np.exp(1j * np.atleast_1d(w) * L.dt))).reshape(-1)


def _crossings(f: Callable[[np.ndarray], np.ndarray], w: np.ndarray, values: np.ndarray) -> list[float]:
    """Frequencies where the real function ``f`` changes sign on the grid ``w``, refined by Brent's method."""
    from scipy.optimize import brentq

    def g(lw: float) -> float:
        return float(f(np.array([np.exp(lw)]))[0])

    out = []
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        a, b = np.log(w[i]), np.log(w[i + 1])
        if np.sign(g(a)) * np.sign(g(b)) < 0:
            out.append(float(np.exp(brentq(g, a, b, xtol=1e-12, rtol=1e-12))))
        else:  # re-evaluated, the ends no longer differ in sign (rounding at absurd gains): the grid's crossing
            out.append(float(w[i] if abs(values[i]) <= abs(values[i + 1]) else w[i + 1]))
    return out


def _gain_margins(loop: TorqueLoop, channel: str | int | None, candidates: list[float],
                  k_min: float = 1e-4, k_max: float = 1e4, rtol: float = 1e-9) -> tuple[float | None, float | None]:
    """(lower, upper): the ends of the interval of loop-gain factors k around 1 over which the closed loop
    is stable (spectral radius of the closed loop's poles < 1), None where it stays stable down to
    ``k_min`` or up to ``k_max``.

    ``candidates`` are the phase-crossover gains 1/|L| (where the Nyquist plot crosses the negative real
    axis): the nearest below and above 1 are confirmed by the poles just inside and outside them; if a
    candidate is not confirmed (stable just inside it and at 10 gains between it and 1, unstable just
    outside), the interval is found from the poles alone (log grid, then bisection).
    """
    def stable(k: float) -> bool:
        return loop.spectral_radius_with_gain(channel, k) < 1.0

    if not stable(1.0):
        return None, None
    out: list[float | None] = []
    for end in (k_min, k_max):
        side = [c for c in candidates if (c < 1.0 if end < 1 else c > 1.0) and k_min <= c <= k_max]
        if side:
            c = max(side) if end < 1 else min(side)
            inside, outside = (c * (1 + 1e-6), c * (1 - 1e-6)) if end < 1 else (c * (1 - 1e-6), c * (1 + 1e-6))
            between = np.geomspace(1.0, inside, 12)[1:-1]
            if stable(inside) and not stable(outside) and all(stable(k) for k in between):
                out.append(float(c))
                continue
        elif stable(end):
            out.append(None)
            continue
        found = scan(stable, np.geomspace(1.0, end, int(50 * abs(np.log10(end))) + 1)[1:], 1.0)
        if found is None:
            out.append(None)
            continue
        a, b = found  # stable, unstable
        out.append(bisect(stable, a, b, rtol, geometric=True, name="k").value)
    return out[0], out[1]


def loop_margins(loop: TorqueLoop, channel: str | int) -> dict:
    """Loop-at-a-time margins of one torque channel (the other two closed).

    From the frequency response L(e^{j omega h}) (python-control) on a log grid up to the Nyquist
    frequency, crossings refined by Brent's method:

    * ``phase_margin_deg`` and ``crossover_rad_s``: the smallest phase margin over the gain
      crossovers |L| = 1, and where it is;
    * ``delay_margin_s`` = min over gain crossovers of PM / omega_c [s]: the extra pure delay tolerated
      beyond the zero-order hold and the tick already inside L(z); ``delay_margin_ticks`` the same in ticks;
    * ``gain_margin_lower`` / ``gain_margin_upper``: the factors below / above 1 on the channel's loop
      gain at which the closed loop loses stability (phase-crossover gains confirmed by the
      closed-loop poles; None where there is none);
    * ``disk_margin``: the SISO symmetric disk margin alpha (:func:`disk_margin`); ``stable`` at unit gain.

    Where the closed loop is unstable at unit gain there is no margin: the gain and delay margins are
    None (the phase at the gain crossover is still reported, as information only).

    Parameters
    ----------
    loop : TorqueLoop
        The linearised loop (:func:`torque_loop`).
    channel : {"roll", "pitch", "yaw"} or int
        The channel broken.

    Returns
    -------
    dict
    """
    L = loop.loop(channel)
    w = _frequency_grid(loop.h)
    Lw = _siso_response(L, w)
    gc = _crossings(lambda x: np.log(np.abs(_siso_response(L, x))), w, np.log(np.abs(Lw)))
    pc = _crossings(lambda x: _siso_response(L, x).imag, w, Lw.imag)
    pc = [x for x in pc if _siso_response(L, np.array([x]))[0].real < 0]
    pc_gain = [float(1.0 / abs(_siso_response(L, np.array([x]))[0])) for x in pc]
    if abs(Lw[-1].imag) < 1e-9 * max(abs(Lw[-1]), 1e-300) and Lw[-1].real < 0:  # crossing at Nyquist (z = -1)
        pc.append(float(np.pi / loop.h))
        pc_gain.append(float(1.0 / abs(Lw[-1])))
    lower, upper = _gain_margins(loop, channel, pc_gain)
    phase_margin: float | None
    crossover: float | None
    delay: float | None
    if gc:
        pms = np.array([180.0 + np.degrees(np.angle(_siso_response(L, np.array([x]))[0])) for x in gc])
        pms = (pms + 180.0) % 360.0 - 180.0
        j = int(np.argmin(pms))
        phase_margin, crossover = float(pms[j]), float(gc[j])
        delay = float(np.min(np.where(pms > 0, np.radians(pms) / np.array(gc), 0.0)))
    else:
        phase_margin = crossover = delay = None
    stable = loop.spectral_radius_with_gain(channel, 1.0) < 1.0
    if not stable:  # an unstable loop has no margins; its phase at the crossover is kept for information
        delay = None
    alpha = disk_margin(L)["alpha"]
    return {"gain_margin_lower": lower, "gain_margin_upper": upper, "phase_margin_deg": phase_margin,
            "crossover_rad_s": crossover, "delay_margin_s": delay,
            "delay_margin_ticks": None if delay is None else delay / loop.h,
            "gain_crossovers_rad_s": gc, "phase_crossovers_rad_s": pc, "phase_crossover_gains": pc_gain,
            "disk_margin": alpha, "stable": stable}


def _mu_diag(M: np.ndarray, d0: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """mu of M (n x n) for n scalar complex blocks: min over positive diagonal D of sigma_max(D M D^-1).

    Exact for n <= 3 (the D-scaled bound equals mu for at most three blocks); log sigma_max(D M D^-1)
    is convex in log D, minimised by Nelder-Mead over log d_2 .. log d_n (d_1 = 1).
    """
    from scipy.optimize import minimize

    n = M.shape[0]
    if n == 1:
        return float(abs(M[0, 0])), np.zeros(0)

    def f(x: np.ndarray) -> float:
        d = np.exp(np.concatenate([[0.0], x]))
        return float(np.linalg.norm(d[:, None] * M / d[None, :], 2))

    x0 = np.zeros(n - 1) if d0 is None else d0
    res = minimize(f, x0, method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-12, "maxiter": 2000})
    best = min(res.fun, f(np.zeros(n - 1)))
    return float(best), res.x


def disk_margin(L: ct.StateSpace, omega: np.ndarray | None = None) -> dict:
    """The symmetric (skew 0) disk margin of a discrete SISO or square MIMO loop L (negative feedback).

    alpha = 1 / max_omega mu(S(e^{j omega h}) - I/2), S = (I + L)^-1, with one complex scalar
    block per channel (independent simultaneous perturbations of all channels; SISO: the
    magnitude).  Returns ``alpha``, ``gain`` [lower, upper] factors and ``phase_deg`` it guarantees,
    and ``omega_rad_s`` where the worst case is.  ``omega`` defaults to 400 log-spaced
    frequencies from 1e-2 rad/s to the Nyquist frequency pi / h; the worst one is refined twice on
    a 21-point grid between its neighbours.

    Parameters
    ----------
    L : control.StateSpace
        Discrete loop transfer (negative feedback), SISO or square MIMO.
    omega : ndarray, optional
        Frequencies [rad/s] to search.

    Returns
    -------
    dict
    """
    h = float(L.dt)
    if omega is None:
        omega = np.geomspace(1e-2, np.pi / h * (1 - 1e-6), 400)
    n = L.ninputs
    S = ct.feedback(ct.ss([], [], [], np.eye(n), h), L)

    def peak(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        resp = S(np.exp(1j * w * h))
        resp = np.asarray(resp).reshape(n, n, -1) if n > 1 else np.asarray(resp).reshape(1, 1, -1)
        mu = np.empty(w.size)
        d = None
        for i in range(w.size):
            mu[i], d = _mu_diag(resp[:, :, i] - 0.5 * np.eye(n), d)
        return mu, w

    mu_max, w_max = -np.inf, np.nan
    w = np.asarray(omega, dtype=float)
    for _ in range(3):  # the grid, then twice a finer grid between the neighbours of the worst frequency
        mu, w = peak(w)
        i = int(np.argmax(mu))
        if mu[i] > mu_max:
            mu_max, w_max = float(mu[i]), float(w[i])
        w = np.linspace(w[max(i - 1, 0)], w[min(i + 1, w.size - 1)], 21)
    alpha = 1.0 / mu_max
    if alpha >= 2.0:  # the disk covers every gain in [0, inf)
        gain = [0.0, None]
    else:
        gain = [float((1 - alpha / 2) / (1 + alpha / 2)), float((1 + alpha / 2) / (1 - alpha / 2))]
    return {"alpha": float(alpha), "gain": gain,
            "phase_deg": float(np.degrees(2 * np.arctan(alpha / 2))), "omega_rad_s": float(w_max)}


@dataclass
class Margins:
    """Margins of one compensation at one operating point (see :func:`margins`).

    Parameters
    ----------
    comp : str
        The compensation's name.
    kp, ki, kd : float
        The attitude gains [1/s^2, 1/s^3, 1/s].
    trajectory : str
        The operating point's name (``hover``, ``helix``).
    rate : float
        Control rate [Hz].
    loops : dict
        Per channel, :func:`loop_margins`.
    disk : dict
        The MIMO disk margin (:func:`disk_margin`).
    loop : TorqueLoop
        The linearised loop.
    plant : str, default "analytic"
        The plant linearised (:data:`fbl.analysis.linear_engine.LINEAR_PLANTS`).
    """

    comp: str
    kp: float
    ki: float
    kd: float
    trajectory: str
    rate: float
    loops: dict[str, dict]
    disk: dict
    loop: TorqueLoop = field(repr=False)
    plant: str = "analytic"

    def as_dict(self) -> dict:
        """The margins as plain data (the JSON of ``fbl margins``)."""
        return {"comp": self.comp, "ki": self.ki, "kp": self.kp, "kd": self.kd, "trajectory": self.trajectory,
                "plant": self.plant, "rate_hz": self.rate, "loops": self.loops, "disk_margin": self.disk,
                "stable": self.loop.closed_loop_spectral_radius < 1.0,
                "closed_loop_spectral_radius": self.loop.closed_loop_spectral_radius,
                "equilibrium_torque_N_m": self.loop.M_eq}


def _trajectory_name(trajectory: Trajectory) -> str:
    return type(trajectory).__name__.lower()


def margins(vehicle: Vehicle, compensation: str | Compensation, gains: Gains, trajectory: Trajectory,
            rate: float = 1000.0, plant_step: float = 1e-3, integrator: str = "rk4",
            sequence: str = kin.DEFAULT_SEQUENCE, *, plant: str | None = None, allocation: str = "auto") -> Margins:
    """Loop-at-a-time margins of roll, pitch and yaw torque and the MIMO disk margin, from linear theory.

    ``trajectory`` is a relative equilibrium (``Hover`` or a yaw-tangent ``Helix``); ``gains`` one set.
    The loop is :func:`torque_loop` on ``plant``; per channel :func:`loop_margins`, across channels
    :func:`disk_margin`.

    Parameters
    ----------
    vehicle, compensation, gains, trajectory, rate, plant_step, integrator, sequence
        The loop, as :func:`torque_loop` takes it.
    plant : {"analytic", "analytic-rotors"} or None, default None
        The plant linearised; None: the vehicle's own rotor physics
        (:func:`fbl.analysis.linear_engine.default_linear_plant`: ``analytic-rotors`` where the vehicle has a
        motor lag or rotor inertia).
    allocation : str, default "auto"
        The controller's allocation (``auto``: resolved for the plant as in a flight).

    Returns
    -------
    Margins
    """
    plant = default_linear_plant(vehicle) if plant is None else plant
    loop = torque_loop(vehicle, compensation, gains, trajectory, rate, plant_step, integrator, sequence,
                       plant=plant, allocation=allocation)
    loops = {c: loop_margins(loop, c) for c in CHANNELS}
    disk = disk_margin(loop.loop(None))
    g = gains.full(1)
    return Margins(compensation_name(compensation), float(g[0][0, 0]), float(g[1][0, 0]), float(g[2][0, 0]),
                   _trajectory_name(trajectory), float(rate), loops, disk, loop, plant)
