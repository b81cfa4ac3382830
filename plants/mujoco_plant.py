"""A MuJoCo multibody plant generated from a :class:`~fbl.dynamics.vehicle.Vehicle`.

The model is built from the vehicle every time (:func:`plants.mjcf.model_spec`, on
:class:`mujoco.MjSpec`), never kept by hand, so the analytic models and this plant cannot
drift apart: a free airframe whose frame is the vehicle's body frame (origin at the total
centre of mass), and one spinning rotor body per rotor on a hinge about ``+z_body``
(:mod:`plants.mjcf` describes the bodies and their mass split).  This module is the plant:
the forces and rotor spin below, stepping a batch, observing, divergence.  Offscreen
rendering is :mod:`plants.render`.

Forces
------
Rotor ``i`` drives one site actuator at its hub on the airframe with
``ctrl = k_f w_i^2`` [N] and ``gear = (0, 0, 1, 0, 0, -d_i k_m / k_f)``: a
thrust ``k_f w^2`` along ``+z_site = +z_body`` and a drag torque
``-d_i k_m w^2`` about ``z_body``, re-evaluated in the moving frame at every
integrator stage.  For an ideal motor (``vehicle.motor_time_constant == 0``) thrust and drag use
the *commanded* speed, instantly.  For a motor with a lag tau_m the actuator is a first-order filter
(``dyntype="filterexact"``, time constant tau_m) of ``k_f w_cmd^2``, and at every control tick its
state is set to ``k_f w^2`` of the simulated rotor (hinge) speed, so thrust, drag and rotor momentum
follow one rotor speed (within a tick the filter and ``k_f w^2`` differ by ``k_f (w_cmd - w)^2 h / tau_m``,
second order in the speed change).

Rotor spin
----------
Each hinge carries a velocity servo (MuJoCo ``<velocity>`` actuator,
``ctrl = d_i w_i`` [rad/s], gain ``kv = J_r / tau_r``).  It is the physically
consistent way to hold the rotors at their commanded speeds: the servo torque
acts between rotor and airframe, so the reaction torque
``-J_r sum_i d_i dw_i/dt`` of a speed change, and the rotors' share of the yaw
inertia, are MuJoCo's, and nothing is injected from outside.  (Writing the
hinge ``qvel`` directly each tick, the alternative, adds angular momentum from
nowhere.)  The price is a first-order lag of the hinge speed, time constant
``tau_r``: the motor's time constant where the vehicle has one, and for an ideal
motor the stiffest servo the integrator takes, ``IDEAL_SERVO_STEPS = 2`` plant steps
(:meth:`fbl.dynamics.vehicle.Vehicle.servo_time_constant`; explicit integrators need ``tau_r >= 2 plant_step``).
``vehicle.motor_torque_max`` limits the servo torque (``forcerange``).  Its effects, for an ideal motor:

* thrust and drag torque are **not** delayed (they use the command);
* the rotor momentum lags the command by ``tau_r``: an error of about
  ``J_r tau_r |sum_i d_i dw_i/dt|`` in ``h_r``, and during an airframe yaw
  acceleration the hinges slip by ``-tau_r d(omega_z)/dt`` each,
  so the yaw rate runs ahead by ``n J_r tau_r d(omega_z)/dt / J_zz`` (paper vehicle,
  1 rad/s^2 yaw acceleration, tau_r = 2 ms: 2e-5 rad/s);
* the reaction torque ``-J_r sum_i d_i dw_i/dt`` is real physics the N-E
  model of the paper omits.  An input with ``sum_i d_i w_i`` constant has none.  The controller's
  ``allocation="reaction"`` inverts it (:func:`fbl.kernels.control._allocate_k`); the analytic plant
  ``analytic-rotors`` (:mod:`plants.rotors`) models the same rotor physics in closed form.

Lumped rotors
-------------
``rotors="lumped"`` replaces the n spinning bodies by one at the centre of
mass with ``n J_r`` about z and one servo of gain ``n J_r / tau_r`` commanded
``mean(d_i w_i)``; the hub masses and the rotors' transverse inertia become
part of the airframe (an axisymmetric rotor's inertia does not change as it
spins).  Summed, the n hinge equations ``J_r (dw_z + dphi_i) = kv (d_i w_i - phi_i')``
are exactly the lumped one, and the rotor momentum and reaction torque are
those sums, so for identical rotors on parallel axes the airframe moves the
same (a closed-loop flight agrees to rounding, ``tests/plants/test_mujoco_plant.py``),
at about 20 % less cost per step; per-rotor speeds are not simulated.

Instability
-----------
MuJoCo does not raise on a diverging simulation: it warns
(``mjWARN_BADQPOS``/``BADQVEL``/``BADQACC``), **resets that simulation to
the model's default state** and keeps going, and it zeroes non-finite or huge
controls (``mjWARN_BADCTRL``).  :class:`MujocoPlant` watches each member's
warning counters and state after every step; a member that trips any of them,
raises a ``SimulationError``, or is commanded non-finite rotor speeds, is
marked in :attr:`MujocoPlant.diverged`, no longer stepped, and observed as NaN.
The others run on unaffected.
"""

from __future__ import annotations

import os
from typing import Any

import mujoco
import numpy as np
from numba import njit

from fbl.dynamics import kinematics as kin
from fbl.dynamics.integrators import substeps
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import FblError, ParameterError
from fbl.kernels.layout import Q_ETA, Q_ETA_DOT, Q_P, Q_P_DOT
from fbl.kernels.mujoco_loop import D_ACT, D_CTRL, D_DATA, D_FORCE, D_QPOS, D_QVEL, D_WARN, _observe_k
from plants.base import reset_arguments
from plants.mjcf import (
    check_plant_step,
    mjcf,
    model_spec,
    quat_from_matrix,
    resolve_rotor_time_constant,
)
from plants.mujoco_loop_handover import BAD_WARNINGS, DET_EPS, STATE_SPEC, MujocoLoop, c_api

try:  # mujoco >= 4.0
    import mujoco.batch as _mjbatch
except ImportError:  # pragma: no cover - depends on the installed mujoco
    _mjbatch = None

__all__ = ["MujocoPlant"]

# ------------------------------------------------------------------ kernels
@njit(cache=True, error_model="numpy")
def _finite_rows_b(qpos: np.ndarray, qvel: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(len(rows),) bool: every qpos and qvel entry of batch row rows[i] is finite."""
    out = np.empty(rows.shape[0], dtype=np.bool_)
    for i in range(rows.shape[0]):
        ok = True
        for j in range(qpos.shape[1]):
            ok = ok and np.isfinite(qpos[rows[i], j])
        for j in range(qvel.shape[1]):
            ok = ok and np.isfinite(qvel[rows[i], j])
        out[i] = ok
    return out


@njit(cache=True, error_model="numpy")
def _observe_b(qpos: np.ndarray, qvel: np.ndarray, rows: np.ndarray, near: np.ndarray, ax: np.ndarray,
               det_eps: float, q: np.ndarray) -> None:
    """q[i] = [p, p_dot, eta, eta_dot] of batch row rows[i] (:func:`fbl.kernels.mujoco_loop._observe_k`, eta
    unwrapped near near[i])."""
    axt = (ax[0], ax[1], ax[2])
    for i in range(rows.shape[0]):
        # C-contiguous rows, as the fused loop hands them on (one compiled signature of _observe_k)
        _observe_k(np.ascontiguousarray(qpos[rows[i]]), np.ascontiguousarray(qvel[rows[i]]), near[i], axt, det_eps,
                   q[i])


# --------------------------------------------------------------------- plant
class MujocoPlant:
    """B vehicles simulated together by MuJoCo (``mujoco.batch.Batch``), as a :class:`plants.base.Plant`.

    Parameters
    ----------
    vehicle : Vehicle
        Parameters; the model is generated from it (:func:`plants.mjcf.model_spec`).
    batch_size : int
        Number of vehicles B >= 1.
    sequence : str
        Euler sequence of the observed eta.
    plant_step : float
        The plant's integration step [s] (MuJoCo's ``opt.timestep``); every ``step(dt)`` must be a whole
        number of them.
    integrator : str
        MuJoCo's integrator label, one of ``INTEGRATORS`` (``"Euler"``, ``"RK4"``, ``"implicit"``,
        ``"implicitfast"``; case-sensitive).  fbl's lower-case ids (``rk4``, ``euler``) are not MuJoCo's
        labels: :func:`plants.make_plant` maps them through ``fbl.dynamics.integrators.MUJOCO_NAMES``.
    nthread : int or None
        Batch threads; default ``min(CPUs available, B, 8)``.
    ground : bool
        Ground plane with contacts (off by default).
    rotor_radius, rotor_time_constant : float or None
        Passed to :func:`plants.mjcf.model_spec`.
    rotors : str
        ``"each"`` or ``"lumped"`` (one equivalent spinning body), passed to :func:`plants.mjcf.model_spec`.

    Attributes
    ----------
    vehicle, sequence, batch_size, time
        As :class:`plants.base.Plant` (``time`` [s] since :meth:`reset`).
    spec : mujoco.MjSpec
        The model as built by :func:`plants.mjcf.model_spec`.
    model : mujoco.MjModel
        The compiled model (shared by all members).
    xml : str
        The model as MJCF text (:func:`plants.mjcf.mjcf`, written on access; it compiles to ``model``).
    plant_step : float
        The plant's integration step [s] (MuJoCo's ``model.opt.timestep``; the closed loop checks that the
        control period is a whole number of them).
    integrator : str
        MuJoCo's integrator label the model was built with (not fbl's lower-case id).
    rotor_time_constant : float
        The rotor servo time constant tau_r [s] (0 if ``rotor_inertia == 0``: no spinning bodies).
    last_step_saturated : (B,) bool
        Members whose rotor servo torque was at ``vehicle.motor_torque_max`` at the end of the last step.

    Notes
    -----
    All B members live in one ``Batch`` of ``nsim = B`` simulations for the
    plant's lifetime; :meth:`keep` narrows the members to a subset of its rows,
    which are then the only ones stepped.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        batch_size: int = 1,
        sequence: str = kin.DEFAULT_SEQUENCE,
        plant_step: float = 0.001,
        integrator: str = "RK4",
        nthread: int | None = None,
        ground: bool = False,
        *,
        rotor_radius: float | None = None,
        rotor_time_constant: float | None = None,
        rotors: str = "each",
    ) -> None:
        if _mjbatch is None:  # pragma: no cover
            raise FblError(f"MujocoPlant needs mujoco >= 4.0 (mujoco.batch); installed: {mujoco.__version__}")
        if isinstance(batch_size, bool) or not isinstance(batch_size, int | np.integer) or batch_size < 1:
            raise ParameterError("batch_size", batch_size, "an integer >= 1")
        if not isinstance(vehicle, Vehicle):
            raise ParameterError("vehicle", vehicle, "an fbl.dynamics.vehicle.Vehicle")
        self.vehicle = vehicle
        self.sequence = kin.check_sequence(sequence)
        self.batch_size = int(batch_size)
        self.plant_step = check_plant_step(plant_step)
        self._model_options: dict[str, Any] = {
            "plant_step": self.plant_step, "integrator": integrator, "ground": ground, "rotor_radius": rotor_radius,
            "rotor_time_constant": rotor_time_constant, "rotors": rotors}
        self.spec = model_spec(vehicle, **self._model_options)
        self.rotors = rotors
        self.model = self.spec.compile()
        self.integrator = integrator
        spin = vehicle.rotor_inertia > 0
        self.rotor_time_constant = (resolve_rotor_time_constant(rotor_time_constant, self.plant_step, integrator,
                                                                vehicle) if spin else 0.0)
        if nthread is None:
            try:
                ncpu = len(os.sched_getaffinity(0))
            except AttributeError:  # pragma: no cover - not Linux
                ncpu = os.cpu_count() or 1
            nthread = min(ncpu, self.batch_size, 8)
        if isinstance(nthread, bool) or not isinstance(nthread, int | np.integer) or nthread < 1:
            raise ParameterError("nthread", nthread, "an integer >= 1 (or None)")
        self.nthread = int(nthread)
        nsim = self.batch_size
        self._batch = _mjbatch.Batch(self.model, nsim, self.nthread)
        self._qpos = self._batch.bind("qpos")
        self._qvel = self._batch.bind("qvel")
        self._ctrl = self._batch.bind("ctrl")
        self._act = self._batch.bind("act") if vehicle.motor_time_constant > 0 else None
        tau_max = vehicle.motor_torque_max
        limited = spin and tau_max is not None
        self._force = self._batch.bind("actuator_force") if limited else None
        self._force_limit = (tau_max * (vehicle.n_rotors if rotors == "lumped" else 1)
                             if limited and tau_max is not None else np.inf)
        self.last_step_saturated = np.zeros(batch_size, bool)
        n = vehicle.n_rotors
        self._n = n
        self._spin = spin
        self._lumped = spin and rotors == "lumped"
        self._dirs = np.asarray(vehicle.rotor_directions, dtype=float)
        self._warn_idx = np.array([int(w) for w in BAD_WARNINGS])
        # per batch row (nsim); the members are the rows self._rows, in order
        self._rows = np.arange(nsim, dtype=np.int32)
        self._diverged = np.zeros(nsim, dtype=bool)
        self._messages: dict[int, str] = {}
        self._w_cmd = np.zeros((nsim, n))
        self._warn0 = self._warnings()
        self._q = np.full((nsim, 12), np.nan)
        self._fresh = False
        self._nsteps = 0
        self.time = 0.0
        self.reset(np.zeros((self.batch_size, 12)))

    # ------------------------------------------------------------ contract
    def reset(self, q0: np.ndarray, rotor_speeds: np.ndarray | None = None) -> None:
        """Set every member's state from q0 = [p, p_dot, eta, eta_dot] (B, 12) and the time to 0.

        The free joint's qpos is (p, quaternion of R(eta)), its qvel the world
        velocity p_dot and the *body-frame* rate omega = W(eta) eta_dot (MuJoCo's
        free-joint convention).  Rotors start at ``rotor_speeds`` (B, n) or (n,)
        [rad/s], by default the hover speeds; the commanded speeds are set to the
        same values, so nothing moves at t = 0 that the first step does not ask for.
        Clears the divergence marks.  ``q0`` may be (12,), broadcast to every member.

        Parameters
        ----------
        q0 : ndarray, shape (B, 12) or (12,)
            As :meth:`plants.base.Plant.reset`: the free joint's qpos and qvel above.
        rotor_speeds : ndarray, shape (B, n) or (n,), optional
            The rotor joints' spin and the commands at t = 0 [rad/s] (default the hover speeds).
        """
        B, n = self.batch_size, self._n
        q0, w0 = reset_arguments(self.vehicle, B, q0, rotor_speeds)
        w0 = w0.copy()
        eta, eta_dot = q0[:, Q_ETA], q0[:, Q_ETA_DOT]
        R = kin.rotation(eta, self.sequence)
        omega = np.einsum("bij,bj->bi", kin.W(eta, self.sequence), eta_dot)
        rows = self._rows
        self._batch.reset(ids=rows, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[rows, 0:3] = q0[:, Q_P]
        self._qpos[rows, 3:7] = quat_from_matrix(R)
        self._qpos[rows, 7:] = 0.0
        self._qvel[rows, 0:3] = q0[:, Q_P_DOT]
        self._qvel[rows, 3:6] = omega
        self._qvel[rows, 6:] = self._spin_command(w0) if self._spin else 0.0
        self._diverged[rows] = False
        for r in rows:
            self._messages.pop(int(r), None)
        self._set_ctrl(rows, w0)
        if self._act is not None:
            self._act[rows, :n] = self.vehicle.k_f * w0**2
        self._warn0 = self._warnings()
        self._nsteps = 0
        self.time = 0.0
        self._q[rows] = self._read_state(rows, near=eta)
        self._fresh = True
        self.last_step_saturated = np.zeros(B, bool)

    def step(self, rotor_speeds: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` [s] (a whole number of plant steps) holding ``rotor_speeds`` (B, n) [rad/s].

        A member commanded a non-finite speed is marked diverged and not stepped;
        so is one whose simulation goes unstable (see the module docstring).

        Parameters
        ----------
        rotor_speeds : ndarray, shape (B, n)
            Commands [rad/s] written to the actuators' ``ctrl`` for the whole interval.
        dt : float
            [s], a whole number of MuJoCo steps (``opt.timestep``).
        """
        B, n = self.batch_size, self._n
        try:
            w = np.broadcast_to(np.asarray(rotor_speeds, dtype=float), (B, n))
        except (TypeError, ValueError) as exc:
            raise ParameterError("rotor_speeds", np.shape(rotor_speeds), f"shape ({B}, {n}) [rad/s]") from exc
        nstep = self._substeps(dt)
        rows = self._rows
        bad = ~np.all(np.isfinite(w), axis=1)
        for r in rows[bad & ~self._diverged[rows]]:
            self._messages[int(r)] = f"non-finite rotor speed commanded at t = {self.time:.6g} s"
        self._diverged[rows[bad]] = True
        alive = ~self._diverged[rows]
        ids = rows[alive]
        self._set_ctrl(ids, w[alive])
        if self._act is not None and self._spin and not self._lumped:  # thrust state = k_f w^2 of the rotor
            self._act[ids, :n] = self.vehicle.k_f * self._qvel[ids, 6:] ** 2
        if len(ids):
            try:
                self._batch.step(ids=None if len(ids) == self._batch.nsim else ids, nstep=nstep)
            except _mjbatch.SimulationError as exc:
                for r in np.asarray(exc.ids):
                    self._messages[int(r)] = (f"MuJoCo error before t = {(self._nsteps + nstep) * self.plant_step:.6g}"
                                              f" s: {self._batch.error(int(r))}")
                    self._diverged[int(r)] = True
        self._nsteps += nstep
        self.time = self._nsteps * self.plant_step
        warn = self._warnings()
        tripped = np.any(warn[ids] > self._warn0[ids], axis=1) & ~self._diverged[ids]
        for r in ids[tripped]:
            names = [w.name for w, c in zip(BAD_WARNINGS, warn[r] > self._warn0[r], strict=True) if c]
            self._messages[int(r)] = f"MuJoCo warning {', '.join(names)} before t = {self.time:.6g} s (unstable)"
        self._diverged[ids[tripped]] = True
        self._warn0 = warn
        self._check_finite_state(ids)
        self._fresh = False
        sat = np.zeros(self.batch_size, bool)
        if self._force is not None and len(ids):  # servo torque at its limit (after the step: the last substep's)
            at = np.abs(self._force[rows, n:]) >= self._force_limit * (1.0 - 1e-9)
            sat = np.any(at, axis=1) & alive
        self.last_step_saturated = sat

    def observe(self) -> np.ndarray:
        """q = [p, p_dot, eta, eta_dot] (B, 12); rows of diverged members are NaN.

        Computed on demand and cached until the next step.  eta is unwrapped
        continuously: its first and last angles are taken within pi of the
        previous observation's (the state at :meth:`reset` before the first), so
        yaw keeps counting turns as long as it is observed at least every half
        turn (a closed loop observes every tick).  eta_dot = W(eta)^-1 omega,
        NaN where W is exactly singular (|det W| < 1e-12).
        """
        rows = self._rows
        if not self._fresh:
            self._q[rows] = self._read_state(rows, near=self._q[rows, Q_ETA])
            self._fresh = True
        return self._q[rows].copy()

    def keep(self, index: np.ndarray) -> None:
        """Go on with only the members ``index`` (positions in the current batch); ``batch_size`` shrinks.

        The dropped members are no longer stepped (the batch steps only the kept rows).

        Parameters
        ----------
        index : ndarray of int or bool
            Positions in the current batch, or a mask over it.
        """
        idx = np.asarray(index)
        if idx.dtype == bool:
            if idx.shape != (self.batch_size,):
                raise ParameterError("index", idx.shape, f"a boolean mask of shape ({self.batch_size},)")
            idx = np.flatnonzero(idx)
        idx = idx.astype(np.int64).ravel()
        if len(idx) < 1 or np.any(idx < 0) or np.any(idx >= self.batch_size) or len(np.unique(idx)) != len(idx):
            raise ParameterError("index", index, f"at least one distinct member position in [0, {self.batch_size})")
        if not self._fresh:  # unwrap the kept members' eta across the cut
            self.observe()
        self._rows = self._rows[idx]
        self.last_step_saturated = self.last_step_saturated[idx]
        self.batch_size = int(len(idx))

    def compiled_loop(self, period: float) -> MujocoLoop | None:
        """The model, per-thread ``mjData`` and constants the compiled closed loop steps this plant with.

        :func:`fbl.sim.closed_loop.fly` flies on it (:func:`fbl.sim.fused.run_fused_mujoco`) when it is offered:
        always, unless MuJoCo's C library cannot be found next to its bindings or the members' rows are not in
        batch order (after a :meth:`keep` that reordered them); then None and the step-by-step loop flies.

        Parameters
        ----------
        period : float
            The control period [s] (a whole number of plant steps).

        Returns
        -------
        MujocoLoop or None
        """
        import numba

        api = c_api()
        rows = self._rows
        if api is None or (rows.size > 1 and not np.all(np.diff(rows) > 0)):
            return None
        nthread = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]  # set at import, not in stubs
        pool = getattr(self, "_thread_data", None)
        if pool is None or len(pool) < nthread:  # one mjData per numba thread, made once per plant
            pool = self._thread_data = [mujoco.MjData(self.model) for _ in range(nthread)]
        m = self.model
        table = np.zeros((len(pool), 7), dtype=np.int64)
        for t, d in enumerate(pool):
            table[t, D_DATA] = d._address
            table[t, D_QPOS], table[t, D_QVEL] = d.qpos.ctypes.data, d.qvel.ctypes.data
            table[t, D_CTRL] = d.ctrl.ctypes.data
            table[t, D_ACT] = d.act.ctypes.data if m.na else d.qpos.ctypes.data  # no act: never written
            table[t, D_FORCE] = d.actuator_force.ctypes.data
            table[t, D_WARN] = d._address + api["warning_offset"]
        state = self._batch.state
        if state.dtype != np.float64 or not state.flags.c_contiguous or not state.flags.writeable:
            return None  # pragma: no cover - a MuJoCo build with another mjtNum
        return MujocoLoop(api["fns"], m._address, table, state, rows.astype(np.int64), STATE_SPEC,
                          self._warn_idx.astype(np.int64), (m.nq, m.nv, m.nu, m.na), float(self.vehicle.k_f),
                          self._spin, self._lumped, self._act is not None and self._spin and not self._lumped,
                          float(self._force_limit), DET_EPS, self._fresh, self._q[rows].copy(),
                          self._substeps(period), pool)

    def finish_compiled(self, keep: np.ndarray, q_last: np.ndarray, diverged: np.ndarray,
                        saturated: np.ndarray, steps: int) -> None:
        """Take back the bookkeeping after the compiled loop advanced the batch's state rows.

        Parameters
        ----------
        keep : ndarray of int
            Positions of the members that go on (as the step-by-step loop leaves the plant: the members still
            flying at the last tick).
        q_last : ndarray, shape (B, 12)
            Each member's last observation.
        diverged : ndarray of bool, shape (B,)
            Members whose simulation went bad.
        saturated : ndarray of bool, shape (B,)
            Members whose servo torque was at its limit after their last step.
        steps : int
            MuJoCo steps taken (the loop's last tick times the steps per tick).
        """
        rows = self._rows
        for r in rows[diverged & ~self._diverged[rows]]:
            self._messages[int(r)] = "MuJoCo simulation went bad (warning or non-finite state) in the compiled loop"
        self._diverged[rows] |= diverged
        self._q[rows] = q_last
        self._q[rows[diverged]] = np.nan
        self._fresh = True
        self._nsteps += int(steps)
        self.time = self._nsteps * self.plant_step
        self._rows = rows[keep]
        self.last_step_saturated = np.asarray(saturated, bool)[keep]
        self.batch_size = int(len(keep))
        self._warn0 = self._warnings()

    # --------------------------------------------------------------- extras
    def twin(self) -> MujocoPlant:
        """A fresh plant of the same vehicle, model options and batch size (not reset): what the step-by-step
        closed loop flies the detector's twins on (:func:`fbl.sim.closed_loop.fly`; a MuJoCo plant cannot be
        deep-copied).

        Returns
        -------
        MujocoPlant
        """
        o = self._model_options
        return MujocoPlant(self.vehicle, self.batch_size, self.sequence, o["plant_step"], o["integrator"],
                           self.nthread, o["ground"], rotor_radius=o["rotor_radius"],
                           rotor_time_constant=o["rotor_time_constant"], rotors=o["rotors"])

    @property
    def mj_batch(self):
        """The plant's ``mujoco.batch.Batch`` (all members, one row each), for code that steps it directly.

        Stepping it bypasses the plant's bookkeeping (divergence, eta unwrapping): ``reset`` the plant after.
        """
        return self._batch

    @property
    def xml(self) -> str:
        """The model as MJCF text (:func:`plants.mjcf.mjcf`); ``mujoco.MjModel.from_xml_string`` gives ``model``."""
        return mjcf(self.vehicle, **self._model_options)

    @property
    def diverged(self) -> np.ndarray:
        """(B,) bool: members that went unstable or were commanded non-finite speeds (a copy)."""
        return self._diverged[self._rows].copy()

    def divergence_message(self, member: int) -> str:
        """Why member ``member`` (position in the current batch) is marked diverged ('' if it is not).

        Parameters
        ----------
        member : int
            Position in the current batch.

        Returns
        -------
        str
        """
        return self._messages.get(int(self._rows[int(member)]), "")

    def rotor_speeds_actual(self) -> np.ndarray:
        """The rotors' spin speeds relative to the airframe [rad/s], (B, n), signed as the commands.

        ``d_i x hinge velocity``: lags the command by the servo time constant.
        Without rotor inertia (no spinning bodies) the commanded speeds.  NaN for diverged members.
        With ``rotors="lumped"`` there are no per-rotor bodies: raises :class:`FblError`.
        """
        if self._lumped:
            raise FblError("rotor_speeds_actual: rotors='lumped' simulates one equivalent spinning body, not the "
                           "rotors one by one; build the plant with rotors='each' to observe per-rotor speeds")
        rows = self._rows
        w = self._qvel[rows, 6:] * self._dirs if self._spin else self._w_cmd[rows].copy()
        return np.where(self._diverged[rows, None], np.nan, w)

    def qpos(self) -> np.ndarray:
        """MuJoCo qpos (B, nq) (a copy): free joint (p, quaternion w x y z), then the rotor angles (one if lumped)."""
        return np.array(self._qpos[self._rows])

    def qvel(self) -> np.ndarray:
        """MuJoCo qvel (B, nv) (a copy): world velocity, body-frame rate omega, rotor hinge speeds (one if lumped)."""
        return np.array(self._qvel[self._rows])

    # -------------------------------------------------------------- private
    def _substeps(self, dt: float) -> int:
        return substeps(dt, self.plant_step, what="dt")  # the rule of every plant (fbl.dynamics.integrators)

    def _spin_command(self, w: np.ndarray) -> np.ndarray:
        """Hinge speeds (B, n) or, lumped, (B, 1) [rad/s] that rotor speeds w (B, n) ask of the servos."""
        dw = w * self._dirs
        return dw.mean(axis=1, keepdims=True) if self._lumped else dw

    def _set_ctrl(self, rows: np.ndarray, w: np.ndarray) -> None:
        n = self._n
        self._w_cmd[rows] = w
        self._ctrl[rows, :n] = self.vehicle.k_f * w**2
        if self._spin:
            self._ctrl[rows, n:] = self._spin_command(w)

    def _warnings(self) -> np.ndarray:
        return np.array(self._batch.warning[:, self._warn_idx, 1])

    def _check_finite_state(self, rows: np.ndarray) -> None:
        finite = _finite_rows_b(self._qpos, self._qvel, np.ascontiguousarray(rows, dtype=np.int64))
        for r in rows[~finite & ~self._diverged[rows]]:
            self._messages[int(r)] = f"non-finite MuJoCo state at t = {self.time:.6g} s"
        self._diverged[rows[~finite]] = True

    def _read_state(self, rows: np.ndarray, near: np.ndarray) -> np.ndarray:
        """q (len(rows), 12) of batch rows ``rows``, NaN for diverged ones; eta unwrapped near ``near``."""
        self._check_finite_state(rows)
        q = np.full((len(rows), 12), np.nan)
        ok = ~self._diverged[rows]
        if not ok.any():
            return q
        q_ok = np.empty((int(ok.sum()), 12))
        _observe_b(self._qpos, self._qvel, np.ascontiguousarray(rows[ok], dtype=np.int64),
                   np.ascontiguousarray(near[ok], dtype=float), kin.axes(self.sequence), DET_EPS, q_ok)
        q[ok] = q_ok
        return q

