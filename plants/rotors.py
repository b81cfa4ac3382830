"""The analytic plant with rotor dynamics: N-E airframe plus the rotors' spin as states.

``RotorPlant`` (plant kind ``analytic-rotors``) models the same physics as the MuJoCo
plant (:mod:`plants.mujoco_plant`), in closed form:

* state per member ``x = [p, v_body, eta, omega, s_1 .. s_n]``: the N-E state (eqs. 2-3) and the
  rotors' spin speeds relative to the airframe ``s_i = d_i w_i`` [rad/s] (signed about ``+z_body``);
* each rotor is spun by a speed servo that acts between rotor and airframe, torque
  ``u_i = (J_r / tau_r) (d_i w_cmd,i - s_i)`` [N m], limited to ``+-vehicle.motor_torque_max``
  where given (the motor's accelerating torque beyond holding the drag);
* the airframe feels its reaction ``-sum_i u_i e3``, so with ``J`` the vehicle's total inertia,
  ``J_a = J - n J_r e3 e3^T`` (airframe plus the rotors' transverse inertia) and the rotors'
  momentum ``h_r = J_r sum_i s_i e3``:
  ``J_a omega_dot = M - e3 sum_i u_i - omega x (J omega + h_r)`` and, each rotor's absolute spin obeying
  ``J_r (omega_z + s_i)' = u_i``, ``s_i_dot = u_i / J_r - omega_z_dot``.  Summed, the yaw torque on the
  airframe is the drag plus the reaction torque ``-J_r sum_i d_i dw_i/dt`` the paper's models leave out,
  and the gyroscopic torque uses the actual rotor speeds;
* thrust and drag torque ``[T, M] = A w^2`` use the commanded speeds for an ideal motor
  (``vehicle.motor_time_constant == 0``: the speed is the command at once, the servo only carries the
  rotor momentum) and the simulated speeds ``w_i = d_i s_i`` for a motor with a lag, so that thrust, drag
  and momentum then follow one rotor speed.

``tau_r`` is :meth:`fbl.dynamics.vehicle.Vehicle.servo_time_constant` of the plant step: the motor's time
constant, or for an ideal motor the stiffest servo the integrator takes (``IDEAL_SERVO_STEPS`` steps),
exactly as the MuJoCo plant builds it.  Without rotor inertia there is no momentum and no reaction: the
rotor speeds are a first-order lag ``s_i_dot = (d_i w_cmd,i - s_i) / tau_r`` (which matters only for a
lagged motor).  Integrated with fixed-step RK4 (or Euler / ode3).  Implements :class:`plants.base.Plant`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.dynamics import integrators
from fbl.dynamics import kinematics as kin
from fbl.dynamics.models import NewtonEuler
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import FblError, ParameterError
from fbl.kernels.algebra import _m3
from fbl.kernels.handover import RotorConfig
from fbl.kernels.layout import VehicleArrays
from fbl.kernels.loop import _run_block
from fbl.kernels.rotors import _advance_rotor_k
from plants.analytic import check_plant_args, substeps
from plants.base import FusedLoop, reset_arguments

__all__ = ["RotorPlant"]

@njit(cache=True, error_model="numpy")
def _advance_rotor_b(method: int, x: np.ndarray, w: np.ndarray, h: float, nsub: int, veh: VehicleArrays,
                     rot: RotorConfig, ax: np.ndarray, saturated: np.ndarray) -> None:
    """:func:`fbl.kernels.rotors._advance_rotor_k` (``nsub`` steps of size h [s] of integrator ``method``) for every
    member of x (B, 12 + n), in place, the commanded rotor speeds w (B, n) [rad/s] held; the vehicle ``veh``, the
    rotor physics ``rot`` (:class:`~fbl.kernels.handover.RotorConfig`: airframe inertia, servo time constant and
    torque limit, ideal motor), Euler axes ``ax`` (3,); ``saturated`` (B,) is set where a servo torque hit
    ``rot.u_max`` at some stage."""
    m = x.shape[1]
    axt = (ax[0], ax[1], ax[2])
    mass, g, A, j_r, dirs = veh.mass, veh.gravity, veh.A, veh.j_r, veh.dirs
    ideal, tau_r, u_max = rot.ideal, rot.tau_r, rot.u_max
    Jt, Jat = _m3(veh.J), _m3(rot.Ja)
    k = np.zeros((4, m + 1))  # the extra column is the servo-saturation flag of the stage
    xs = np.empty(m)
    w_sim = np.empty(dirs.shape[0])
    for mb in range(x.shape[0]):
        if _advance_rotor_k(method, x[mb], w[mb], h, nsub, ideal, mass, g, Jt, Jat, A, j_r, dirs, tau_r, u_max,
                            axt, k, xs, w_sim):
            saturated[mb] = True


class RotorPlant:
    """A batch of B vehicles: N-E airframe plus rotor spin dynamics (module docstring).

    Parameters
    ----------
    vehicle : Vehicle
        Its ``rotor_inertia``, ``motor_time_constant`` and ``motor_torque_max`` set the rotor physics.
    batch_size : int
    sequence : str
        Euler sequence of the observed eta.
    plant_step : float, default 1e-3
        The integration step [s]; for an ideal motor it also sets the servo's tau_r
        (:meth:`~fbl.dynamics.vehicle.Vehicle.servo_time_constant`).
    integrator : {"euler", "ode3", "rk4"}

    Attributes
    ----------
    rotor_time_constant : float
        tau_r [s], the servo's time constant (what a controller's reaction allocation must know).
    last_step_saturated : (B,) bool
        Members whose servo torque hit ``vehicle.motor_torque_max`` during the last :meth:`step`.
    """

    def __init__(self, vehicle: Vehicle, batch_size: int = 1, sequence: str = kin.DEFAULT_SEQUENCE,
                 plant_step: float = 1e-3, integrator: str = "rk4") -> None:
        if not isinstance(vehicle, Vehicle):
            raise ParameterError("vehicle", vehicle, "an fbl.dynamics.vehicle.Vehicle")
        self.vehicle = vehicle
        self.sequence = kin.check_sequence(sequence)
        self.batch_size, self.plant_step, self.integrator = check_plant_args(batch_size, plant_step, integrator)
        self.rotor_time_constant = vehicle.servo_time_constant(self.plant_step)
        n = vehicle.n_rotors
        k = vehicle.kernel_arrays()
        self._veh = k
        self._dirs = k.dirs
        self._J = k.J
        Ja = self._J.copy()
        Ja[2, 2] -= n * vehicle.rotor_inertia
        if np.linalg.eigvalsh(Ja)[0] <= 0:
            raise ParameterError("rotor_inertia", vehicle.rotor_inertia,
                                 f"less than J_zz / n = {self._J[2, 2] / n:.4g} kg m^2 (the airframe's own inertia "
                                 "must stay positive)")
        self._Ja = Ja
        self._u_max = float(vehicle.motor_torque_max or 0.0)
        self._ideal = vehicle.motor_time_constant == 0.0
        self._ax = kin.axes(self.sequence)
        self._ne = NewtonEuler(vehicle, self.sequence)  # the airframe's state conversions
        self._method = integrators.METHOD_ID[integrator]
        self.time = 0.0
        self.x = np.zeros((self.batch_size, 12 + n))
        self.last_step_saturated = np.zeros(self.batch_size, np.bool_)

    def reset(self, q0: np.ndarray, rotor_speeds: np.ndarray | None = None) -> None:
        """Generalized state q0 (B, 12) (or (12,)); rotors at ``rotor_speeds`` (default the hover speeds).

        Parameters
        ----------
        q0 : ndarray, shape (B, 12) or (12,)
            As :meth:`plants.base.Plant.reset`; the airframe's N-E state is made of it (eqs. 9-10).
        rotor_speeds : ndarray, shape (B, n) or (n,), optional
            Where the rotors spin at t = 0 [rad/s], signed as the commands (:func:`plants.base.reset_arguments`).
        """
        B, n = self.batch_size, self.vehicle.n_rotors
        q0, w0 = reset_arguments(self.vehicle, B, q0, rotor_speeds)
        x = np.zeros((B, 12 + n))
        x[:, :12] = self._ne.from_generalized(q0)  # [p, v_body, eta, omega] (eqs. 9-10)
        x[:, 12:] = w0 * self._dirs
        self.x = x
        self.time = 0.0
        self.last_step_saturated = np.zeros(B, np.bool_)

    def step(self, rotor_speeds: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` [s] (a whole number of plant steps) holding the commanded ``rotor_speeds`` (B, n).

        Parameters
        ----------
        rotor_speeds : ndarray, shape (B, n)
            The servos' set points [rad/s] (an ideal motor's thrust and drag follow them at once).
        dt : float
            [s], a whole number of ``plant_step`` (:func:`plants.analytic.substeps`).
        """
        nsub = substeps(dt, self.plant_step)
        w = np.ascontiguousarray(np.broadcast_to(rotor_speeds, (self.batch_size, self.vehicle.n_rotors)),
                                 dtype=float)
        sat = np.zeros(self.batch_size, np.bool_)
        rot = RotorConfig(True, self._Ja, float(self.rotor_time_constant), self._u_max, self._ideal)
        _advance_rotor_b(self._method, self.x, w, dt / nsub, nsub, self._veh, rot, self._ax, sat)
        self.last_step_saturated = sat
        self.time += dt

    def fused_loop(self, period: float) -> FusedLoop:
        """This plant inside the fused closed loop (:class:`plants.base.FusedLoop`): the kernel
        :func:`fbl.kernels.loop._run_block` advances the airframe and the rotors with
        :func:`fbl.kernels.rotors._advance_rotor_k`, the kernel :meth:`step` runs, ``substeps`` steps of
        ``period / substeps`` per control period [s].

        Parameters
        ----------
        period : float
            The control period h [s] (``substeps`` = h / ``plant_step``).

        Returns
        -------
        FusedLoop
            With the rotor constants ``(J_a, tau_r, u_max, ideal)``.
        """
        return FusedLoop(_run_block, self._method, 0, substeps(period, self.plant_step),
                         (self._Ja, float(self.rotor_time_constant), self._u_max, self._ideal))

    def model_state(self) -> np.ndarray:
        """The state x (B, 12 + n) = ``[p, v_body, eta, omega, s_1 .. s_n]`` (a copy)."""
        return self.x.copy()

    def set_model_state(self, x: np.ndarray, time: float) -> None:
        """Take the state x (B, 12 + n) (as :meth:`model_state` gives it) and the time [s] (what the fused loop
        hands back after advancing the plant inside its kernel).

        Parameters
        ----------
        x : ndarray, shape (B, 12 + n)
            The state ``[p, v_body, eta, omega, s_1 .. s_n]``.
        time : float
            The plant's time [s].
        """
        x = np.asarray(x, dtype=float)
        if x.shape != self.x.shape:
            raise ParameterError("x", x.shape, f"shape {self.x.shape}")
        self.x = x
        self.time = float(time)

    def observe(self) -> np.ndarray:
        """q = [p, p_dot, eta, eta_dot] (B, 12) of the N-E part of the state (the N-E model's conversion)."""
        with np.errstate(all="ignore"):
            return self._ne.to_generalized(self.x[:, :12])

    def rotor_speeds_actual(self) -> np.ndarray:
        """The simulated rotor speeds ``w_i = d_i s_i`` [rad/s], (B, n), signed as the commands."""
        return self.x[:, 12:] * self._dirs

    def keep(self, index: np.ndarray) -> None:
        """Drop every member not in ``index`` (used to stop stepping diverged runs).

        Parameters
        ----------
        index : ndarray of int
            The rows of the state (airframe and rotors) and of ``last_step_saturated`` to keep.
        """
        self.x = np.ascontiguousarray(self.x[np.asarray(index)])
        self.last_step_saturated = self.last_step_saturated[np.asarray(index)]
        self.batch_size = int(self.x.shape[0])
        if self.batch_size < 1:
            raise FblError("RotorPlant.keep: no members left")
