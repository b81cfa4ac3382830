"""Stability margins of the attitude loop broken at the body-torque input, predicted and simulated.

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

**Simulated.**  :class:`TorqueModifier` is a compensation wrapper that scales
the commanded torque per channel about its equilibrium value and delays it by
whole ticks (fractional delays: run the controller faster); :class:`DelayedPlant`
delays the rotor-speed commands (an output delay of the whole controller).
:func:`simulated_margins` bisects, all channels and compensations in one batch
per round (:func:`batched_bisection`), the gain and delay at which the growth-rate
detector (:mod:`fbl.sim.stability`) calls the loop unstable.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import control as ct
import numpy as np

from fbl.analysis.bisection import bisect, bisect_batched
from fbl.analysis.boundary import MIN_KI_FRACTION
from fbl.control.compensation import Compensation, CompensationInputs, resolve
from fbl.control.controller import Controller, ControlOutput, Gains
from fbl.dynamics import kinematics as kin
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import FblError, ParameterError, check_finite
from fbl.sim.closed_loop import FlightResult, fly, initial_state
from fbl.sim.stability import DetectorSettings
from trajectories.reference import Reference, Trajectory

__all__ = [
    "CHANNELS",
    "TorqueModifier",
    "PerturbedController",
    "StackedController",
    "StackedPlant",
    "DelayedPlant",
    "TorqueLoop",
    "torque_loop",
    "linearized_boundary",
    "loop_margins",
    "disk_margin",
    "Margins",
    "margins",
    "batched_bisection",
    "simulated_margins",
]

#: The torque channels (body axes): roll = M_x, pitch = M_y, yaw = M_z.
CHANNELS = ("roll", "pitch", "yaw")


def _channel_index(channel: str | int) -> int:
    if isinstance(channel, (int, np.integer)) and 0 <= int(channel) < 3:
        return int(channel)
    if channel in CHANNELS:
        return CHANNELS.index(channel)
    raise ParameterError("channel", channel, "one of roll, pitch, yaw (M_x, M_y, M_z) or 0, 1, 2")


# ----------------------------------------------------------------------------- perturbations
class TorqueModifier:
    """A compensation wrapper that perturbs the commanded body torque (batch-first).

    ``M_out[k] = about + gain * (M[k - delay] - about) + offset`` per member and channel, where
    M is the wrapped compensation's torque [N m] (eq. 12 for ``el``, eq. 32 for ``cel``).

    Parameters
    ----------
    compensation : name, callable or a list of B of them
        The compensation(s) wrapped (see :mod:`fbl.control.compensation`).
    batch_size : int
        B, the number of vehicles it serves (all of them: it must be the only compensation of its controller).
    gain : scalar, (3,) or (B, 3)
        Factor on the torque deviation from ``about`` (1: unchanged).
    delay : int, (3,) or (B, 3) ints
        Pure delay [ticks] of each torque channel (0: none).  Before ``delay`` ticks have
        passed, the first torque computed stands in for the missing past (a constant history).
    about : (3,) or (B, 3) [N m]
        The torque the gain scales about (the equilibrium torque: 0 at hover).
    offset : (B, 3) [N m]
        Added after the gain (the torque input d of :func:`torque_loop`).

    ``last_torque`` holds the wrapped compensation's M of the last tick (before gain, delay, offset).
    Use it through :class:`PerturbedController`, which keeps its members in step with the controller's.
    """

    def __init__(self, compensation: str | Compensation | Sequence[str | Compensation], batch_size: int,
                 gain: float | np.ndarray = 1.0, delay: int | np.ndarray = 0,
                 about: np.ndarray | None = None, offset: np.ndarray | None = None) -> None:
        if not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ParameterError("batch_size", batch_size, "an integer >= 1")
        B = int(batch_size)
        comps = list(compensation) if isinstance(compensation, (list, tuple)) else [compensation]
        if len(comps) not in (1, B):
            raise ParameterError("compensation", comps, f"1 or {B} compensations")
        comps = comps * B if len(comps) == 1 else comps
        self._bases = [resolve(c) for c in comps]
        self._group()
        self.names = [_comp_name(c) for c in comps]
        self.__name__ = "torque-modified " + "/".join(sorted(set(self.names)))
        self.gain = self._per_member("gain", gain, B, float)
        delay_arr = np.asarray(delay)
        if not np.all(np.isfinite(delay_arr)) or np.any(delay_arr < 0) or np.any(delay_arr != np.round(delay_arr)):
            raise ParameterError("delay", delay, "whole ticks >= 0 (run the controller faster for finer delays)")
        self.delay = self._per_member("delay", delay_arr.astype(np.int64), B, np.int64)
        self.about = self._per_member("about", 0.0 if about is None else about, B, float)
        self.offset = self._per_member("offset", 0.0 if offset is None else offset, B, float)
        self.batch_size = B
        self.last_torque = np.zeros((B, 3))
        self.reset()

    @staticmethod
    def _per_member(name: str, value: object, B: int, dtype: type) -> np.ndarray:
        arr = np.asarray(check_finite(name, value), dtype=dtype)
        try:
            return np.array(np.broadcast_to(arr if arr.ndim != 1 or arr.size == 3 else arr[:, None], (B, 3)),
                            dtype=dtype)
        except ValueError as exc:
            raise ParameterError(name, np.shape(value), f"a scalar, (3,), ({B},) or ({B}, 3)") from exc

    def _group(self) -> None:
        """The members of each distinct compensation (index arrays), found once, not at every tick."""
        groups: dict[int, list[int]] = {}
        for j, fn in enumerate(self._bases):
            groups.setdefault(id(fn), []).append(j)
        self._groups = [np.array(js) for js in groups.values()]

    def reset(self) -> None:
        """Forget the torque history (a new flight)."""
        depth = int(self.delay.max()) + 1
        self._history = np.zeros((depth, self.batch_size, 3))
        self._filled = False
        self._k = 0

    def keep(self, index: np.ndarray) -> None:
        """Go on with only the members ``index`` (as :meth:`fbl.control.controller.Controller.keep`).

        Parameters
        ----------
        index : ndarray of int
            Positions in the current batch to keep.
        """
        index = np.asarray(index, dtype=np.int64)
        self._bases = [self._bases[i] for i in index]
        self._group()
        self.names = [self.names[i] for i in index]
        for f in ("gain", "delay", "about", "offset", "last_torque"):
            setattr(self, f, np.ascontiguousarray(getattr(self, f)[index]))
        self._history = np.ascontiguousarray(self._history[:, index])
        self.batch_size = int(index.size)

    def __call__(self, ctx: CompensationInputs, v: np.ndarray) -> np.ndarray:
        B = v.shape[0]
        if B != self.batch_size:
            raise FblError(f"TorqueModifier serves {self.batch_size} members but was called with {B}: "
                           "use it as the only compensation of a PerturbedController")
        M = np.empty((B, 3))
        for idx in self._groups:
            M[idx] = self._bases[idx[0]](ctx.take(idx) if idx.size != B else ctx, v[idx])
        self.last_torque = M
        depth = self._history.shape[0]
        if not self._filled:
            self._history[:] = M
            self._filled = True
        self._history[self._k % depth] = M
        past = self._history[(self._k - self.delay) % depth, np.arange(B)[:, None], np.arange(3)[None, :]]
        self._k += 1
        return self.about + self.gain * (past - self.about) + self.offset


class PerturbedController(Controller):
    """A :class:`~fbl.control.controller.Controller` whose commanded torque goes through a :class:`TorqueModifier`.

    ``PerturbedController(vehicle, gains, modifier, sequence, rate)``; the modifier's members
    follow the controller's when a flight drops diverged runs (:meth:`keep`) or starts again (:meth:`reset`).
    The controller runs its Python compensation path (the torque kernels are not changed).

    Parameters
    ----------
    vehicle : Vehicle
        The controller's model of the vehicle.
    gains : Gains or None
        Batch B (None: the defaults).
    modifier : TorqueModifier
        Wraps the compensation and perturbs its torque; batch B.
    sequence : str, default "ZYX"
        Euler sequence of eta.
    rate : float, default 1000
        Control rate [Hz].
    speed_limits : tuple of 2 float, optional
        Rotor speed limits [rad/s] (see :class:`fbl.control.controller.Controller`).
    """

    def __init__(self, vehicle: Vehicle, gains: Gains | None, modifier: TorqueModifier,
                 sequence: str = kin.DEFAULT_SEQUENCE, rate: float = 1000.0,
                 speed_limits: tuple[float, float] | None = None) -> None:
        if not isinstance(modifier, TorqueModifier):
            raise ParameterError("modifier", modifier, "a TorqueModifier")
        self.modifier = modifier
        super().__init__(vehicle, gains, modifier, sequence, rate, speed_limits)
        if self.batch_size != modifier.batch_size:
            raise ParameterError("modifier.batch_size", modifier.batch_size,
                                 f"{self.batch_size}, the batch size of the gains")

    def reset(self, xi: np.ndarray | None = None) -> None:
        """Zero (or set) the integral state and restart the modifier.

        Parameters
        ----------
        xi : ndarray, shape (B, 3), optional
            Integral of the attitude error [rad s]; None: zeros.
        """
        super().reset(xi)
        if hasattr(self, "modifier"):
            self.modifier.reset()

    def keep(self, index: np.ndarray) -> None:
        """Keep only the members ``index``, in the controller and the modifier.

        Parameters
        ----------
        index : ndarray of int
            Positions in the current batch to keep.
        """
        super().keep(index)
        self.modifier.keep(index)


class StackedController:
    """Several controllers flown as one batch: members ``[0, n_0)`` by the first, the next ``n_1`` by the second...

    Each may have its own vehicle model (a controller whose model of the vehicle is wrong
    while the plant is the true one), gains and compensation.  Implements what
    :func:`fbl.sim.closed_loop.fly` needs of a controller (fly it with ``fused=False``).

    Parameters
    ----------
    controllers : sequence of Controller
        The blocks, in batch order; they share the first one's sequence and rate.
    """

    def __init__(self, controllers: Sequence[Controller]) -> None:
        if not controllers:
            raise ParameterError("controllers", controllers, "at least one Controller")
        rates = {c.rate for c in controllers}
        seqs = {c.sequence for c in controllers}
        if len(rates) != 1 or len(seqs) != 1:
            raise ParameterError("controllers", (sorted(rates), sorted(seqs)), "one control rate and one sequence")
        self.controllers = list(controllers)
        self.vehicle = self.controllers[0].vehicle
        self.sequence = self.controllers[0].sequence
        self.rate = self.controllers[0].rate
        self.period = self.controllers[0].period
        self._owner = np.concatenate([np.full(c.batch_size, i) for i, c in enumerate(self.controllers)])
        self.compensation_ids = -np.ones(self._owner.size, dtype=np.int64)  # never the fused engine

    @property
    def batch_size(self) -> int:
        """Total members B (the blocks' batch sizes summed)."""
        return int(self._owner.size)

    def _groups(self):
        for i, c in enumerate(self.controllers):
            idx = np.flatnonzero(self._owner == i)
            if idx.size:
                yield c, idx

    def reset(self, xi: np.ndarray | None = None) -> None:
        """Reset every block (:meth:`fbl.control.controller.Controller.reset`).

        Parameters
        ----------
        xi : ndarray, shape (B, 3), optional
            Integral of the attitude error [rad s]; None: zeros.
        """
        for c, idx in self._groups():
            c.reset(None if xi is None else np.broadcast_to(xi, (self.batch_size, 3))[idx])

    def update(self, q: np.ndarray, ref: Reference) -> ControlOutput:
        """One control tick of every block on its members.

        Parameters
        ----------
        q : ndarray, shape (B, 12)
            Measured generalized state.
        ref : Reference
            The reference at this tick.

        Returns
        -------
        ControlOutput
        """
        B = self.batch_size
        ref = ref.broadcast(B)
        w = np.empty((B, self.vehicle.n_rotors))
        e = np.empty((B, 3))
        clipped = np.zeros(B, bool)
        for c, idx in self._groups():
            out = c.update(q[idx], ref.take(idx))
            w[idx], e[idx], clipped[idx] = out.rotor_speeds, out.e_eta, out.clipped
        return ControlOutput(w, e, clipped)

    def attitude_error(self, q: np.ndarray, ref: Reference) -> np.ndarray:
        """e = eta_d - eta [rad] (B, 3) of every block, no state change.

        Parameters
        ----------
        q : ndarray, shape (B, 12)
            Measured generalized state.
        ref : Reference
            The reference at this tick.

        Returns
        -------
        ndarray, shape (B, 3)
        """
        ref = ref.broadcast(self.batch_size)
        e = np.empty((self.batch_size, 3))
        for c, idx in self._groups():
            e[idx] = c.attitude_error(q[idx], ref.take(idx))
        return e

    def match_plant(self, plant: object) -> None:
        """Let each controller invert its own plant's actuator (controllers that can, see ``Controller.match_plant``):
        a :class:`StackedPlant` (also inside a :class:`DelayedPlant`) with the same blocks pairs them one to one.

        Parameters
        ----------
        plant : object
            The plant to be flown.
        """
        inner = getattr(plant, "plant", plant)
        pair = isinstance(inner, StackedPlant) and [p.batch_size for p in inner.plants] == \
            [c.batch_size for c in self.controllers]
        for i, c in enumerate(self.controllers):
            if hasattr(c, "match_plant"):
                c.match_plant(inner.plants[i] if pair else plant)

    def keep(self, index: np.ndarray) -> None:
        """Keep only the members ``index`` (each block keeps its own).

        Parameters
        ----------
        index : ndarray of int
            Positions in the current batch to keep.
        """
        index = np.asarray(index, dtype=np.int64)
        owner = self._owner[index]
        for i, (c, idx) in enumerate(list(self._groups_all())):
            local = np.searchsorted(idx, index[owner == i])
            if local.size:  # a controller whose members all stopped is left as it is (nothing refers to it)
                c.keep(local)
        self._owner = owner

    def _groups_all(self):
        for i, c in enumerate(self.controllers):
            yield c, np.flatnonzero(self._owner == i)


class StackedPlant:
    """Several plants stepped as one batch: members in blocks, the first ``plants[0].batch_size`` by the
    first plant and so on (as :class:`StackedController`); each may be built from its own vehicle or kind.
    ``rotor_time_constant`` is the largest of the plants' (a :class:`StackedController` pairs its
    controllers with these plants one to one instead, when their blocks agree).

    Parameters
    ----------
    plants : sequence of Plant
        The blocks, in batch order.
    """

    def __init__(self, plants: Sequence) -> None:
        self.plants = list(plants)
        self.vehicle = self.plants[0].vehicle
        self.sequence = self.plants[0].sequence
        steps = {getattr(p, "plant_step", None) for p in self.plants}
        if len(steps) == 1 and None not in steps:
            self.plant_step = steps.pop()
        taus = {float(getattr(p, "rotor_time_constant", 0.0) or 0.0) for p in self.plants}
        self.rotor_time_constant = max(taus)
        self._owner = np.concatenate([np.full(p.batch_size, i) for i, p in enumerate(self.plants)])

    @property
    def batch_size(self) -> int:
        """Number of vehicles B."""
        return int(self._owner.size)

    @property
    def time(self) -> float:
        """Simulated time [s] since :meth:`reset` (the first block's)."""
        return self.plants[0].time

    def _groups(self):
        for i, p in enumerate(self.plants):
            yield p, np.flatnonzero(self._owner == i)

    def reset(self, q0: np.ndarray) -> None:
        """Set every member's state and the time to 0 (:meth:`plants.base.Plant.reset`).

        Parameters
        ----------
        q0 : ndarray, shape (B, 12)
            Generalized state [p, p_dot, eta, eta_dot] of every member; the time is set to 0.
        """
        q0 = np.broadcast_to(q0, (self.batch_size, 12))
        for p, idx in self._groups():
            p.reset(q0[idx])

    def step(self, rotor_speeds: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` holding the commands (:meth:`plants.base.Plant.step`).

        Parameters
        ----------
        rotor_speeds : ndarray, shape (B, n)
            Rotor-speed commands [rad/s], held over the step.
        dt : float
            The interval to advance [s] (a control period: a whole number of plant steps).
        """
        for p, idx in self._groups():
            if idx.size:
                p.step(rotor_speeds[idx], dt)

    def observe(self) -> np.ndarray:
        """The generalized state q (B, 12) (:meth:`plants.base.Plant.observe`)."""
        q = np.empty((self.batch_size, 12))
        for p, idx in self._groups():
            if idx.size:
                q[idx] = p.observe()
        return q

    def keep(self, index: np.ndarray) -> None:
        """Go on with only the members ``index``; ``batch_size`` shrinks.

        Parameters
        ----------
        index : ndarray of int
            Positions in the current batch to keep.
        """
        index = np.asarray(index, dtype=np.int64)
        owner = self._owner[index]
        for i, (p, idx) in enumerate(list(self._groups())):
            local = np.searchsorted(idx, index[owner == i])
            if local.size:  # a plant whose members all stopped is no longer stepped (some refuse an empty batch)
                p.keep(local)
        self._owner = owner


class DelayedPlant:
    """A plant whose rotor-speed commands arrive ``ticks`` control periods late (an output delay).

    ``ticks`` (int or (B,) ints): whole control ticks per member.  Before that many
    commands have been given, the first one stands in for the missing past.  Wraps any
    :class:`plants.base.Plant`; the wrapped plant is ``plant``.

    Parameters
    ----------
    plant : Plant
        The wrapped plant.
    ticks : int or ndarray of int, shape (B,)
        Delay in whole control ticks, >= 0.
    """

    def __init__(self, plant, ticks: int | np.ndarray) -> None:
        t = np.asarray(ticks)
        if not np.all(np.isfinite(t)) or np.any(t < 0) or np.any(t != np.round(t)):
            raise ParameterError("ticks", ticks, "whole control ticks >= 0")
        self.plant = plant
        self.ticks = np.array(np.broadcast_to(t.astype(np.int64), (plant.batch_size,)))
        self.vehicle, self.sequence = plant.vehicle, plant.sequence
        self._reset_history()

    def _reset_history(self) -> None:
        self._history = np.zeros((int(self.ticks.max()) + 1, self.plant.batch_size, self.vehicle.n_rotors))
        self._k = 0

    @property
    def batch_size(self) -> int:
        """Number of vehicles B."""
        return self.plant.batch_size

    @property
    def time(self) -> float:
        """Simulated time [s] since :meth:`reset` (the wrapped plant's)."""
        return self.plant.time

    def __getattr__(self, name: str):
        """Anything else the wrapped plant says about itself (``rotor_time_constant``, ``plant_step`` ...)."""
        if name == "plant":
            raise AttributeError(name)
        return getattr(self.plant, name)

    def reset(self, q0: np.ndarray) -> None:
        """Set every member's state and the time to 0 (:meth:`plants.base.Plant.reset`).

        Parameters
        ----------
        q0 : ndarray, shape (B, 12)
            Generalized state [p, p_dot, eta, eta_dot] of every member; the time is set to 0.
        """
        self.plant.reset(q0)
        self._reset_history()

    def step(self, rotor_speeds: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` holding the commands (:meth:`plants.base.Plant.step`).

        Parameters
        ----------
        rotor_speeds : ndarray, shape (B, n)
            Rotor-speed commands [rad/s], held over the step.
        dt : float
            The interval to advance [s] (a control period: a whole number of plant steps).
        """
        depth = self._history.shape[0]
        if self._k == 0:
            self._history[:] = rotor_speeds
        self._history[self._k % depth] = rotor_speeds
        past = self._history[(self._k - self.ticks) % depth, np.arange(self.batch_size)]
        self._k += 1
        self.plant.step(past, dt)

    def observe(self) -> np.ndarray:
        """The generalized state q (B, 12) (:meth:`plants.base.Plant.observe`)."""
        return self.plant.observe()

    def keep(self, index: np.ndarray) -> None:
        """Go on with only the members ``index``; ``batch_size`` shrinks.

        Parameters
        ----------
        index : ndarray of int
            Positions in the current batch to keep.
        """
        index = np.asarray(index, dtype=np.int64)
        self.plant.keep(index)
        self.ticks = self.ticks[index]
        self._history = np.ascontiguousarray(self._history[:, index])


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
        i = _channel_index(channel)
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
        i = _channel_index(channel)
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
        chans = range(3) if channel is None else [_channel_index(channel)]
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


def _comp_name(comp: str | Compensation) -> str:
    return comp if isinstance(comp, str) else getattr(comp, "__name__", "custom")


def torque_loop(vehicle: Vehicle, compensation: str | Compensation, gains: Gains, trajectory: Trajectory,
                rate: float = 1000.0, plant_step: float = 1e-3, integrator: str = "rk4",
                sequence: str = kin.DEFAULT_SEQUENCE, eps_torque: float = 1e-6,
                controller_vehicle: Vehicle | None = None, newton_steps: int = 10) -> TorqueLoop:
    """Linearise the sampled closed loop with a torque input and output at its relative equilibrium.

    The fixed point comes from :func:`fbl.analysis.theory.closed_loop_linearization` (Newton on one tick of
    controller + N-E plant); the Jacobians here are central differences of the same tick flown
    through a :class:`TorqueModifier` (the controller's Python compensation path, the same formulas).
    ``eps_torque`` [N m] is the difference step in d (the state steps are those of the theory module).
    ``controller_vehicle``: the vehicle the controller believes in (mass, inertia ...) when it is not
    ``vehicle``, the plant's; the fixed point is then found here by Newton's method (``newton_steps``)
    from the one of the correct model.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (plant and controller model).
    compensation : str or callable
        ``"el"``, ``"cel"``, ``"none"`` or a compensation callable.
    gains : Gains
        One set (B = 1).
    trajectory : Trajectory
        A relative equilibrium (B = 1): :class:`~trajectories.shapes.Hover` or a
        :class:`~trajectories.shapes.Helix` with ``yaw="tangent"``.
    rate : float, default 1000
        Control rate [Hz].
    plant_step : float, default 1e-3
        The analytic plant's integration step [s].
    integrator : str, default "rk4"
        The plant's fixed-step method (:data:`fbl.dynamics.integrators.INTEGRATORS`).
    sequence : str, default "ZYX"
        Euler sequence of eta.
    eps_torque : float, default 1e-6
        Central-difference step in d [N m].
    controller_vehicle : Vehicle, optional
        The controller's model when it is not ``vehicle``.
    newton_steps : int, default 10
        Newton iterations for that model's fixed point.

    Returns
    -------
    TorqueLoop
    """
    from fbl.analysis import theory

    lin = theory.closed_loop_linearization(vehicle, compensation, gains, trajectory, rate, plant_step, integrator,
                                           sequence)
    dim = lin.y_eq.size
    batch = 2 * (dim + 3) + 1
    mod = TorqueModifier(compensation, batch)
    tm = theory.TickMap(vehicle, mod, gains, trajectory, rate, plant_step, integrator, sequence, batch=batch)
    if controller_vehicle is not None:
        tm.controller = Controller(controller_vehicle, tm.controller.gains, mod, tm.seq, rate)

    def tick(Y: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mod.offset = np.array(D, dtype=float)
        F = tm(Y)  # the theory module's tick; the modifier records the commanded torque on the way
        return F, mod.last_torque.copy()

    def jacobians(y: np.ndarray):
        ey = 1e-6 * np.maximum(np.abs(y), 1.0)  # the state steps of fbl.analysis.theory.TickMap.jacobian
        Y = np.repeat(y[None, :], batch, axis=0)
        D = np.zeros((batch, 3))
        idx = np.arange(dim)
        Y[idx, idx] += ey
        Y[dim + idx, idx] -= ey
        j3 = np.arange(3)
        D[2 * dim + j3, j3] += eps_torque
        D[2 * dim + 3 + j3, j3] -= eps_torque
        F, M = tick(Y, D)
        A = ((F[:dim] - F[dim:2 * dim]) / (2 * ey)[:, None]).T
        C = ((M[:dim] - M[dim:2 * dim]) / (2 * ey)[:, None]).T
        Bm = ((F[2 * dim:2 * dim + 3] - F[2 * dim + 3:2 * dim + 6]) / (2 * eps_torque)).T
        return A, Bm, C, F[-1] - y, M[-1].copy()

    y = lin.y_eq.copy()
    A, Bm, C, r, M_eq = jacobians(y)
    if controller_vehicle is not None:
        for _ in range(newton_steps):
            if np.max(np.abs(r)) < 1e-12:
                break
            y = y - np.linalg.solve(A - np.eye(dim), r)
            A, Bm, C, r, M_eq = jacobians(y)
    residual = float(np.max(np.abs(r)))
    if residual > 1e-8:
        raise FblError(f"{_comp_name(compensation)}: no equilibrium of the tick map through the Python compensation "
                       f"path (residual {residual:.3g}); the linearisation would be wrong")
    return TorqueLoop(A, Bm, C, tm.h, y, M_eq, residual)


def linearized_boundary(vehicle: Vehicle, compensation: str, trajectory: Trajectory, kp: float = Gains.kp,
                        kd: float = Gains.kd, kp_pos: float = Gains.kp_pos, kd_pos: float = Gains.kd_pos,
                        rate: float = 1000.0,
                        controller_vehicle: Vehicle | None = None, rtol: float = 1e-4) -> float:
    """Largest stable K_i of :func:`torque_loop` (spectral radius < 1), by bisection: the linear prediction
    of the boundary when the controller's model is ``controller_vehicle`` and the plant ``vehicle``.

    The bracket starts at [0.05, 1.2] K_p K_d and widens both ways (:func:`fbl.analysis.bisection.bisect`:
    the top doubles while stable; the bottom is divided by 4 while unstable, down to ``MIN_KI_FRACTION``
    K_p K_d, where no stable K_i gives 0.0).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (plant and controller model).
    compensation : str
        ``"el"``, ``"cel"`` or ``"none"`` (:mod:`fbl.control.compensation`).
    trajectory : Trajectory
        A relative equilibrium (B = 1): :class:`~trajectories.shapes.Hover` or a
        :class:`~trajectories.shapes.Helix` with ``yaw="tangent"``.
    kp : float, default 400
        Attitude K_p [1/s^2].
    kd : float, default 40
        Attitude K_d [1/s].
    kp_pos : float, default 4
        Position K_p [1/s^2].
    kd_pos : float, default 4
        Position K_d [1/s].
    rate : float, default 1000
        Control rate [Hz].
    controller_vehicle : Vehicle, optional
        The controller's model (default ``vehicle``).
    rtol : float, default 1e-4
        Relative width of the bisection's final bracket.

    Returns
    -------
    float
        K_i [1/s^3].
    """
    def stable(ki: float) -> bool:
        g = Gains(kp=kp, ki=ki, kd=kd, kp_pos=kp_pos, kd_pos=kd_pos)
        try:
            loop = torque_loop(vehicle, compensation, g, trajectory, rate, controller_vehicle=controller_vehicle)
        except FblError:
            return False
        return loop.closed_loop_spectral_radius < 1.0

    kpkd = kp * kd
    return bisect(stable, 0.05 * kpkd, 1.2 * kpkd, rtol, shrink=4.0, floor=MIN_KI_FRACTION * kpkd, name="K_i").value


def _frequency_grid(h: float, n: int = 3000) -> np.ndarray:
    """Log-spaced frequencies [rad/s] from 1e-2 rad/s to just below the Nyquist frequency pi / h."""
    return np.geomspace(1e-2, np.pi / h * (1 - 1e-9), n)


def _siso_response(L: ct.StateSpace, w: np.ndarray) -> np.ndarray:
    """L(e^{j w h}) for a discrete SISO state-space L, by python-control (one linear solve per frequency)."""
    return np.asarray(L(np.exp(1j * np.atleast_1d(w) * L.dt))).reshape(-1)


def _crossings(f: Callable[[np.ndarray], np.ndarray], w: np.ndarray, values: np.ndarray) -> list[float]:
    """Frequencies where the real function ``f`` changes sign on the grid ``w``, refined by Brent's method."""
    from scipy.optimize import brentq

    out = []
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        out.append(float(np.exp(brentq(lambda lw: float(f(np.array([np.exp(lw)]))[0]),
                                         np.log(w[i]), np.log(w[i + 1]), xtol=1e-12, rtol=1e-12))))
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
    out = []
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
        grid = np.geomspace(1.0, end, int(50 * abs(np.log10(end))) + 1)[1:]
        prev, found = 1.0, None
        for k in grid:
            if not stable(k):
                found = (prev, k)
                break
            prev = k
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

    def as_dict(self) -> dict:
        """The margins as plain data (the JSON of ``fbl margins``)."""
        return {"comp": self.comp, "ki": self.ki, "kp": self.kp, "kd": self.kd, "trajectory": self.trajectory,
                "rate_hz": self.rate, "loops": self.loops, "disk_margin": self.disk,
                "stable": self.loop.closed_loop_spectral_radius < 1.0,
                "closed_loop_spectral_radius": self.loop.closed_loop_spectral_radius,
                "equilibrium_torque_N_m": self.loop.M_eq}


def _trajectory_name(trajectory: Trajectory) -> str:
    return type(trajectory).__name__.lower()


def margins(vehicle: Vehicle, compensation: str | Compensation, gains: Gains, trajectory: Trajectory,
            rate: float = 1000.0, plant_step: float = 1e-3, integrator: str = "rk4",
            sequence: str = kin.DEFAULT_SEQUENCE) -> Margins:
    """Loop-at-a-time margins of roll, pitch and yaw torque and the MIMO disk margin, from linear theory.

    ``trajectory`` is a relative equilibrium (``Hover`` or a yaw-tangent ``Helix``); ``gains`` one set.
    The loop is :func:`torque_loop`; per channel :func:`loop_margins`, across channels :func:`disk_margin`.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (plant and controller model).
    compensation : str or callable
        ``"el"``, ``"cel"``, ``"none"`` or a compensation callable.
    gains : Gains
        One set (B = 1).
    trajectory : Trajectory
        The operating point.
    rate : float, default 1000
        Control rate [Hz].
    plant_step : float, default 1e-3
        The analytic plant's integration step [s].
    integrator : str, default "rk4"
        The plant's fixed-step method (:data:`fbl.dynamics.integrators.INTEGRATORS`).
    sequence : str, default "ZYX"
        Euler sequence of eta.

    Returns
    -------
    Margins
    """
    loop = torque_loop(vehicle, compensation, gains, trajectory, rate, plant_step, integrator, sequence)
    loops = {c: loop_margins(loop, c) for c in CHANNELS}
    disk = disk_margin(loop.loop(None))
    g = gains.full(1)
    return Margins(_comp_name(compensation), float(g[0][0, 0]), float(g[1][0, 0]), float(g[2][0, 0]),
                   _trajectory_name(trajectory), float(rate), loops, disk, loop)


# ----------------------------------------------------------------------------- simulated margins
#: :func:`fbl.analysis.bisection.bisect_batched` under its former name.
batched_bisection = bisect_batched


def _fly_perturbed(vehicle: Vehicle, trajectory: Trajectory, comps: list, gains: Gains, gain: np.ndarray,
                   delay: np.ndarray, about: np.ndarray, duration: float, rate: float, plant_step: float,
                   integrator: str, sequence: str, kick: tuple, detector: DetectorSettings) -> FlightResult:
    from plants.analytic import AnalyticPlant

    B = len(comps)
    mod = TorqueModifier(comps, B, gain=gain, delay=delay, about=about)
    ctrl = PerturbedController(vehicle, gains, mod, sequence, rate)
    plant = AnalyticPlant(vehicle, B, "ne", sequence, plant_step, integrator)
    q0 = initial_state(trajectory, vehicle.mass, vehicle.gravity, sequence, "reference", kick)
    return fly(plant, ctrl, trajectory, duration, np.broadcast_to(q0, (B, 12)), detector=detector, fused=False)


def simulated_margins(vehicle: Vehicle, compensations: Sequence[str], gains: Gains, trajectory: Trajectory,
                      channels: Sequence[str] = CHANNELS, duration: float = 4.0, rate: float = 1000.0,
                      plant_step: float = 1e-3, integrator: str = "rk4", sequence: str = kin.DEFAULT_SEQUENCE,
                      kick: tuple[float, float, float] = (1e-4, 1e-4, 1e-4),
                      detector: DetectorSettings | None = None, quantities: Sequence[str] = ("lower", "delay"),
                      rtol: float = 1e-3, max_delay_ticks: int = 200, candidates: int = 3,
                      about: dict[str, np.ndarray] | None = None) -> dict:
    """Simulated loop-at-a-time margins: the gain below 1 (``lower``), above 1 (``upper``) and the whole-tick
    delay (``delay``) on one torque channel at which the N-E closed loop goes unstable (growth-rate detector).

    Every (compensation, channel, quantity) is one point of one :func:`batched_bisection` (one batched
    flight per round, :class:`TorqueModifier` on the Python compensation path).  The gain scales the
    deviation of the channel's torque from ``about[comp]`` (the equilibrium torque; 0 at hover).
    Returns ``{comp: {channel: {"gain_margin_lower": .., "gain_margin_upper": .., "delay_margin_s": ..,
    "delay_margin_ticks": [stable, unstable], ...}}}``; the lower margin is bisected on [0.01, 1],
    the upper on [1, 100], the delay on [0, max_delay_ticks] ticks (its value is the midpoint, h/2 at most off).

    The flights start on the reference with a small attitude ``kick`` [rad]; the detector stops a run
    as diverged once its attitude error passes 20 kicks (``detector`` default), and a run whose rotor
    speeds were clipped (w^2 < 0) at any tick counts as unstable: the loop is judged in its linear
    regime.  Without these, an unstable run grows into rotor-speed clipping, where it settles on a
    bounded limit cycle that the growth-rate test calls stable (seen on the helix: a 0.03 rad cycle).

    Parameters
    ----------
    vehicle : Vehicle
        Plant and controller model.
    compensations : sequence of str
        The compensations to measure.
    gains : Gains
        One set.
    trajectory : Trajectory
        The operating point (a relative equilibrium).
    channels : sequence of str, default ("roll", "pitch", "yaw")
        The torque channels.
    duration : float, default 4
        Flight time [s] of each verdict.
    rate : float, default 1000
        Control rate [Hz].
    plant_step : float, default 1e-3
        The analytic plant's step [s].
    integrator : str, default "rk4"
        The plant's fixed-step method.
    sequence : str, default "ZYX"
        Euler sequence of eta.
    kick : tuple of 3 float, default (1e-4, 1e-4, 1e-4)
        Initial attitude kick [rad].
    detector : DetectorSettings, optional
        Default: stop as diverged at 20 kicks.
    quantities : sequence of str, default ("lower", "delay")
        Any of ``"lower"``, ``"upper"``, ``"delay"``.
    rtol : float, default 1e-3
        Relative width of the final brackets.
    max_delay_ticks : int, default 200
        Top of the delay bracket [ticks].
    candidates : int, default 3
        Interior values per bracket per round.
    about : dict of str to ndarray, optional
        Per compensation, the torque [N m] the gain scales the deviation from (the equilibrium torque); a
        compensation not in it: 0, right at hover.

    Returns
    -------
    dict
    """
    detector = detector if detector is not None else DetectorSettings(error_bound=20.0 * float(np.max(np.abs(kick))))
    for q in quantities:
        if q not in ("lower", "upper", "delay"):
            raise ParameterError("quantities", q, "lower, upper, delay")
    chans = [_channel_index(c) for c in channels]
    h = 1.0 / rate
    gains1 = gains.full(1)
    spec = [(c, ch, q) for c in compensations for ch in chans for q in quantities]
    ends = {"lower": (1.0, 0.01), "upper": (1.0, 100.0), "delay": (0.0, float(max_delay_ticks))}
    about = about or {}
    # per point: its channel, whether it bisects a delay, the torque its gain scales about
    spec_ch = np.array([ch for _, ch, _ in spec], dtype=np.int64)
    spec_delay = np.array([q == "delay" for _, _, q in spec], dtype=bool)
    spec_about = np.zeros((len(spec), 3))
    for p, (c, _, _) in enumerate(spec):
        spec_about[p] = np.asarray(about.get(c, np.zeros(3)))

    def fly_round(points: np.ndarray, values: np.ndarray) -> np.ndarray:
        B = points.size
        comps = [spec[p][0] for p in points]
        rows, ch, dl = np.arange(B), spec_ch[points], spec_delay[points]
        gain = np.ones((B, 3))
        gain[rows[~dl], ch[~dl]] = values[~dl]
        delay = np.zeros((B, 3), dtype=np.int64)
        delay[rows[dl], ch[dl]] = np.rint(values[dl])  # whole ticks (round half to even, as round())
        ab = spec_about[points]
        g = Gains(*(np.repeat(x, B, axis=0) for x in gains1))
        res = _fly_perturbed(vehicle, trajectory, comps, g, gain, delay, ab, duration, rate, plant_step,
                             integrator, sequence, kick, detector)
        return res.stable & ~res.saturated  # a run that left the actuators' linear range counts as unstable

    res = batched_bisection(fly_round, np.array([ends[q][0] for _, _, q in spec]),
                            np.array([ends[q][1] for _, _, q in spec]), rtol=rtol, candidates=candidates,
                            integer=np.array([q == "delay" for _, _, q in spec]))
    out: dict = {c: {CHANNELS[ch]: {} for ch in chans} for c in compensations}
    for p, (c, ch, q) in enumerate(spec):
        d = out[c][CHANNELS[ch]]
        if q == "delay":
            s, u = res["stable"][p], res["unstable"][p]
            if np.isfinite(s):
                s, u = int(round(s)), int(round(u))
            d["delay_margin_ticks"] = [s, u]
            d["delay_margin_s"] = 0.5 * (s + u) * h if np.isfinite(s) else None
        else:
            key = "gain_margin_lower" if q == "lower" else "gain_margin_upper"
            d[key] = float(res["value"][p]) if np.isfinite(res["value"][p]) else None
            d[key + "_bracket"] = [res["stable"][p], res["unstable"][p]]
        d.setdefault("status", {})[q] = res["status"][p]
    out["flights"] = res["flights"]
    out["rounds"] = res["rounds"]
    out["duration_s"] = duration
    return out
