"""What the layers above hand the kernels, and what the kernels hand back, by name: defined once, here.

Numba compiles a ``typing.NamedTuple`` as a tuple whose fields it reads by name (no cost over a plain tuple)
and an ``IntEnum`` member as its integer, so the kernels read ``cfg.h`` and ``Status.DIVERGED`` instead of
``cfg[0]`` and ``3``, and the wrappers (:mod:`fbl.sim.fused`, :mod:`fbl.sim.detector`, :mod:`fbl.control`,
:mod:`fbl.dynamics`) build the same named values.

* :class:`Status`: how a member's flight ended (the kernels' status codes, with the words of
  :attr:`fbl.sim.closed_loop.FlightResult.status` and of the open loop);
* :class:`ModelId`: the ids of the models and the compensations, one map for both (a compensation's id is the model
  it inverts);
* :class:`MethodId`: the fixed-step integrators (indices into :data:`fbl.kernels.integrate.INTEGRATORS`);
* :class:`EarlyConstants`, :class:`ActuatorConstants`, :class:`LoopConfig`, :class:`KernelGains`,
  :class:`LoopState`, :class:`PlantModel`, :class:`RotorConfig`, :class:`LoopOutputs`, :class:`MujocoOutputs`,
  :class:`MujocoHandover`, :class:`FlightShare`: the fused loops' arguments; :class:`TickConfig`,
  :class:`PassOutputs`: the tick map's (:mod:`fbl.kernels.tick_map`).

A kernel that Python calls takes these bundles (and :class:`fbl.kernels.layout.VehicleArrays`), at most 12
positional arguments (tests/test_kernel_arity.py); kernels called only from other kernels may take their fields
loose.
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

import numpy as np

from fbl.kernels.layout import VehicleArrays

__all__ = ["Status", "ModelId", "MethodId", "EarlyConstants", "ActuatorConstants", "LoopConfig", "KernelGains",
           "LoopState", "PlantModel", "RotorConfig", "TickConfig", "PassOutputs", "LoopOutputs", "MujocoOutputs",
           "MujocoHandover", "FlightShare"]


class Status(IntEnum):
    """How a member's run ended: the kernels' codes (``status`` arrays), each with its words (:attr:`label`)."""

    COMPLETED = 0  #: flew the whole horizon
    NON_FINITE = 1  #: the state is not finite
    SINGULAR = 2  #: |det W(eta)| below the singularity tolerance (gimbal lock, eq. 10)
    DIVERGED = 3  #: attitude error above the detector's bound
    EARLY = 4  #: stopped by the early-verdict rule, its verdict certain (a completed flight)
    RUNAWAY = 5  #: open loop only: body rate above the runaway bound
    TWIN = 6  #: the flight's unkicked twin (its steady response, :mod:`fbl.sim.detector`) stopped: not stable

    @property
    def label(self) -> str:
        """The status as :class:`fbl.sim.closed_loop.FlightResult` and :mod:`fbl.sim.openloop` spell it."""
        return _LABELS[self]


_LABELS = {Status.COMPLETED: "completed", Status.NON_FINITE: "non-finite state", Status.SINGULAR: "singular attitude",
           Status.DIVERGED: "diverged", Status.EARLY: "completed", Status.RUNAWAY: "attitude runaway",
           Status.TWIN: "diverged"}


class ModelId(IntEnum):
    """The dynamics models (:mod:`fbl.dynamics.models`) and the compensations (:mod:`fbl.control.compensation`)
    by one id: a compensation's id is the model whose inversion it is.

    N-E (eqs. 2-3) is a model only; ``INERTIA`` is the compensation ``"inertia"``, inertia only, ``M = J W v``.
    """

    NE = 0  #: Newton-Euler, eqs. 2-3 (model "ne")
    EL = 1  #: Euler-Lagrange, eq. 4 / its inversion eq. 12 (model and compensation "el")
    CEL = 2  #: corrected Euler-Lagrange, eq. 32 (model and compensation "cel")
    INERTIA = 3  #: inertia only, M = J W v (compensation "inertia")


class MethodId(IntEnum):
    """The fixed-step explicit Runge-Kutta methods (:data:`fbl.kernels.integrate.TABLEAUS`), by kernel code."""

    EULER = 0
    ODE3 = 1
    RK4 = 2


class EarlyConstants(NamedTuple):
    """The early-verdict rule's constants (:meth:`fbl.sim.detector.DetectorSettings.early_constants`)."""

    early: bool  #: the rule is on
    n_min: int  #: windows flown before a decision
    decay: float  #: fraction of the peak the envelope must have fallen to for "stable"
    margin: float  #: [1/s] the growth rate's upper bound must lie below -margin for "stable"
    z: float  #: standard errors of the growth rate in its bounds
    fit_from: float  #: fraction of the windows skipped before the fit
    floor: float  #: [rad] envelope below which an axis is stable
    amplitude: float  #: [rad] envelope above which a growing axis is unstable
    sigma_tol: float  #: [1/s] growth rate above which a run is unstable


class ActuatorConstants(NamedTuple):
    """The allocation kernel's constants (:meth:`fbl.control.controller.Controller.actuator_constants`)."""

    mode: int  #: the index in :data:`fbl.control.controller.ALLOCATIONS` (0 static, 1 reaction, ...)
    a_r: float  #: exp(-h / tau_r), the rotor servo's decay per tick
    gamma: float  #: the lagged motor's thrust fraction over a tick (1: the lag not inverted)
    b: float  #: J_r (1 - a_r) / (2 h k_m)
    k_m: float  #: [N m s^2] rotor drag coefficient


class LoopConfig(NamedTuple):
    """The fused loops' scalars (:func:`fbl.kernels.loop._member_ticks`, :mod:`fbl.kernels.mujoco_loop`).

    Flat (scalars only): numba's parallel loop cannot take a tuple field hoisted out of it, so the allocation
    constants and the early-verdict constants are fields here, regrouped in the kernel by
    :func:`fbl.kernels.loop._actuator_t` and :func:`fbl.kernels.loop._early_t`.  Build it with :meth:`make`.
    """

    h: float  #: [s] control period
    substeps: int  #: plant steps (MuJoCo steps) per control period
    lo: float  #: [rad/s] rotor speed limits ...
    hi: float
    limit: bool  #: ... and whether they apply
    singular_tol: float  #: |det W| below which the attitude is singular
    error_bound: float  #: [rad] attitude error at which a member is stopped as diverged
    ticks_per_window: int  #: the detector's envelope window in ticks
    mode: int  #: the :class:`ActuatorConstants`, flat
    a_r: float
    gamma: float
    b: float
    k_m: float
    early: bool  #: the :class:`EarlyConstants`, flat
    n_min: int
    decay: float
    margin: float
    z: float
    fit_from: float
    floor: float
    amplitude: float
    sigma_tol: float
    record_every: int  #: record every this many ticks (0: no records)

    @classmethod
    def make(cls, h: float, substeps: int, lo: float, hi: float, limit: bool, singular_tol: float,
             error_bound: float, ticks_per_window: int, actuator: ActuatorConstants, early: EarlyConstants,
             record_every: int) -> LoopConfig:
        """The configuration of these scalars, allocation constants and early-verdict constants.

        Parameters
        ----------
        h : float
            Control period [s].
        substeps : int
            Plant steps per control period.
        lo : float
            Lower rotor speed limit [rad/s].
        hi : float
            Upper rotor speed limit [rad/s].
        limit : bool
            Whether the limits apply.
        singular_tol : float
            |det W| below which the attitude is singular.
        error_bound : float
            Attitude error [rad] at which a member is stopped as diverged.
        ticks_per_window : int
            The detector's window in ticks.
        actuator : ActuatorConstants
            The allocation constants.
        early : EarlyConstants
            The early-verdict rule's constants.
        record_every : int
            Record every this many ticks (0: no records).

        Returns
        -------
        LoopConfig
        """
        a, e = ActuatorConstants(*actuator), EarlyConstants(*early)
        return cls(float(h), int(substeps), float(lo), float(hi), bool(limit), float(singular_tol),
                   float(error_bound), int(ticks_per_window), int(a.mode), float(a.a_r), float(a.gamma), float(a.b),
                   float(a.k_m), bool(e.early), int(e.n_min), float(e.decay), float(e.margin), float(e.z),
                   float(e.fit_from), float(e.floor), float(e.amplitude), float(e.sigma_tol), int(record_every))


class KernelGains(NamedTuple):
    """The controller's law per member: its gains, each (B, 3) C-contiguous (eqs. 13-14 and the outer loop), and
    its compensation (the inversion the attitude loop applies)."""

    kp: np.ndarray  #: [1/s^2] attitude proportional gain
    ki: np.ndarray  #: [1/s^3] attitude integral gain
    kd: np.ndarray  #: [1/s] attitude derivative gain
    kp_pos: np.ndarray  #: [1/s^2] position proportional gain
    kd_pos: np.ndarray  #: [1/s] position derivative gain
    comp: np.ndarray  #: (B,) int64 the compensation's :class:`ModelId` code (-1: a user callable)


class LoopState(NamedTuple):
    """The per-member arrays a fused loop advances in place, B first (the flights, then their twins).

    ``x`` is the plant's state: in :mod:`fbl.kernels.loop` the analytic plant's, in its model's coordinates
    ((B, 12): N-E ``[p, v_body, eta, omega]``, E-L ``q``; with rotor dynamics (B, 12 + n), the rotor spin speeds
    [rad/s] after); in :mod:`fbl.kernels.mujoco_loop` the last observation ``q = [p, p_dot, eta, eta_dot]``
    (B, 12) (MuJoCo's own state lives in its ``mjData`` rows, :class:`MujocoHandover`).
    """

    x: np.ndarray  #: (B, 12) or (B, 12 + n) the plant's state (see above)
    xi: np.ndarray  #: (B, 3) [rad s] the controller's integral of the attitude error
    last_w: np.ndarray  #: (B, n) [rad/s] the previous tick's commanded rotor speeds (the allocation's servo model)


class PlantModel(NamedTuple):
    """How the fused loop integrates the analytic plant between ticks and reads its attitude
    (:class:`plants.base.FusedLoop`'s ``method`` and ``model``, and the Euler sequence)."""

    method: int  #: the integrator, :class:`MethodId`
    model: int  #: the model whose coordinates ``x`` is in, :class:`ModelId` (0 for the plant with rotors)
    ax: np.ndarray  #: (3,) int64 the axes of the Euler sequence of eta (ZYX: 2, 1, 0)


class RotorConfig(NamedTuple):
    """The analytic plant with rotor dynamics in the fused loop (:func:`fbl.kernels.rotors._advance_rotor_k`);
    ``rotors`` False: the plain analytic plant (the other fields unused)."""

    rotors: bool
    Ja: np.ndarray  #: (3, 3) [kg m^2] airframe inertia
    tau_r: float  #: [s] rotor servo time constant
    u_max: float  #: [N m] servo torque limit (0: none)
    ideal: bool  #: ideal motor (thrust of the commanded speed)


class TickConfig(NamedTuple):
    """The controller's scalars of one tick of the tick map (:mod:`fbl.kernels.tick_map`)."""

    h: float  #: [s] control period
    substeps: int  #: plant steps per control period
    lo: float  #: [rad/s] rotor speed limits ...
    hi: float
    limit: bool  #: ... and whether they apply
    actuator: ActuatorConstants  #: the allocation constants
    vehicle: VehicleArrays  #: the controller's model of the vehicle (the plant's may differ)


class PassOutputs(NamedTuple):
    """What a pass over a period writes (:func:`fbl.kernels.tick_map._periodic_pass`), C cells."""

    phi: np.ndarray  #: (C, N) the state after the period (NaN where it diverged)
    M: np.ndarray  #: (C, N, N) the monodromy ((0, 0, 0) for a pass of the nominal members only)
    jacobians: np.ndarray  #: (R, P, N, N) every tick's Jacobian, cell c's in row ``rows[c]``; (0, 0, 0, 0): none
    rows: np.ndarray  #: (C,) int64 each cell's row of ``jacobians``


class LoopOutputs(NamedTuple):
    """What the fused loop writes per member (arrays of the whole batch, B first or after the record axis)."""

    status: np.ndarray  #: (B,) int64 :class:`Status` codes
    stop_tick: np.ndarray  #: (B,) int64 the tick a member stopped at
    stop_value: np.ndarray  #: (B,) |det W| or the attitude error [rad] that stopped it
    envelope: np.ndarray  #: (B, 3, W) [rad] windowed max of |e_eta|
    max_error: np.ndarray  #: (B,) [rad]
    final_error: np.ndarray  #: (B,) [rad]
    clipped: np.ndarray  #: (B,) int64 clipped ticks
    rec_e: np.ndarray  #: (K, B, 3) recorded e_eta [rad]
    rec_q: np.ndarray  #: (K, B, 12) recorded q
    rec_p: np.ndarray  #: (K, B, 3) recorded reference position [m]
    rec_w: np.ndarray  #: (K, B, n) recorded commanded rotor speeds [rad/s]


class MujocoOutputs(NamedTuple):
    """:class:`LoopOutputs` of the compiled MuJoCo loop, with the plant's bookkeeping."""

    status: np.ndarray
    stop_tick: np.ndarray
    stop_value: np.ndarray
    envelope: np.ndarray
    max_error: np.ndarray
    final_error: np.ndarray
    clipped: np.ndarray
    rec_e: np.ndarray
    rec_q: np.ndarray
    rec_p: np.ndarray
    rec_w: np.ndarray
    diverged: np.ndarray  #: (B,) bool the member's MuJoCo simulation went bad
    sat_last: np.ndarray  #: (B,) bool its servo torque at the limit after the last step


class MujocoHandover(NamedTuple):
    """What the MuJoCo plant hands its compiled loop (:meth:`plants.mujoco_loop_handover.MujocoLoop.kernel_tuple`):
    MuJoCo's C functions, model and per-thread data by address, and the plant's bookkeeping constants."""

    fns: np.ndarray  #: (3,) int64 addresses of mj_step, mj_setState, mj_getState
    model: int  #: address of the mjModel
    data: np.ndarray  #: (T, 7) int64 per-thread addresses (:data:`fbl.kernels.mujoco_loop.D_DATA` ...)
    state: np.ndarray  #: (nsim, nstate) the batch's state rows
    rows: np.ndarray  #: (B,) the members' rows
    spec: int  #: the state spec (mjSTATE_INTEGRATION)
    warn: np.ndarray  #: (k,) int64 the watched warnings
    nq: int
    nv: int
    nu: int
    na: int
    k_f: float  #: [N s^2] thrust coefficient
    spin: bool  #: the rotors spin as bodies
    lumped: bool  #: one lumped rotor body
    set_act: bool  #: a lagged motor's thrust state is set each tick
    force_limit: float  #: [N m] servo torque limit (inf: none)
    det_eps: float  #: |det W| below which eta_dot is NaN
    fresh: bool  #: the plant's observation at reset is current


class FlightShare(NamedTuple):
    """The flights one thread flies through a block: flights ``lo .. hi - 1`` of ``n_flights`` (and their twins,
    rows ``n_flights + p``), on the per-thread ``mjData`` of row ``slot``
    (:func:`fbl.kernels.mujoco_loop._mj_run_share`, handed out by :func:`fbl.sim.fused.run_fused_mujoco`)."""

    n_flights: int  #: flights in the batch (their twins follow them in the state arrays)
    lo: int  #: the first flight of the share
    hi: int  #: one past its last
    slot: int  #: the row of the per-thread table (:attr:`MujocoHandover.data`) of the thread that flies it
