"""PID + dynamic-inversion controller (paper section 4.3), batch-first.

Per control tick (period h = 1 / rate, zero-order hold on the output):

1. Outer position loop: ``a_cmd = a_ref + K_p,pos (p_ref - p) + K_d,pos (v_ref - p_dot)``;
   the thrust vector ``f = m (a_cmd + g e3)`` gives T = |f| and, with the
   reference heading, the desired attitude eta_d (exact inversion of the
   thrust direction, :mod:`fbl.control.flatness`).  Its derivatives eta_dot_d and
   eta_ddot_d are those of eta_d along the actual motion: the reference jerk and
   snap plus the outer loop's own feedback differentiated analytically, using
   ``p_ddot = T R e3 / m - g e3`` (eq. 5) and
   ``p_dddot = (T' R e3 + T R (omega x e3)) / m`` with the measured attitude and
   body rates.  Under exact inversion the attitude error then obeys
   ``e''' + K_d e'' + K_p e' + K_i e = 0`` on each axis, decoupled from the
   position loop (a cascade), stable iff ``K_i < K_p K_d`` (Routh-Hurwitz).
2. Inner attitude PID on eta: ``e = eta_d - eta``, ``e_dot = eta_dot_d - eta_dot``,
   ``xi <- xi + h e`` (the integral includes the current sample) and
   ``v = eta_ddot_d + K_p e + K_i xi + K_d e_dot``, the desired eta_ddot.
3. A compensation (:mod:`fbl.control.compensation`) turns v into body torque M; the
   gyroscopic term uses the rotor speeds of the previous tick (the commanded ones, or with the
   reaction allocation the controller's model of the actual ones).
4. Allocation (``allocation=``, :data:`ALLOCATIONS`): ``static``, ``w^2 = A^+ [T, M]`` (the vehicle's allocation
   matrix), or ``reaction``, the same with the yaw row corrected for the rotors' reaction torque
   ``-J_r sum_i d_i dw_i/dt``, so that the yaw torque the plant realises over the tick equals M_3 to first order
   for an ideal motor; ``reaction-lag`` and ``static-lag`` also invert the motor lag on every row,
   ``reaction-yaw-lag`` (an ablation) on the yaw row only (:func:`fbl.kernels.control._allocate_k`).  Clipped to
   the speed limits (default ``[0, vehicle.max_rotor_speed]``; clipped ticks are counted); negative ``w^2`` is
   always clipped to 0.

Gains may differ per batch member, and so may the compensation (a list of B
names or callables).  The tick for built-in compensations is one numba kernel
over the batch; a user callable gets a :class:`~fbl.control.compensation.CompensationInputs`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from fbl.control.compensation import (
    COMPENSATION_ID,
    COMPENSATIONS,
    Compensation,
    CompensationInputs,
    CompensationName,
    canonical_name,
    resolve,
)
from fbl.control.flatness import DesiredAttitude
from fbl.dynamics import kinematics as kin
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError, check_finite
from fbl.kernels.control import _allocate_b, _command_k, _control_k, _pack_desired_k
from fbl.kernels.layout import DA_SIZE, Q_ETA, Q_ETA_DOT, VehicleArrays
from trajectories.reference import Reference

__all__ = ["Gains", "Controller", "ControlOutput", "ControllerState", "ALLOCATIONS", "LAG_ALLOCATIONS",
           "resolve_allocation", "yaw_scaled", "check_yaw_ratio"]

#: Allocation modes of :class:`Controller` (kernel codes 0, 1, ...: the index), each static mixing
#: ``w^2 = A^+ [T, M]`` with the torque limit plus the parts it names (:func:`fbl.kernels.control._allocate_k`):
#:
#: * ``static``: static mixing alone (what most flight stacks fly);
#: * ``reaction``: plus the rotors' reaction-torque inversion (beta) on the yaw row, no motor-lag inversion
#:   (gamma taken as 1): the default on a plant whose rotors carry momentum (``auto``);
#: * ``reaction-yaw-lag``: reaction plus the motor-lag inversion on the yaw row alone (an ablation: fbl's
#:   ``reaction`` before issue 28; no flight stack does it, and on a 35 ms motor it is a lead of gain ~70);
#: * ``reaction-lag``: reaction plus the motor-lag inversion on every row (thrust, roll, pitch, yaw);
#: * ``static-lag``: static mixing plus the motor-lag inversion on every row.
#:
#: For an ideal motor (gamma = 1) the lag variants are their base allocation (``reaction-lag`` and
#: ``reaction-yaw-lag`` are ``reaction`` bit for bit).
ALLOCATIONS = ("static", "reaction", "reaction-yaw-lag", "reaction-lag", "static-lag")

#: The allocations that invert the motor lag (the kernel gets gamma < 1 for a lagged motor; the others get 1).
#: Every allocation but ``static`` keeps the controller's model of the actual rotor speeds (the rotor servo).
LAG_ALLOCATIONS = ("reaction-yaw-lag", "reaction-lag", "static-lag")


def resolve_allocation(allocation: str, rotor_dynamics: bool, rotor_inertia: float) -> str:
    """The allocation flown: ``allocation``, or for ``"auto"`` ``"reaction"`` on a plant whose rotors carry
    momentum (``rotor_dynamics``) when the vehicle has J_r > 0, ``"static"`` otherwise.

    The rule :meth:`Controller.match_plant` and :attr:`fbl.sim.setup.FlightSetup.allocation_mode` share.

    Parameters
    ----------
    allocation : str
        ``"auto"`` or one of :data:`ALLOCATIONS`.
    rotor_dynamics : bool
        Whether the plant's rotors are states with a servo (their reaction torque acts on the airframe).
    rotor_inertia : float
        The vehicle's J_r [kg m^2].

    Returns
    -------
    str
        One of :data:`ALLOCATIONS`.
    """
    if allocation != "auto":
        return allocation
    return "reaction" if rotor_dynamics and rotor_inertia > 0 else "static"

_GAIN_NAMES = ("kp", "ki", "kd", "kp_pos", "kd_pos")


def check_yaw_ratio(yaw_ratio: object, name: str = "yaw_ratio") -> float:
    """``yaw_ratio`` as a float in (0, 10]; else :class:`ParameterError` naming ``name``.

    Parameters
    ----------
    yaw_ratio : float
        The yaw loop's bandwidth relative to roll and pitch (:func:`yaw_scaled`) [-].
    name : str, default "yaw_ratio"
        The parameter's name in the message (``--yaw-ratio`` on the command line).
    """
    r = check_finite(name, yaw_ratio)
    if r.ndim != 0 or not 0.0 < float(r) <= 10.0:
        raise ParameterError(name, yaw_ratio, "a yaw-to-roll/pitch bandwidth ratio in (0, 10]")
    return float(r)


def yaw_scaled(kp: Any, ki: Any, kd: Any, yaw_ratio: float) -> tuple[Any, Any, Any]:
    """Attitude gains with the yaw loop's bandwidth ``r`` times that of roll and pitch.

    Scaling a loop's frequency by r (``s -> s / r``) maps ``s^3 + K_d s^2 + K_p s + K_i`` onto
    ``s^3 + r K_d s^2 + r^2 K_p s + r^3 K_i``: the yaw axis (eta_3, the heading angle of a z-first sequence) gets
    ``r^2 K_p``, ``r K_d`` and ``r^3 K_i``, its poles r times those of roll and pitch (same damping).

    Parameters
    ----------
    kp, ki, kd : float or array_like, shape () or (B,)
        Roll/pitch gains [1/s^2], [1/s^3], [1/s].
    yaw_ratio : float
        r [-]; 1 returns the gains unchanged (the same objects: bit for bit today's).

    Returns
    -------
    kp, ki, kd : ndarray, shape (B, 3)
        Per-axis gains (the inputs themselves at r = 1).
    """
    r = check_yaw_ratio(yaw_ratio)
    if r == 1.0:
        return kp, ki, kd
    out = []
    for name, g, p in (("kp", kp, 2), ("ki", ki, 3), ("kd", kd, 1)):
        arr = np.atleast_1d(check_finite(name, g)).astype(float)
        if arr.ndim != 1:
            raise ParameterError(name, g, "a scalar or a (B,) array of roll/pitch gains")
        full = np.repeat(arr[:, None], 3, axis=1)
        full[:, 2] *= r ** p
        out.append(full)
    return out[0], out[1], out[2]


def _gain(name: str, value: object) -> np.ndarray:
    """A gain as a (B, 3) array: a scalar is one gain for every axis, a 1-D array one per batch
    member (every axis), a 2-D array (B, 3) per member and axis."""
    arr = check_finite(name, value)
    if np.any(arr < 0):
        raise ParameterError(name, value, "finite gains >= 0")
    if arr.ndim == 0:
        arr = np.full((1, 3), float(arr))
    elif arr.ndim == 1:
        arr = np.repeat(arr[:, None], 3, axis=1)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        raise ParameterError(name, value, "a scalar, a (B,) array or a (B, 3) array of per-axis gains")
    return arr


@dataclass(frozen=True)
class Gains:
    """Controller gains; each broadcasts to (B, 3), one column per axis.

    The paper does not publish K_p, K_d; its three K_i values (8e3, 15.5e3,
    16e3) fit K_p K_d = 16 000, so the defaults are K_p = 400, K_d = 40 (our choice).
    The position gains put both outer poles at -2 rad/s (our choice).  With exact inversion each attitude axis
    obeys ``e^(3) + K_d e^(2) + K_p e^(1) + K_i e = 0`` (e = eta_d - eta): stable iff K_i < K_p K_d (Routh-Hurwitz).

    Parameters
    ----------
    kp : float or array_like, default 400
        Attitude proportional gain K_p [1/s^2]: scalar, (3,), (B, 1) or (B, 3).
    ki : float or array_like, default 8e3
        Attitude integral gain K_i [1/s^3].
    kd : float or array_like, default 40
        Attitude derivative gain K_d [1/s].
    kp_pos : float or array_like, default 4
        Outer position proportional gain [1/s^2].
    kd_pos : float or array_like, default 4
        Outer position derivative gain [1/s].
    """

    kp: np.ndarray | float = field(default=400.0, metadata={"help": "attitude K_p", "unit": "1/s^2"})
    ki: np.ndarray | float = field(default=8e3, metadata={"help": "attitude K_i", "unit": "1/s^3"})
    kd: np.ndarray | float = field(default=40.0, metadata={"help": "attitude K_d", "unit": "1/s"})
    kp_pos: np.ndarray | float = field(default=4.0, metadata={"help": "position K_p", "unit": "1/s^2"})
    kd_pos: np.ndarray | float = field(default=4.0, metadata={"help": "position K_d", "unit": "1/s"})

    def __post_init__(self) -> None:
        for name in _GAIN_NAMES:
            object.__setattr__(self, name, _gain(name, getattr(self, name)))
        sizes = {getattr(self, n).shape[0] for n in _GAIN_NAMES} - {1}
        if len(sizes) > 1:
            raise ParameterError("gains", [getattr(self, n).shape[0] for n in _GAIN_NAMES],
                                 "batch sizes that agree (or are 1)")

    @property
    def batch_size(self) -> int:
        """The batch size B the gains carry (1 when every gain is shared)."""
        return max(getattr(self, n).shape[0] for n in _GAIN_NAMES)

    def full(self, batch_size: int) -> tuple[np.ndarray, ...]:
        """The five gains as contiguous (batch_size, 3) arrays.

        Parameters
        ----------
        batch_size : int
            B to broadcast to.

        Returns
        -------
        tuple of ndarray
            (kp, ki, kd, kp_pos, kd_pos), each (batch_size, 3).
        """
        return tuple(np.ascontiguousarray(np.broadcast_to(getattr(self, n), (batch_size, 3))) for n in _GAIN_NAMES)

    def take(self, index: np.ndarray) -> Gains:
        """The gains of the batch members ``index`` (numpy indexing of the batch axis: ints or a mask).

        Parameters
        ----------
        index : ndarray of int or bool
            Members whose gains to keep.

        Returns
        -------
        Gains
            Each gain (len(index), 3).
        """
        return Gains(*(g[index] for g in self.full(self.batch_size)))

    def with_yaw_ratio(self, yaw_ratio: float) -> Gains:
        """These gains with the yaw loop's bandwidth ``yaw_ratio`` times that of roll and pitch (:func:`yaw_scaled`):
        the yaw column of K_p, K_d, K_i is the roll column times r^2, r, r^3; the position gains are unchanged.

        Parameters
        ----------
        yaw_ratio : float
            r [-], in (0, 10]; 1 returns these gains (the same object).

        Returns
        -------
        Gains
        """
        r = check_yaw_ratio(yaw_ratio)
        if r == 1.0:
            return self
        kp, ki, kd, kpp, kdp = (np.array(g, dtype=float) for g in self.full(self.batch_size))  # writable copies
        for g, p in ((kp, 2), (ki, 3), (kd, 1)):
            g[:, 2] = g[:, 0] * r ** p
        return Gains(kp, ki, kd, kpp, kdp)

    def as_dict(self) -> dict:
        """The gains as plain lists by name (for JSON)."""
        return {n: np.asarray(getattr(self, n)).tolist() for n in _GAIN_NAMES}


class ControllerState(NamedTuple):
    """What the controller hands a kernel (:meth:`Controller.kernel_state`), in the kernels' terms.

    gains : (kp, ki, kd, kp_pos, kd_pos), each (B, 3) C-contiguous
    xi : (B, 3) [rad s] the integral state, the controller's own array (a kernel advances it in place)
    last_w : (B, n) [rad/s] the previous tick's rotor speeds (the reaction allocation's servo model), the
        controller's own array (a kernel advances it in place)
    compensation : (B,) int64 kernel codes of the compensations (``COMPENSATION_ID``; -1 a user callable)
    actuator : the allocation constants (:meth:`Controller.actuator_constants`)
    lo, hi, limit : the rotor speed limits [rad/s] and whether they apply
    """

    gains: tuple
    xi: np.ndarray
    last_w: np.ndarray
    compensation: np.ndarray
    actuator: tuple
    lo: float
    hi: float
    limit: bool


@dataclass(frozen=True)
class ControlOutput:
    """One tick's output.

    Parameters
    ----------
    rotor_speeds : ndarray, shape (B, n)
        Commanded rotor speeds [rad/s].
    e_eta : ndarray, shape (B, 3)
        Attitude error e = eta_d - eta [rad].
    clipped : ndarray of bool, shape (B,)
        Whether a speed limit (or a negative w^2) clipped the command.
    """

    rotor_speeds: np.ndarray
    e_eta: np.ndarray
    clipped: np.ndarray


# ----------------------------------------------------------- batch wrappers
@njit(cache=True, error_model="numpy")
def _command_b(q: np.ndarray, ref: np.ndarray, kp_pos: np.ndarray, kd_pos: np.ndarray, mass: float, g: float,
               ax: np.ndarray) -> np.ndarray:
    out = np.empty((q.shape[0], DA_SIZE))
    axt = (ax[0], ax[1], ax[2])
    for b in range(q.shape[0]):
        # the kernel takes the axes as a tuple of ints (as every kernel does)
        _pack_desired_k(_command_k(q[b], ref[b], kp_pos[b], kd_pos[b], mass, g, axt), out[b])
    return out


@njit(cache=True, error_model="numpy")
def _control_b(q: np.ndarray, ref: np.ndarray, cs: ControllerState, h: float, veh: VehicleArrays, ax: np.ndarray,
               w_out: np.ndarray, e_out: np.ndarray, v_out: np.ndarray, T_out: np.ndarray,
               clipped: np.ndarray) -> None:
    """:func:`fbl.kernels.control._control_k` for every member of the batch: measured states ``q`` (B, 12) against
    the packed references ``ref`` (B, 18), the controller's hand-over ``cs`` (:class:`ControllerState`: its gains,
    integral state and previous rotor speeds, advanced in place, compensation codes, allocation constants, speed
    limits), control period ``h`` [s], vehicle ``veh``, Euler axes ``ax`` (3,); writes the rotor speeds ``w_out``
    (B, n) [rad/s], the attitude errors ``e_out`` (B, 3) [rad], the PID outputs ``v_out`` (B, 3) [rad/s^2], the
    thrusts ``T_out`` (B,) [N] and ``clipped`` (B,)."""
    axt = (ax[0], ax[1], ax[2])
    kp, ki, kd, kp_pos, kd_pos = cs.gains
    xi, last_w, comp = cs.xi, cs.last_w, cs.compensation
    mass, g, J, A_pinv, j_r, dirs = veh.mass, veh.gravity, veh.J, veh.A_pinv, veh.j_r, veh.dirs
    lo, hi, limit, act = cs.lo, cs.hi, cs.limit, cs.actuator
    for b in range(q.shape[0]):
        T_out[b], clipped[b] = _control_k(q[b], ref[b], kp[b], ki[b], kd[b], kp_pos[b], kd_pos[b], xi[b],
                                          last_w[b], comp[b], h, mass, g, J, A_pinv, j_r, dirs, axt, lo, hi,
                                          limit, act, w_out[b], e_out[b], v_out[b])


class Controller:
    """The PID + dynamic-inversion controller for a batch of B vehicles.

    Parameters
    ----------
    vehicle : Vehicle
        The compensation model and allocation read this object.
    gains : Gains
    compensation : str, callable, or a sequence of B of them
        ``el``, ``cel``, ``inertia`` or a user callable (see
        :mod:`fbl.control.compensation`).
    sequence : str
        Euler sequence of eta.
    rate : float
        Control rate [Hz]; the output is held between ticks.
    speed_limits : (w_min, w_max) or None
        Rotor speed limits [rad/s]; None (default) takes ``(0, vehicle.max_rotor_speed)``
        where the vehicle has a maximum, else leaves the speeds unclipped (except that a
        negative ``w^2`` becomes 0, which is counted as clipping).
    allocation : {"auto", "static", "reaction", "reaction-yaw-lag", "reaction-lag", "static-lag"}
        ``static``: ``w^2 = A^+ [T, M]``, the paper's inversion (exact on a plant without rotor
        dynamics).  ``reaction``: the yaw row also inverts the rotors' reaction torque
        ``-J_r sum_i d_i dw_i/dt`` (see :func:`fbl.kernels.control._allocate_k`), the motor lag left as it is (as a
        flight stack leaves it); the right inversion for a plant whose rotors carry momentum (the MuJoCo plant,
        ``analytic-rotors``) and an ideal motor.  ``reaction-lag``, ``static-lag``: also invert the motor lag on
        every row (a lead of gain about ``1 / (1 - (tau_m / h)(1 - exp(-h / tau_m)))``, 3-70 for 5-72 ms at 1 kHz).
        ``reaction-yaw-lag``: the lag inverted on the yaw row only (an ablation: fbl's ``reaction`` before issue
        28).  ``auto`` (default): decided by :meth:`match_plant` (which :func:`fbl.sim.closed_loop.fly` calls):
        ``reaction`` on a plant with a rotor servo (``plant.rotor_time_constant > 0``) when the vehicle has
        J_r > 0, else ``static``.
    rotor_time_constant : float or None
        tau_r [s], the time constant with which the plant's rotor momentum follows a speed command;
        None: the plant's (:meth:`match_plant`), before that ``vehicle.motor_time_constant`` (0: at once).
        Used by every allocation but ``static`` (the servo model).
    """

    def __init__(self, vehicle: Vehicle, gains: Gains | None = None,
                 compensation: str | Compensation | Sequence[str | Compensation] = "cel",
                 sequence: str = kin.DEFAULT_SEQUENCE, rate: float = 1000.0,
                 speed_limits: tuple[float, float] | None = None, allocation: str = "auto",
                 rotor_time_constant: float | None = None) -> None:
        self.vehicle = vehicle
        self.gains = gains if gains is not None else Gains()
        self.sequence = kin.check_sequence(sequence)
        self._ax = kin.axes(self.sequence)
        rate = float(check_finite("rate", rate))
        if rate <= 0:
            raise ParameterError("rate", rate, "a control rate > 0 Hz")
        self.rate = rate
        self.period = 1.0 / rate
        if speed_limits is not None:
            lo, hi = (float(x) for x in check_finite("speed_limits", speed_limits))
            if not 0 <= lo < hi:
                raise ParameterError("speed_limits", speed_limits, "0 <= w_min < w_max [rad/s]")
            speed_limits = (lo, hi)
        elif vehicle.max_rotor_speed is not None:
            speed_limits = (0.0, vehicle.max_rotor_speed)
        self.speed_limits = speed_limits
        if allocation not in ("auto", *ALLOCATIONS):
            raise ParameterError("allocation", allocation, "one of auto, " + ", ".join(ALLOCATIONS))
        self.allocation = allocation
        if rotor_time_constant is not None:
            rotor_time_constant = float(check_finite("rotor_time_constant", rotor_time_constant))
            if rotor_time_constant < 0:
                raise ParameterError("rotor_time_constant", rotor_time_constant, "a time constant >= 0 s")
        self._tau_r_given = rotor_time_constant
        self.allocation_mode = "static" if allocation == "auto" else allocation
        self.rotor_time_constant = vehicle.motor_time_constant if rotor_time_constant is None else rotor_time_constant
        if isinstance(compensation, str) or callable(compensation):
            comps = [compensation]
        elif isinstance(compensation, (list, tuple)):
            comps = list(compensation)
        else:
            raise ParameterError("compensation", compensation,
                                 "a name (el, cel, inertia), a callable(ctx, v) -> M, or a list of them")
        comps = [canonical_name(c) if isinstance(c, str) else c for c in comps]  # "none" -> "inertia"
        fns = [resolve(c) for c in comps]
        if any(f is COMPENSATIONS[CompensationName.EL.value] for f in fns):
            kin.check_body_axis(self.sequence, "the literature E-L compensation")
        self.batch_size = max(self.gains.batch_size, len(comps))
        if len(comps) not in (1, self.batch_size) or self.gains.batch_size not in (1, self.batch_size):
            raise ParameterError("compensation", [str(c) for c in comps],
                                 f"1 or {self.batch_size} entries (the batch size of the gains)")
        if len(comps) == 1:
            comps, fns = comps * self.batch_size, fns * self.batch_size
        self.compensation_names = [c if isinstance(c, str) else getattr(c, "__name__", "custom") for c in comps]
        self._fns = fns
        self._comp_id = np.array([COMPENSATION_ID.get(c, -1) if isinstance(c, str) else -1 for c in comps],
                                 dtype=np.int64)
        # writable copies: a read-only broadcast view would make numba compile the kernels a second time
        self._full_gains = tuple(np.array(g, dtype=float, order="C") for g in self.gains.full(self.batch_size))
        self._act = self.actuator_constants()
        self.reset()

    def match_plant(self, plant: object) -> None:
        """Invert the actuator ``plant`` has: resolve ``allocation="auto"`` and take its rotor servo's tau_r.

        A plant says it has rotor dynamics by a ``rotor_time_constant`` [s] > 0 (the MuJoCo plant with
        spinning rotors, :class:`plants.rotors.RotorPlant`).  Called by :func:`fbl.sim.closed_loop.fly`.

        Parameters
        ----------
        plant : object
            The plant to be flown (any :class:`plants.base.Plant`; read, not changed).
        """
        tau_p = float(getattr(plant, "rotor_time_constant", 0.0) or 0.0)
        if self.allocation == "auto":
            self.allocation_mode = resolve_allocation("auto", tau_p > 0, self.vehicle.rotor_inertia)
        if self._tau_r_given is None and tau_p > 0:
            self.rotor_time_constant = tau_p
        self._act = self.actuator_constants()

    def actuator_constants(self) -> tuple[int, float, float, float, float]:
        """``(mode, a_r, gamma, b, k_m)`` of the allocation kernel :func:`fbl.kernels.control._allocate_k`.

        ``a_r = exp(-h / tau_r)`` (0 for tau_r = 0), ``gamma = 1 - (tau_m / h)(1 - exp(-h / tau_m))``
        (1 for an ideal motor, tau_m = ``vehicle.motor_time_constant``) for the allocations that invert the lag
        (:data:`LAG_ALLOCATIONS`), else 1, ``b = J_r (1 - a_r) / (2 h k_m)``.
        """
        veh, h = self.vehicle, self.period
        tau_r, tau_m = self.rotor_time_constant, veh.motor_time_constant
        a_r = float(np.exp(-h / tau_r)) if tau_r > 0 else 0.0
        lag = self.allocation_mode in LAG_ALLOCATIONS
        gam = float(1.0 - (tau_m / h) * -np.expm1(-h / tau_m)) if (tau_m > 0 and lag) else 1.0
        b = veh.rotor_inertia * (1.0 - a_r) / (2.0 * h * veh.k_m)
        return (ALLOCATIONS.index(self.allocation_mode), a_r, gam, float(b), float(veh.k_m))

    def reset(self, xi: np.ndarray | None = None, last_rotor_speeds: np.ndarray | None = None) -> None:
        """Zero (or set) the integral state xi and set the previous tick's rotor speeds.

        Parameters
        ----------
        xi : ndarray, shape (B, 3), optional
            Integral of the attitude error [rad s]; None: zeros.
        last_rotor_speeds : ndarray, shape (B, n), optional
            The previous tick's rotor speeds [rad/s], which the gyroscopic term and the reaction allocation's
            servo model start from; None: hover.
        """
        B = self.batch_size
        self.xi = np.zeros((B, 3)) if xi is None else np.array(np.broadcast_to(xi, (B, 3)), dtype=float, order="C")
        if last_rotor_speeds is None:
            self._last_w = np.tile(self.vehicle.hover_speeds(), (B, 1))
        else:
            self._last_w = np.array(np.broadcast_to(last_rotor_speeds, (B, self.vehicle.n_rotors)), dtype=float,
                                    order="C")

    @property
    def compensation_ids(self) -> np.ndarray:
        """(B,) int64: each member's compensation as its kernel code (``COMPENSATION_ID``), -1 for a user callable
        (which only the step-by-step loop can fly)."""
        return self._comp_id

    def kernel_state(self) -> ControllerState:
        """Gains, integral state, previous rotor speeds, compensation codes, allocation constants and speed limits
        as the kernels take them (:class:`ControllerState`).  ``xi`` and ``last_w`` are the controller's own
        arrays: a kernel that advances them in place (the fused loop) leaves the controller where it stopped."""
        lo, hi = self.speed_limits if self.speed_limits is not None else (0.0, np.inf)
        return ControllerState(self._full_gains, self.xi, self._last_w, self._comp_id, self._act, float(lo),
                               float(hi), self.speed_limits is not None)

    def keep(self, index: np.ndarray) -> None:
        """Keep only the batch members ``index`` (diverged runs are dropped from a batched flight).

        Parameters
        ----------
        index : ndarray of int or bool
            Members to keep (numpy indexing of the batch axis).
        """
        index = np.asarray(index, dtype=np.int64)
        self.gains = Gains(*(g[index] for g in self._full_gains))
        self._full_gains = tuple(np.ascontiguousarray(g[index]) for g in self._full_gains)
        self._fns = [self._fns[i] for i in index]
        self.compensation_names = [self.compensation_names[i] for i in index]
        self._comp_id = self._comp_id[index]
        self.xi = np.ascontiguousarray(self.xi[index])
        self._last_w = np.ascontiguousarray(self._last_w[index])
        self.batch_size = int(index.size)

    def command(self, q: np.ndarray, ref: Reference) -> DesiredAttitude:
        """Outer loop: thrust and desired attitude with its derivatives for state q (no state change).

        Parameters
        ----------
        q : ndarray, shape (B, 12)
            Measured generalized state [p, p_dot, eta, eta_dot] (m, m/s, rad, rad/s).
        ref : Reference
            The reference at this tick (batch B or 1; :class:`trajectories.reference.Reference`).

        Returns
        -------
        DesiredAttitude
        """
        veh = self.vehicle
        _, _, _, kp_pos, kd_pos = self._full_gains
        packed = _command_b(np.ascontiguousarray(q, dtype=float), ref.broadcast(self.batch_size).packed(),
                            kp_pos, kd_pos, veh.mass, veh.gravity, self._ax)
        return DesiredAttitude.unpack(packed)

    def attitude_error(self, q: np.ndarray, ref: Reference) -> np.ndarray:
        """e = eta_d - eta [rad] without advancing the controller's state.

        Parameters
        ----------
        q, ref
            As for :meth:`command`.

        Returns
        -------
        ndarray, shape (B, 3)
        """
        return kin.wrap_angle(self.command(q, ref).eta - q[:, Q_ETA])

    def update(self, q: np.ndarray, ref: Reference) -> ControlOutput:
        """One control tick for state q and reference ``ref``: outer loop, attitude PID, inversion, allocation.

        Advances the integral state xi by one tick of 1 / ``rate``.

        Parameters
        ----------
        q, ref
            As for :meth:`command`: the measured generalized state (B, 12) and the reference at this tick.

        Returns
        -------
        ControlOutput
        """
        veh = self.vehicle
        B = self.batch_size
        q = np.ascontiguousarray(q, dtype=float)
        n = veh.n_rotors
        w = np.empty((B, n))
        e = np.empty((B, 3))
        v = np.empty((B, 3))
        T = np.empty(B)
        clipped = np.zeros(B, dtype=np.bool_)
        _control_b(q, ref.broadcast(B).packed(), self.kernel_state(), self.period, veh.kernel_arrays(), self._ax, w,
                   e, v, T, clipped)
        custom = np.flatnonzero(self._comp_id < 0)
        if custom.size:
            self._custom(q, custom, v, T, w, clipped)
        return ControlOutput(w, e, clipped)

    def _custom(self, q: np.ndarray, idx: np.ndarray, v: np.ndarray, T: np.ndarray, w: np.ndarray,
                clipped: np.ndarray) -> None:
        veh = self.vehicle
        ctx_all = CompensationInputs.build(veh, self.sequence, q[idx, Q_ETA], q[idx, Q_ETA_DOT],
                                           veh.rotor_momentum(self._last_w[idx]))
        groups: dict[int, list[int]] = {}
        for j, i in enumerate(idx):
            groups.setdefault(id(self._fns[i]), []).append(j)
        M = np.empty((idx.size, 3))
        for js in groups.values():
            js_arr = np.array(js)
            fn = self._fns[idx[js_arr[0]]]
            sub = ctx_all.take(js_arr)
            name = self.compensation_names[idx[js_arr[0]]]
            valid = f"a callable(ctx, v) returning torques M of shape ({js_arr.size}, 3) [N m], one row per member"
            try:
                got = np.asarray(fn(sub, v[idx[js_arr]]), dtype=float)
            except (TypeError, ValueError) as exc:
                raise ParameterError("compensation", name, valid, f"its result is not an array of numbers: {exc}") \
                    from None
            if got.shape != (js_arr.size, 3):
                raise ParameterError("compensation", name, valid, f"it returned shape {got.shape}")
            M[js_arr] = got
        if not np.all(np.isfinite(M)):
            bad = idx[~np.all(np.isfinite(M), axis=1)][0]
            raise ParameterError("compensation", self.compensation_names[bad],
                                 "a callable returning finite torques (B, 3) [N m]")
        lo, hi = self.speed_limits if self.speed_limits is not None else (0.0, np.inf)
        s, w_c, clip_c = np.ascontiguousarray(self._last_w[idx]), np.empty((idx.size, veh.n_rotors)), np.empty(
            idx.size, np.bool_)
        k = veh.kernel_arrays()
        _allocate_b(np.ascontiguousarray(T[idx]), np.ascontiguousarray(M), k.A_pinv, k.dirs, lo, hi,
                    self.speed_limits is not None, self._act, s, w_c, clip_c)
        w[idx], clipped[idx], self._last_w[idx] = w_c, clip_c, s
