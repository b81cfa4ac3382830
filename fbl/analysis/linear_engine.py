"""The batched linear-theory engine: many closed loops linearised at once, K_i boundaries without re-linearising.

:func:`fbl.analysis.theory.closed_loop_linearization` linearises one control tick of controller + plant at a
relative equilibrium (hover, or a yaw-tangent helix) by Newton's method and central differences, and
:func:`fbl.analysis.theory.linear_boundary` bisects on K_i, linearising again at every K_i.  This module does
the same for a whole batch of *cells* (gain sets, compensations, equilibria) in a few batched ticks, using
two facts of the loop:

1. **The equilibrium does not depend on the attitude gains.**  At a relative equilibrium the integral state
   is constant, so the attitude error ``e_k = (xi_k - xi_{k-1}) / h`` is 0 and its rate too; the desired
   eta_ddot is then ``v = eta_ddot_d + K_i xi`` (:mod:`fbl.control.controller`), and what the plant needs of
   it does not involve K_p, K_d or K_i.  So the state, rotor speeds and ``K_i xi`` are the same for every
   attitude gain set of one (trajectory, compensation, position gains): Newton's method runs once per such
   *group* (on one representative cell) and every other cell takes ``xi = (K_i xi)_rep / K_i``.  Each cell's
   residual ``max |F(y) - y|`` is checked, and a cell that misses the tolerance gets its own Newton steps.
2. **K_i enters the tick's Jacobian affinely.**  ``v`` is the only place K_i acts, through ``K_i xi_k`` with
   ``xi_k = xi_{k-1} + h e_k(y)`` independent of K_i, and ``v`` itself is the same at every K_i's
   equilibrium.  Hence ``dF/dy (K_i) = A_0 + K_i S`` exactly, and two Jacobians (at ``K_a`` and ``K_b``)
   give ``S = (A(K_b) - A(K_a)) / (K_b - K_a)``.  The boundary is then a search on the spectral radius of
   ``A_0 + K_i S`` over K_i for all cells at once (batched eigenvalues), with no further tick evaluations.

The tick map (:class:`BatchTick`; coordinates: position and velocity errors in the heading frame, eta with
eta_2 - psi_ref, eta_dot, xi, the controller's previous rotor speeds) is the package's one linearisation of the
sampled loop: :func:`fbl.analysis.theory.closed_loop_linearization`, the torque loops of
:mod:`fbl.analysis.frequency_margins` and the Floquet theory of :mod:`fbl.analysis.floquet` are built on it.  It
covers the paper's N-E plant (``analytic``) and the plant with rotor dynamics (``analytic-rotors``,
:class:`plants.rotors.RotorPlant`), whose actual rotor speeds are n more coordinates.  The controller's
allocation is resolved for the plant as in a flight (:meth:`fbl.control.controller.Controller.match_plant`:
the reaction allocation on a plant with rotor momentum), and the motor lag is that of the vehicle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from fbl.analysis.bisection import NO_STABLE_VALUE, NO_UNSTABLE_VALUE, OK, check_rtol, solve_signed
from fbl.control.compensation import Compensation
from fbl.control.controller import Controller, Gains, check_yaw_ratio, yaw_scaled
from fbl.dynamics import kinematics as kin
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError, check_choice
from fbl.kernels.handover import ActuatorConstants, KernelGains, PlantModel, RotorConfig, TickConfig
from fbl.kernels.layout import Q_ETA, Q_ETA_DOT, Q_P, Q_P_DOT, REF_P, REF_PSI, REF_PSI_DDOT, REF_PSI_DOT, REF_V
from fbl.kernels.tick_map import FD_EPS
from fbl.sim.closed_loop import initial_state
from fbl.sim.setup import FlightSetup
from plants import make_plant
from trajectories.reference import Reference, Trajectory, trajectory_name
from trajectories.shapes import Hover

__all__ = ["BatchTick", "fd_steps", "stencil_points", "stencil_jacobians", "relative_residual", "flatness_guess",
           "NEWTON_TOL", "LAG_BASE", "STATUS_OF_CODE", "single_gain_set", "LINEAR_PLANTS", "LoopSettings",
           "check_relative_equilibrium", "is_relative_equilibrium", "TabulatedTrajectory", "Group",
           "CellLinearization", "linearize_groups", "BoundarySearch", "ki_boundaries", "STATUS_OK", "STATUS_NO_STABLE",
           "STATUS_NO_UPPER", "STATUSES", "default_linear_plant", "TorqueJacobians", "torque_jacobians"]

#: Plants the engine linearises: the paper's N-E plant and the same airframe with rotor dynamics.
LINEAR_PLANTS = ("analytic", "analytic-rotors")



def single_gain_set(gains: Gains) -> tuple[float, float, float, float, float, float]:
    """``(kp, ki, kd, kp_pos, kd_pos, yaw_ratio)`` of one gain set for the engine's cells.

    The engine's cells fly roll and pitch on one PID and yaw on the same one or on its yaw-scaled form
    (:func:`fbl.control.controller.yaw_scaled`: r^2 K_p, r K_d, r^3 K_i); the position gains are one per loop.
    ``yaw_ratio`` is exactly 1 where every axis has the same gains.

    Parameters
    ----------
    gains : Gains
        One set (B = 1), scalars or per-axis arrays.

    Raises
    ------
    ParameterError
        For a batch, unequal roll and pitch gains, or yaw gains that are not a yaw scaling of them.
    """
    if gains.batch_size != 1:
        raise ParameterError("gains", gains.batch_size, "a single gain set for the linearisation")
    kp, ki, kd, kpp, kdp = (np.asarray(x, dtype=float)[0] for x in gains.full(1))
    same = all(x[0] == x[1] for x in (kp, ki, kd)) and np.ptp(kpp) == 0 and np.ptp(kdp) == 0
    r = 1.0
    if same and not (kp[2] == kp[0] and ki[2] == ki[0] and kd[2] == kd[0]):
        r = float(kd[2] / kd[0]) if kd[0] > 0 else float("nan")
        want = np.array([r * r * kp[0], r ** 3 * ki[0], r * kd[0]])
        same = bool(np.isfinite(r) and r > 0 and np.allclose([kp[2], ki[2], kd[2]], want, rtol=1e-12, atol=0.0))
    if not same:
        raise ParameterError("gains", [x.tolist() for x in (kp, ki, kd, kpp, kdp)],
                             "one gain per loop, the same on roll and pitch, and on yaw the same or its yaw-scaled "
                             "form (Gains.with_yaw_ratio)")
    return float(kp[0]), float(ki[0]), float(kd[0]), float(kpp[0]), float(kdp[0]), r


def default_linear_plant(vehicle: Vehicle) -> str:
    """The plant that models ``vehicle``'s own rotor physics: ``analytic-rotors`` when it has a motor lag or rotor
    inertia (its rotors are then states: the lag, the rotor momentum and the reaction torque), else ``analytic``
    (the paper's N-E plant, which is then the same physics).  The default of every linear theory that is not told
    which plant it models (``fbl margins``, ``fbl tilt``, the atlas).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.

    Returns
    -------
    str
        One of :data:`LINEAR_PLANTS`.
    """
    rotors = vehicle.motor_time_constant > 0 or vehicle.rotor_inertia > 0
    return "analytic-rotors" if rotors else "analytic"


#: Boundary statuses (:class:`BoundarySearch`): a boundary was found; no K_i > 0 down to ``ki_floor`` K_p K_d is
#: stable; the loop stays stable up to ``ki_ceiling`` K_p K_d (no boundary found there).
STATUS_OK, STATUS_NO_STABLE, STATUS_NO_UPPER = "ok", "no stable K_i", "no upper bound"
STATUSES = (STATUS_OK, STATUS_NO_STABLE, STATUS_NO_UPPER)
#: The status of each code of :func:`fbl.analysis.bisection.solve_signed`'s brackets.
STATUS_OF_CODE = {OK: STATUS_OK, NO_STABLE_VALUE: STATUS_NO_STABLE, NO_UNSTABLE_VALUE: STATUS_NO_UPPER}

#: The allocations whose motor-lag lead needs a Newton start from their base allocation's equilibrium.
LAG_BASE = {"reaction-lag": "reaction", "static-lag": "static"}

#: Finite-difference steps, relative to max(|y|, 1) (the compiled pass's, :data:`fbl.kernels.tick_map.FD_EPS`).
_EPS = FD_EPS
#: Newton stops when the relative residual max |F(y) - y| / max(|y|, 1) is below this (the theory module's
#: absolute 1e-12, relative to the scale of each coordinate).
NEWTON_TOL = 1e-13
#: A transferred equilibrium (fact 1) is accepted below this relative residual: 1000 times the rounding of
#: one tick (~1e-16 relative per operation, ~1e-13 after the tick's few hundred operations), far below what
#: would move a central difference of step 1e-6 (error ~ residual / 1e-6 relative).
_RESIDUAL_TOL = 1e-10


@dataclass(frozen=True)
class LoopSettings:
    """What every cell shares: a :class:`~fbl.sim.setup.FlightSetup` (the vehicle, the plant and the timing of the
    sampled loop), the controller's model of the vehicle and the yaw loop's ratio.

    The setup is the one a flight of the same loop flies, so the engine and :func:`fbl.sim.setup.fly_gains` read the
    same plant, rate, integrator, sequence and allocation (``auto`` resolved as in a flight).  Its trajectory,
    duration, start, kick and detector are not read: each :class:`Group` carries its reference.  Build one from
    loose fields with :meth:`of`.

    Parameters
    ----------
    setup : FlightSetup
        The plant flown (:attr:`FlightSetup.plant_name` one of :data:`LINEAR_PLANTS`), its vehicle and timing.
    controller_vehicle : Vehicle, optional
        The vehicle the controller believes in, when it is not the setup's (model error).
    yaw_ratio : float, default 1
        The yaw loop's bandwidth relative to roll and pitch, r > 0: the yaw axis (eta_3) flies ``r^2 K_p``,
        ``r K_d`` and ``r^3 K_i`` (:func:`fbl.control.controller.yaw_scaled`); a cell's K_p, K_d and K_i are
        those of roll and pitch.  1: the same gains on every axis.
    """

    setup: FlightSetup
    controller_vehicle: Vehicle | None = None
    yaw_ratio: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.setup, FlightSetup):
            raise ParameterError("setup", self.setup, "a fbl.sim.setup.FlightSetup (LoopSettings.of builds one from "
                                 "a vehicle and loose fields)")
        check_choice("plant", self.setup.plant_name, LINEAR_PLANTS)
        object.__setattr__(self, "yaw_ratio", check_yaw_ratio(self.yaw_ratio))
        object.__setattr__(self, "setup", replace(self.setup, sequence=kin.check_sequence(self.setup.sequence)))

    @classmethod
    def of(cls, vehicle: Vehicle | str, *, controller_vehicle: Vehicle | None = None, yaw_ratio: float = 1.0,
           **setup: object) -> LoopSettings:
        """The settings of ``vehicle`` with the :class:`~fbl.sim.setup.FlightSetup` fields ``setup``
        (``plant_name``, ``rate`` [Hz], ``plant_step`` [s], ``integrator``, ``sequence``, ``allocation``; their
        defaults are the setup's), on a hover reference that the engine does not read.

        Parameters
        ----------
        vehicle : Vehicle or str
            The plant's vehicle (a preset name or a vehicle .toml file is loaded).
        controller_vehicle : Vehicle, optional
            The controller's model of the vehicle, when it is not ``vehicle``.
        yaw_ratio : float, default 1
            The yaw loop's ratio (see the class).
        **setup
            Fields of the :class:`~fbl.sim.setup.FlightSetup`, each checked there.

        Returns
        -------
        LoopSettings
        """
        return cls(FlightSetup(vehicle, Hover(), **setup), controller_vehicle, yaw_ratio)  # type: ignore[arg-type]

    @property
    def vehicle(self) -> Vehicle:
        """The plant's vehicle (and the controller's model unless :attr:`controller_vehicle` is given)."""
        return self.setup.vehicle

    @property
    def plant(self) -> str:
        """The plant linearised (one of :data:`LINEAR_PLANTS`)."""
        return self.setup.plant_name

    @property
    def rate(self) -> float:
        """Control rate [Hz] (zero-order hold)."""
        return float(self.setup.rate)

    @property
    def plant_step(self) -> float:
        """The plant's integration step [s]."""
        return float(self.setup.plant_step)

    @property
    def integrator(self) -> str:
        """The plant's fixed-step method."""
        return self.setup.integrator

    @property
    def sequence(self) -> str:
        """Euler sequence (first rotation about z on a turning reference: :func:`check_relative_equilibrium`)."""
        return self.setup.sequence

    @property
    def allocation(self) -> str:
        """The controller's allocation as the setup gives it (``auto``: resolved for the plant as in a flight)."""
        return self.setup.allocation

    def with_allocation(self, allocation: str) -> LoopSettings:
        """The same settings with another allocation.

        Parameters
        ----------
        allocation : str
            The controller's allocation (:data:`fbl.control.controller.ALLOCATIONS`, or ``auto``).
        """
        return replace(self, setup=replace(self.setup, allocation=allocation))

    @property
    def rotor_states(self) -> bool:
        """Whether the plant carries the actual rotor speeds as states (``analytic-rotors``)."""
        return self.plant == "analytic-rotors"

    def dim(self) -> int:
        """Coordinates per cell: 12 (q) + 3 (xi) + n (previous speeds) [+ n actual speeds]."""
        n = self.vehicle.n_rotors
        return 15 + n + (n if self.rotor_states else 0)


class TabulatedTrajectory(Trajectory, Protocol):
    """A trajectory that also tabulates its packed reference rows (the shapes of :mod:`trajectories.shapes`)."""

    def tabulate(self, times: np.ndarray) -> np.ndarray:
        """The packed reference rows (T, B, 18) at ``times`` [s].

        Parameters
        ----------
        times : ndarray, shape (T,)
            Times [s].
        """
        ...


@dataclass(frozen=True)
class Group:
    """Cells that share one relative equilibrium: a trajectory (B = 1), a compensation and position gains.

    Parameters
    ----------
    trajectory : Trajectory
        A relative equilibrium (B = 1): :class:`~trajectories.shapes.Hover` or a
        :class:`~trajectories.shapes.Helix` with ``yaw="tangent"``.
    compensation : str or callable
        ``"el"``, ``"cel"`` or ``"none"`` (or an inertia-error variant of :mod:`fbl.control.compensation`).
    kp, kd : ndarray, shape (G,)
        Attitude K_p [1/s^2] and K_d [1/s] of the group's cells.
    kp_pos, kd_pos : float
        Position gains [1/s^2], [1/s] (shared by the group: the equilibrium may depend on them).
    """

    trajectory: TabulatedTrajectory
    compensation: str | Compensation
    kp: np.ndarray
    kd: np.ndarray
    kp_pos: float = float(Gains.kp_pos)
    kd_pos: float = float(Gains.kd_pos)

    def __post_init__(self) -> None:
        kp, kd = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (self.kp, self.kd))
        if kp.shape != kd.shape or kp.ndim != 1 or kp.size == 0:
            raise ParameterError("kp, kd", (kp.shape, kd.shape), "two 1-D arrays of the same length >= 1")
        for name, arr in (("kp", kp), ("kd", kd)):
            if not np.all(np.isfinite(arr) & (arr > 0)):
                raise ParameterError(name, arr[~(np.isfinite(arr) & (arr > 0))][0], "finite gains > 0")
        object.__setattr__(self, "kp", kp)
        object.__setattr__(self, "kd", kd)
        if getattr(self.trajectory, "batch_size", 1) != 1:
            raise ParameterError("trajectory", self.trajectory.batch_size, "one relative equilibrium (B = 1)")


@dataclass
class CellLinearization:
    """The tick's Jacobian of every cell as ``A(K_i) = A0 + K_i S``, and the cells' equilibria.

    Parameters
    ----------
    A0, S : ndarray, shape (C, N, N)
        The affine Jacobian in K_i [-, s^3].
    y_eq : ndarray, shape (C, N)
        Each cell's fixed point at ``ki_ref`` (tick-map coordinates).
    ki_ref : ndarray, shape (C,)
        The K_i [1/s^3] of ``y_eq``.
    residual : ndarray, shape (C,)
        max_j |F_j(y_eq) - y_eq,j| / max(|y_eq,j|, 1) per cell (the fixed point's relative error).
    kp, kd : ndarray, shape (C,)
        The cells' attitude gains.
    group : ndarray of int, shape (C,)
        The group index of each cell.
    compensation : list of str
        Each cell's compensation.
    h : float
        The control period [s].
    """

    A0: np.ndarray
    S: np.ndarray
    y_eq: np.ndarray
    ki_ref: np.ndarray
    residual: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    group: np.ndarray
    compensation: list[str | Compensation]
    h: float

    def jacobian(self, ki: np.ndarray | float) -> np.ndarray:
        """``A0 + K_i S`` (C, N, N) at each cell's K_i (scalar or (C,)).

        Parameters
        ----------
        ki : float or ndarray, shape (C,)
            K_i [1/s^3].
        """
        ki = np.broadcast_to(np.asarray(ki, dtype=float), self.kp.shape)
        return self.A0 + ki[:, None, None] * self.S

    def spectral_radius(self, ki: np.ndarray | float, cells: np.ndarray | None = None) -> np.ndarray:
        """max |eig(A0 + K_i S)| of each cell (or of ``cells``, an index array) at K_i.

        Parameters
        ----------
        ki : float or ndarray
            K_i [1/s^3], scalar or one per cell selected.
        cells : ndarray of int, optional
            The cells to evaluate (default all).
        """
        idx = np.arange(self.kp.size) if cells is None else np.asarray(cells)
        k = np.broadcast_to(np.asarray(ki, dtype=float), idx.shape)
        return np.max(np.abs(np.linalg.eigvals(self.A0[idx] + k[:, None, None] * self.S[idx])), axis=-1)


class BatchTick:
    """One control tick of controller + plant for a batch of members, in tick-map coordinates.

    Members differ in gains, compensation and reference; the reference rows at t = 0 and t = h (B, 18) and
    the heading frames come from each member's group (:meth:`retarget` moves them to another tick).

    Parameters
    ----------
    settings : LoopSettings
        Vehicle, plant and timing.
    refs0, refs1 : ndarray, shape (B, 18)
        Each member's reference rows at the tick's start and end.
    comps : sequence
        One compensation for all members, or one per member.
    kp, ki, kd : ndarray, shape (B,)
        Roll/pitch attitude gains [1/s^2], [1/s^3], [1/s] (the yaw ratio of ``settings`` applied here).
    kp_pos, kd_pos : ndarray, shape (B,)
        Position gains.
    """

    def __init__(self, settings: LoopSettings, refs0: np.ndarray, refs1: np.ndarray,
                 comps: Sequence[str | Compensation], kp: np.ndarray, ki: np.ndarray, kd: np.ndarray,
                 kp_pos: np.ndarray, kd_pos: np.ndarray) -> None:
        s = settings
        B = kp.shape[0]
        cv = s.controller_vehicle if s.controller_vehicle is not None else s.vehicle
        kp, ki, kd = yaw_scaled(kp, ki, kd, s.yaw_ratio)
        gains = Gains(kp=kp, ki=ki, kd=kd, kp_pos=kp_pos, kd_pos=kd_pos)
        self.controller = Controller(cv, gains, list(comps), s.sequence, s.rate, allocation=s.allocation)
        self.plant = make_plant(s.plant, s.vehicle, B, s.sequence, s.plant_step, s.integrator)
        self.controller.match_plant(self.plant)
        self.h = self.controller.period
        self.n = s.vehicle.n_rotors
        self.rotors = s.rotor_states
        self._settings, self._cv = s, cv
        self.ref0 = Reference.from_packed(refs0)
        self.frame0 = self._frame(refs0)
        self.frame1 = self._frame(refs1)

    def kernel_bundles(self) -> tuple | None:
        """``(gains, vehicle, tick, rotors, plant)``: this batch as the compiled tick map takes it
        (:func:`fbl.kernels.tick_map._periodic_pass`, the same kernels in the same order as :meth:`__call__`: the
        same numbers, bit for bit, ``tests/analysis/test_floquet.py``); None where a member's compensation is a user
        callable (only the Python composition of :meth:`__call__` can tick it)."""
        ctrl = self.controller
        if np.any(ctrl.compensation_ids < 0):
            return None
        s, cv = self._settings, self._cv
        loop = self.plant.fused_loop(self.h)
        ks = ctrl.kernel_state()
        if loop.rotors is None:
            rot = RotorConfig(False, np.eye(3), 1.0, 0.0, True)  # unused by the kernel
        else:
            Ja, tau_r, u_max, ideal = loop.rotors
            rot = RotorConfig(True, np.array(Ja, dtype=float, order="C"), float(tau_r), float(u_max), bool(ideal))
        tick = TickConfig(float(self.h), int(loop.substeps), ks.lo, ks.hi, ks.limit, ActuatorConstants(*ks.actuator),
                          cv.kernel_arrays())
        kp, ki, kd, kp_pos, kd_pos = ks.gains
        return (KernelGains(kp, ki, kd, kp_pos, kd_pos, ctrl.compensation_ids), s.vehicle.kernel_arrays(), tick, rot,
                PlantModel(int(loop.method), int(loop.model), kin.axes(s.sequence)))

    @staticmethod
    def _frame(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        psi = rows[:, REF_PSI]
        return rows[:, REF_P], rows[:, REF_V], kin.elementary(2, psi), psi

    def to_state(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """The state ``(q, xi, w_prev, w_act)`` of tick-map coordinates ``y`` (B, N) at the tick's start (the
        heading frame of ``refs0``; ``w_act`` None on the N-E plant).

        Parameters
        ----------
        y : ndarray, shape (B, N)
            Tick-map coordinates.
        """
        p_r, v_r, Rz, psi = self.frame0
        n = self.n
        q = np.empty((y.shape[0], 12))
        q[:, Q_P] = p_r + np.einsum("bij,bj->bi", Rz, y[:, Q_P])
        q[:, Q_P_DOT] = v_r + np.einsum("bij,bj->bi", Rz, y[:, Q_P_DOT])
        q[:, Q_ETA] = y[:, Q_ETA]
        q[:, Q_ETA.start + 2] += psi
        q[:, Q_ETA_DOT] = y[:, Q_ETA_DOT]
        w_act = y[:, 15 + n:15 + 2 * n] if self.rotors else None
        return q, y[:, 12:15], y[:, 15:15 + n], w_act

    def to_coords(self, q: np.ndarray, xi: np.ndarray, w_prev: np.ndarray, w_act: np.ndarray | None) -> np.ndarray:
        """Tick-map coordinates (B, N) of a state at the tick's end (the heading frame of ``refs1``).

        Parameters
        ----------
        q : ndarray, shape (B, 12)
            Plant state.
        xi : ndarray, shape (B, 3)
            Integral states.
        w_prev : ndarray, shape (B, n)
            The controller's previous rotor-speed commands [rad/s].
        w_act : ndarray, shape (B, n), optional
            The actual rotor speeds (plants with rotor states).
        """
        p_r, v_r, Rz, psi = self.frame1
        n = self.n
        y = np.empty((q.shape[0], 15 + n + (n if self.rotors else 0)))
        y[:, Q_P] = np.einsum("bji,bj->bi", Rz, q[:, Q_P] - p_r)
        y[:, Q_P_DOT] = np.einsum("bji,bj->bi", Rz, q[:, Q_P_DOT] - v_r)
        y[:, Q_ETA] = q[:, Q_ETA]
        y[:, Q_ETA.start + 2] = kin.wrap_angle(q[:, Q_ETA.start + 2] - psi)
        y[:, Q_ETA_DOT] = q[:, Q_ETA_DOT]
        y[:, 12:15] = xi
        y[:, 15:15 + n] = w_prev
        if self.rotors:
            y[:, 15 + n:] = w_act
        return y

    def retarget(self, refs0: np.ndarray, refs1: np.ndarray) -> None:
        """Tick from the reference rows ``refs0`` (B, 18) to ``refs1`` instead: one tick of a periodic orbit
        (:mod:`fbl.analysis.floquet`), where the rows change from tick to tick.

        Parameters
        ----------
        refs0, refs1 : ndarray, shape (B, 18)
            The rows at the tick's start and end.
        """
        self.ref0 = Reference.from_packed(refs0)
        self.frame0 = self._frame(refs0)
        self.frame1 = self._frame(refs1)

    def __call__(self, y: np.ndarray) -> np.ndarray:
        """F(y) for y (B, N), one row per member."""
        q, xi, w_prev, w_act = self.to_state(y)
        if self.rotors:
            self.plant.reset(q, rotor_speeds=w_act)
        else:
            self.plant.reset(q)
        self.controller.reset(xi, last_rotor_speeds=w_prev)
        out = self.controller.update(q, self.ref0)
        self.plant.step(out.rotor_speeds, self.h)
        ks = self.controller.kernel_state()
        w_act1 = self.plant.rotor_speeds_actual() if self.rotors else None
        with np.errstate(all="ignore"):
            return self.to_coords(self.plant.observe(), ks.xi, ks.last_w, w_act1)


def _ki_axes(settings: LoopSettings) -> np.ndarray:
    """(3,): each axis's K_i per unit of a cell's K_i, ``(1, 1, r^3)`` (exactly ones at r = 1)."""
    return np.array([1.0, 1.0, settings.yaw_ratio ** 3])


def relative_residual(F: np.ndarray, y: np.ndarray) -> np.ndarray:
    """max_j |F_j - y_j| / max(|y_j|, 1) per row: the fixed point's error relative to each coordinate's scale
    (rotor speeds are 10^2-10^3 rad/s, angles O(1)).

    Parameters
    ----------
    F, y : ndarray, shape (C, N)
        The map's values and the points.
    """
    return np.max(np.abs(F - y) / np.maximum(np.abs(y), 1.0), axis=1)


def fd_steps(y: np.ndarray) -> np.ndarray:
    """The finite-difference steps of each coordinate of ``y`` (C, N): ``1e-6 max(|y_j|, 1)`` (the engine's central
    stencil and the Floquet engine's forward differences).

    Parameters
    ----------
    y : ndarray, shape (C, N)
        The cells' points.
    """
    return _EPS * np.maximum(np.abs(y), 1.0)


def stencil_points(y: np.ndarray) -> np.ndarray:
    """(C, 2N, N): each cell's point with +eps and -eps on each coordinate (rows 0..N-1 plus, N..2N-1 minus), the
    central-difference stencil of the tick's Jacobian (steps ``1e-6 max(|y_j|, 1)``).

    Parameters
    ----------
    y : ndarray, shape (C, N)
        The cells' points.
    """
    C, N = y.shape
    eps = fd_steps(y)
    Y = np.repeat(y[:, None, :], 2 * N, axis=1)
    idx = np.arange(N)
    Y[:, idx, idx] += eps
    Y[:, N + idx, idx] -= eps
    return Y


def stencil_jacobians(F: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(C, N, N) central differences from F of :func:`stencil_points` (C, 2N, N).

    Parameters
    ----------
    F : ndarray, shape (C, 2N, N)
        The map at :func:`stencil_points` of ``y``.
    y : ndarray, shape (C, N)
        The points.
    """
    N = y.shape[1]
    eps = fd_steps(y)
    return np.swapaxes((F[:, :N] - F[:, N:]) / (2.0 * eps[:, :, None]), 1, 2)


@dataclass
class _Cells:
    """The cells flattened over groups, with everything a batched tick needs per cell."""

    refs0: np.ndarray
    refs1: np.ndarray
    comps: list[str | Compensation]
    kp: np.ndarray
    kd: np.ndarray
    kp_pos: np.ndarray
    kd_pos: np.ndarray
    group: np.ndarray
    y_guess: np.ndarray = field(default_factory=lambda: np.empty(0))

    def tick(self, settings: LoopSettings, cells: np.ndarray, per_cell: int, ki: np.ndarray) -> BatchTick:
        """A :class:`BatchTick` for ``per_cell`` members of each cell in ``cells`` (cell-major), at ``ki`` per
        member."""
        rep = np.repeat(cells, per_cell)
        comps = [self.comps[c] for c in cells]
        # one compensation for the whole tick where the cells share it (groups are contiguous): the controller
        # then resolves it once instead of once per member
        same = all(c is comps[0] or c == comps[0] for c in comps)
        return BatchTick(settings, self.refs0[rep], self.refs1[rep],
                          [comps[0]] if same else [self.comps[c] for c in rep], self.kp[rep], ki, self.kd[rep],
                          self.kp_pos[rep], self.kd_pos[rep])


def check_relative_equilibrium(sequence: str, refs: np.ndarray) -> None:
    """Refuse a sequence for which the reference rows ``refs`` (..., REF_SIZE) are no relative equilibrium.

    The tick map's coordinates turn the world about z by the reference heading psi (the heading frame, and
    ``eta_2 - psi``).  A turn of the world about z shifts one Euler angle only when the sequence's first
    rotation is about z (ZYX, ZXY, ZXZ, ZYZ): then a yaw-tangent helix is a fixed point of the tick map.  For a
    sequence whose first rotation is about x or y (YXZ, YZX, XYZ, XZY, ...) the Euler angles of a turning
    attitude change along the path, and with them W, E-L's compensation and the linearisation: the closed loop
    is periodic, not time-invariant, in any frame (a Floquet problem).  A reference that does not turn
    (psi_dot = psi_ddot = 0, hover) is a fixed point for every sequence.

    Parameters
    ----------
    sequence : str
        Euler sequence (validated).
    refs : ndarray, shape (..., 18)
        Packed reference rows (:data:`fbl.kernels.layout.REF_SIZE`).

    Raises
    ------
    ParameterError
        For a sequence whose first rotation is not about z on a turning reference.
    """
    seq = kin.check_sequence(sequence)
    turning = bool(np.any(refs[..., REF_PSI_DOT] != 0.0) or np.any(refs[..., REF_PSI_DDOT] != 0.0))
    if seq[0] != "Z" and turning:
        raise ParameterError("sequence", sequence, "a sequence whose first rotation is about z (ZYX, ZXY, ZXZ, ZYZ) "
                             "for the relative-equilibrium linearisation of a turning reference (with a first "
                             "rotation about x or y the Euler angles of a turning attitude change along the path: "
                             "the loop is periodic); any sequence at hover")


#: Times [s] at which :func:`is_relative_equilibrium` compares a reference's rows in its heading frame (spread
#: over several seconds and incommensurate with common periods).
_PROBE_TIMES = np.array([0.0, 1e-3, 0.377, 1.913, 4.271])


def is_relative_equilibrium(trajectory: Trajectory, sequence: str = kin.DEFAULT_SEQUENCE) -> bool:
    """Whether the reference is constant in its heading frame (hover, a helix or circle flown along its tangent): its
    velocity, acceleration, jerk and snap turned by ``R_z(psi)^T`` and its psi_dot, psi_ddot are the same at every
    probe time (to 1e-9 of their scale).  Only then is the tick map the same at every tick in the engine's
    coordinates; a periodic reference whose tilt or turn rate changes (a figure-eight, a circle at a constant
    heading) is a Floquet problem (:mod:`fbl.analysis.floquet`), and so is a turning reference for a sequence
    whose first rotation is not about z (:func:`check_relative_equilibrium`).

    Parameters
    ----------
    trajectory : Trajectory
        A tabulated reference (B = 1).
    sequence : str, default "ZYX"
        The Euler sequence of the loop.
    """
    ref = Reference.from_packed(trajectory.tabulate(_PROBE_TIMES)[:, 0])  # type: ignore[attr-defined]
    Rz = kin.elementary(2, ref.psi)  # (K, 3, 3)
    parts = [np.einsum("kji,kj->ki", Rz, x) for x in (ref.v, ref.a, ref.j, ref.s)]
    parts.append(np.stack([ref.psi_dot, ref.psi_ddot], axis=1))
    x = np.concatenate(parts, axis=1)
    scale = max(float(np.max(np.abs(x))), 1e-12)
    if not np.max(np.abs(x - x[0])) <= 1e-9 * scale:
        return False
    turning = bool(np.any(ref.psi_dot != 0.0) or np.any(ref.psi_ddot != 0.0))
    return not (turning and kin.check_sequence(sequence)[0] != "Z")


def flatness_guess(settings: LoopSettings, trajectory: Trajectory, r0: np.ndarray, hover_w: np.ndarray) -> np.ndarray:
    """(N,) the first guess of a fixed point or periodic orbit in tick-map coordinates: the flatness solution at
    t = 0 (as :func:`fbl.analysis.theory.closed_loop_linearization` starts), xi = 0, hover rotor speeds.

    Parameters
    ----------
    settings : LoopSettings
        Vehicle, plant and timing.
    trajectory : Trajectory
        The reference (B = 1).
    r0 : ndarray, shape (1, 18)
        Its packed row at t = 0.
    hover_w : ndarray, shape (n,)
        Hover rotor speeds [rad/s].
    """
    veh, n = settings.vehicle, settings.vehicle.n_rotors
    q0 = initial_state(trajectory, veh.mass, veh.gravity, settings.sequence)
    y = np.zeros(settings.dim())
    Rz = kin.elementary(2, r0[0, REF_PSI])
    y[Q_P] = (q0[0, Q_P] - r0[0, REF_P]) @ Rz
    y[Q_P_DOT] = (q0[0, Q_P_DOT] - r0[0, REF_V]) @ Rz
    y[Q_ETA] = q0[0, Q_ETA]
    y[Q_ETA.start + 2] = kin.wrap_angle(q0[0, Q_ETA.start + 2] - r0[0, REF_PSI])
    y[Q_ETA_DOT] = q0[0, Q_ETA_DOT]
    y[15:15 + n] = hover_w
    if settings.rotor_states:
        y[15 + n:] = hover_w
    return y


def _flatten(settings: LoopSettings, groups: Sequence[Group]) -> _Cells:
    veh = settings.vehicle
    h = 1.0 / float(settings.rate)
    refs0, refs1, comps, kp, kd, kpp, kdp, grp, y0 = [], [], [], [], [], [], [], [], []
    hover_w = veh.rotor_speeds(np.array([veh.weight]), np.zeros((1, 3)))[0]
    for g_i, g in enumerate(groups):
        G = g.kp.size
        tab = g.trajectory.tabulate(np.array([0.0, h]))  # (2, 1, 18)
        if not is_relative_equilibrium(g.trajectory):  # any sequence: an X-/Y-first one is refused just below
            raise ParameterError("trajectory", trajectory_name(g.trajectory), "a relative equilibrium (hover, a helix "
                                 "or circle flown along its tangent) for the equilibrium linearisation; a periodic "
                                 "reference is linearised along its orbit by fbl.analysis.floquet")
        check_relative_equilibrium(settings.sequence, tab)
        refs0.append(np.repeat(tab[0], G, axis=0))
        refs1.append(np.repeat(tab[1], G, axis=0))
        comps += [g.compensation] * G
        kp.append(g.kp)
        kd.append(g.kd)
        kpp.append(np.full(G, float(g.kp_pos)))
        kdp.append(np.full(G, float(g.kd_pos)))
        grp.append(np.full(G, g_i))
        y0.append(np.repeat(flatness_guess(settings, g.trajectory, tab[0], hover_w)[None], G, axis=0))
    cat = np.concatenate
    return _Cells(cat(refs0), cat(refs1), comps, cat(kp), cat(kd), cat(kpp), cat(kdp), cat(grp), cat(y0))


def _newton(settings: LoopSettings, cells: _Cells, idx: np.ndarray, y: np.ndarray, ki: np.ndarray,
            steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Newton's method on F(y) = y for the cells ``idx`` (batched), from y (m, N); returns (y, residual)."""
    m, N = y.shape
    tick = cells.tick(settings, idx, 2 * N + 1, np.repeat(ki, 2 * N + 1))
    y = y.copy()
    res = np.full(m, np.inf)
    live = np.ones(m, bool)
    for _ in range(steps + 1):
        Y = np.concatenate([stencil_points(y), y[:, None, :]], axis=1)  # (m, 2N + 1, N)
        F = tick(Y.reshape(-1, N)).reshape(m, 2 * N + 1, N)
        r = F[:, -1] - y
        res = relative_residual(F[:, -1], y)
        live = ~(res < NEWTON_TOL)
        if not live.any():
            break
        A = stencil_jacobians(F[:, :-1], y)
        with np.errstate(all="ignore"):
            dy = np.linalg.solve(A[live] - np.eye(N), r[live][:, :, None])[:, :, 0]
        y[live] -= dy
    return y, res


def linearize_groups(settings: LoopSettings, groups: Sequence[Group], newton_steps: int = 8,
                     ki_fractions: tuple[float, float] = (0.5, 1.0), chunk: int = 256) -> CellLinearization:
    """Linearise every cell of ``groups`` at its relative equilibrium, as ``A(K_i) = A0 + K_i S``.

    Per group, Newton's method finds the fixed point of one representative cell (from the flatness
    solution, ``newton_steps`` iterations, as :func:`fbl.analysis.theory.closed_loop_linearization`); the
    others take it over (module docstring, fact 1) and are checked; a cell whose residual exceeds 1e-10 gets
    Newton steps of its own.  The Jacobians at ``K_i = ki_fractions * K_p K_d`` (one batched tick for all
    cells) give A0 and S (fact 2).

    Parameters
    ----------
    settings : LoopSettings
        Vehicle, plant and timing.
    groups : sequence of Group
        The cells, grouped by relative equilibrium.
    newton_steps : int, default 8
        Newton iterations for a fixed point.
    ki_fractions : (float, float), default (0.5, 1.0)
        The two K_i / (K_p K_d) at which the Jacobians are taken.
    chunk : int, default 256
        Cells per batched tick (each cell is ``2 (2 N + 1)`` members; memory grows with it).

    Returns
    -------
    CellLinearization
    """
    if not groups:
        raise ParameterError("groups", [], "at least one group of cells")
    fa, fb = (float(f) for f in ki_fractions)
    if not (0 < fa < fb):
        raise ParameterError("ki_fractions", ki_fractions, "0 < first < second")
    cells = _flatten(settings, groups)
    C, N = cells.y_guess.shape
    kpkd = cells.kp * cells.kd
    ki_a, ki_b = fa * kpkd, fb * kpkd
    # fact 1: one Newton solve per group, at the group's first cell
    first = np.array([np.flatnonzero(cells.group == g)[0] for g in range(len(groups))])
    y0 = cells.y_guess[first]
    if settings.allocation in LAG_BASE:
        # the motor-lag lead (gain 1/gamma, up to ~70) clips every rotor at the flatness guess (hover speeds), where
        # Newton's Jacobian is singular; the relative equilibrium is that of the allocation without the lead (at it
        # the model speeds equal the commanded ones and the lead does nothing), so Newton starts there
        y0, _ = _newton(settings.with_allocation(LAG_BASE[settings.allocation]), cells, first, y0,
                        ki_a[first], newton_steps)
    y_rep, _ = _newton(settings, cells, first, y0, ki_a[first], newton_steps)
    axis = _ki_axes(settings)  # each axis's K_i per unit of the cell's K_i (yaw: r^3)
    c_rep = y_rep[:, 12:15] * (ki_a[first][:, None] * axis)  # K_i xi, the same for every cell of the group
    y_a = y_rep[cells.group].copy()
    y_a[:, 12:15] = c_rep[cells.group] / (ki_a[:, None] * axis)
    y_b = y_a.copy()
    y_b[:, 12:15] = c_rep[cells.group] / (ki_b[:, None] * axis)
    # both Jacobians and both residual checks in one batched tick per chunk of cells: per cell
    # [a: 2N + 1 rows, b: 2N + 1 rows]
    per = 2 * N + 1

    def evaluate(idx: np.ndarray, ya: np.ndarray, yb: np.ndarray) -> tuple[np.ndarray, ...]:
        m = idx.size
        ki_members = np.concatenate([np.repeat(ki_a[idx][:, None], per, axis=1),
                                     np.repeat(ki_b[idx][:, None], per, axis=1)], axis=1).ravel()
        tk = cells.tick(settings, idx, 2 * per, ki_members)
        Y = np.concatenate([stencil_points(ya), ya[:, None], stencil_points(yb), yb[:, None]], axis=1)
        F = tk(Y.reshape(-1, N)).reshape(m, 2 * per, N)
        Aa, Ab = stencil_jacobians(F[:, :per - 1], ya), stencil_jacobians(F[:, per:2 * per - 1], yb)
        return Aa, Ab, np.maximum(relative_residual(F[:, per - 1], ya), relative_residual(F[:, 2 * per - 1], yb))

    Aa, Ab, res = np.empty((C, N, N)), np.empty((C, N, N)), np.empty(C)
    for start in range(0, C, chunk):
        sl = slice(start, min(start + chunk, C))
        Aa[sl], Ab[sl], res[sl] = evaluate(np.arange(C)[sl], y_a[sl], y_b[sl])
    bad = np.flatnonzero(~(res < _RESIDUAL_TOL))
    if bad.size:  # the equilibrium moved with the gains after all (e.g. a saturated allocation): Newton per cell
        ya_n, _ = _newton(settings, cells, bad, y_a[bad], ki_a[bad], newton_steps)
        yb_n, _ = _newton(settings, cells, bad, y_b[bad], ki_b[bad], newton_steps)
        Aa[bad], Ab[bad], res[bad] = evaluate(bad, ya_n, yb_n)
        y_a[bad] = ya_n
    S = (Ab - Aa) / (ki_b - ki_a)[:, None, None]
    A0 = Aa - ki_a[:, None, None] * S
    return CellLinearization(A0, S, y_a, ki_a, res, cells.kp, cells.kd, cells.group, cells.comps,
                             1.0 / float(settings.rate))


@dataclass
class BoundarySearch:
    """K_i boundaries of every cell of a :class:`CellLinearization`.

    Parameters
    ----------
    ki : ndarray, shape (C,)
        The boundary [1/s^3]: the middle of the final bracket; 0 where ``status`` is "no stable K_i", the
        ceiling where it is "no upper bound".
    lower, upper : ndarray, shape (C,)
        The final bracket (stable, unstable) [1/s^3].
    status : ndarray of str, shape (C,)
        One of :data:`STATUSES`.
    evaluations : int
        Spectral radii computed (matrices whose eigenvalues were taken), all cells together.
    """

    ki: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    status: np.ndarray
    evaluations: int

    @property
    def found(self) -> np.ndarray:
        """(C,) bool: where a boundary was found."""
        return self.status == STATUS_OK


def ki_boundaries(lin: CellLinearization, rtol: float = 1e-4, bracket: tuple[float, float] = (0.05, 1.2),
                  ki_floor: float = 1e-4, ki_ceiling: float = 1e3) -> BoundarySearch:
    """The largest stable K_i of each cell (spectral radius of ``A0 + K_i S`` < 1), searched for all cells at once.

    The search is that of :func:`fbl.analysis.theory.linear_boundary`, cell by cell: the bracket starts at
    ``bracket`` K_p K_d; where its bottom is unstable it widens downward (K_i / 4 at a time, the old bottom
    becoming the top) to ``ki_floor`` K_p K_d, and a cell with no stable K_i there is "no stable K_i"
    (boundary 0); where its top is stable the top doubles (the old top becoming the bottom) up to
    ``ki_ceiling`` K_p K_d ("no upper bound").  Then the bracket closes until ``upper - lower <= rtol lower``
    by false position on ``log rho = 0`` with bisection steps (:func:`fbl.analysis.bisection.solve_signed`,
    the one search on a signed function).  Both ends of every bracket are evaluated points, stable and
    unstable.

    Parameters
    ----------
    lin : CellLinearization
        The cells.
    rtol : float, default 1e-4
        Relative width of the final bracket.
    bracket : (float, float), default (0.05, 1.2)
        The starting bracket as fractions of K_p K_d.
    ki_floor : float, default 1e-4
        The lowest K_i / (K_p K_d) tried.
    ki_ceiling : float, default 1e3
        The highest K_i / (K_p K_d) tried.

    Returns
    -------
    BoundarySearch
    """
    rtol = check_rtol(rtol)
    if not (0 < ki_floor <= bracket[0] < bracket[1] <= ki_ceiling):
        raise ParameterError("bracket", (ki_floor, *bracket, ki_ceiling), "0 < ki_floor <= lo < hi <= ki_ceiling")
    kpkd = lin.kp * lin.kd
    br = solve_signed(lambda cells, k: np.log(lin.spectral_radius(k, cells)), bracket[0] * kpkd,
                      bracket[1] * kpkd, rtol, ki_floor * kpkd, ki_ceiling * kpkd, shrink=4.0, grow=2.0)
    lo, hi = br.lower, br.upper
    status = np.array([STATUS_OF_CODE[s] for s in br.status], dtype=object)
    ki = 0.5 * (lo + hi)
    ki[status == STATUS_NO_STABLE] = 0.0
    ki[status == STATUS_NO_UPPER] = hi[status == STATUS_NO_UPPER]
    return BoundarySearch(ki, lo, hi, status.astype(str), br.evaluations)


@dataclass
class TorqueJacobians:
    """One cell's tick linearised with a torque input d and the commanded torque as output, on the engine's plant.

    ``y+ = A y + B d``, ``M_cmd = C y`` about the fixed point ``y_eq`` (the engine's coordinates, with the actual
    rotor speeds on ``analytic-rotors``); d [N m] is added to the commanded body torque before the allocation.

    Parameters
    ----------
    A : ndarray, shape (N, N)
        State Jacobian of one tick.
    B : ndarray, shape (N, 3)
        Jacobian in d [N m].
    C : ndarray, shape (3, N)
        Jacobian of the commanded torque M_cmd [N m].
    y_eq : ndarray, shape (N,)
        The fixed point.
    M_eq : ndarray, shape (3,)
        The commanded torque [N m] there.
    residual : float
        max_j |F_j(y_eq) - y_eq,j| / max(|y_eq,j|, 1) through the compensation's Python path (relative, as
        :attr:`CellLinearization.residual`).
    h : float
        The control period [s].
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    y_eq: np.ndarray
    M_eq: np.ndarray
    residual: float
    h: float


def torque_jacobians(settings: LoopSettings, group: Group, ki: float, eps_torque: float = 1e-6,
                     newton_steps: int = 10) -> TorqueJacobians:
    """Linearise one cell (the group's single gain set at ``ki``) with a torque input and the commanded torque out.

    The fixed point is Newton's (:func:`linearize_groups`' iteration, on ``settings.plant``); the Jacobians are
    central differences of one batched tick in which the compensation runs through a
    :class:`fbl.analysis.composition.TorqueModifier` (its Python path: the same formulas), whose ``offset`` is the
    torque input d and whose ``last_torque`` is M_cmd.  The state steps are the engine's, ``eps_torque`` [N m] the
    step in d.

    Parameters
    ----------
    settings : LoopSettings
        Vehicle, plant and timing.
    group : Group
        The cell: its trajectory, compensation and gains (one K_p, K_d).
    ki : float
        K_i [1/s^3].
    eps_torque : float, default 1e-6
        Central-difference step in d [N m].
    newton_steps : int, default 10
        Newton iterations for the fixed point.

    Returns
    -------
    TorqueJacobians
    """
    from fbl.analysis.composition import TorqueModifier

    if group.kp.size != 1:
        raise ParameterError("group.kp", group.kp.tolist(), "one gain set (a group of one cell)")
    cells = _flatten(settings, [group])
    N = cells.y_guess.shape[1]
    ki_arr = np.array([float(ki)])
    y, _ = _newton(settings, cells, np.array([0]), cells.y_guess[:1], ki_arr, newton_steps)
    y = y[0]
    batch = 2 * (N + 3) + 1
    mod = TorqueModifier(cells.comps[0], batch)
    rep = np.zeros(batch, dtype=np.int64)
    tick = BatchTick(settings, cells.refs0[rep], cells.refs1[rep], [mod], cells.kp[rep], np.full(batch, float(ki)),
                      cells.kd[rep], cells.kp_pos[rep], cells.kd_pos[rep])
    eps = fd_steps(y[None])[0]
    Y = np.repeat(y[None, :], batch, axis=0)
    D = np.zeros((batch, 3))
    idx, j3 = np.arange(N), np.arange(3)
    Y[idx, idx] += eps
    Y[N + idx, idx] -= eps
    D[2 * N + j3, j3] += eps_torque
    D[2 * N + 3 + j3, j3] -= eps_torque
    mod.offset = D
    F = tick(Y)
    M = mod.last_torque.copy()
    A = ((F[:N] - F[N:2 * N]) / (2 * eps)[:, None]).T
    C = ((M[:N] - M[N:2 * N]) / (2 * eps)[:, None]).T
    Bm = ((F[2 * N:2 * N + 3] - F[2 * N + 3:2 * N + 6]) / (2 * eps_torque)).T
    return TorqueJacobians(A, Bm, C, y, M[-1].copy(), float(relative_residual(F[-1:], y[None])[0]), tick.h)
