"""Analytic plants: one of the dynamics models integrated with a fixed-step method.

``AnalyticPlant(vehicle, model="ne")`` is the Newton-Euler truth plant; the
E-L and c-E-L models can be plants too.  Implements :class:`plants.base.Plant` and offers the
fused closed loop (:meth:`AnalyticPlant.fused_loop`, the kernel :func:`fbl.kernels.loop._run_block`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fbl.dynamics import integrators
from fbl.dynamics import kinematics as kin
from fbl.dynamics.integrators import substeps
from fbl.dynamics.models import make_model
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError, check_finite
from fbl.kernels.integrate import _advance_into_k
from fbl.kernels.layout import STATE_SIZE, VehicleArrays
from fbl.kernels.loop import _run_block
from plants.base import PLANT_STEP_MAX, FusedLoop

__all__ = ["AnalyticPlant", "substeps", "check_plant_args"]


def check_plant_args(batch_size: object, plant_step: object, integrator: str) -> tuple[int, float, str]:
    """(B, plant_step [s], integrator) of an analytic plant, validated: B an integer >= 1, plant_step in
    (0, PLANT_STEP_MAX] = (0, 0.05] s.

    Parameters
    ----------
    batch_size : int
        B, >= 1.
    plant_step : float
        The plant's integration step [s], in (0, PLANT_STEP_MAX].
    integrator : str
        A fixed-step method (:data:`fbl.dynamics.integrators.INTEGRATORS`).

    Returns
    -------
    tuple of (int, float, str)
    """
    if isinstance(batch_size, bool) or not isinstance(batch_size, int | np.integer) or batch_size < 1:
        raise ParameterError("batch_size", batch_size, "an integer >= 1")
    plant_step = float(check_finite("plant_step", plant_step))
    if not 0 < plant_step <= PLANT_STEP_MAX:
        raise ParameterError("plant_step", plant_step, f"a plant step in (0, {PLANT_STEP_MAX}] s")
    integrators.step(integrator)  # validates the name
    return int(batch_size), plant_step, integrator


@njit(cache=True, error_model="numpy")
def _advance_b(method: int, model: int, x: np.ndarray, w: np.ndarray, h: float, n: int, veh: VehicleArrays,
               ax: np.ndarray) -> np.ndarray:
    """n steps of size h [s] of integrator ``method`` and model ``model`` for every member of x (B, 12), the rotor
    speeds w (B, n) [rad/s] held, of vehicle ``veh`` in the Euler axes ``ax`` (3,); a new array."""
    out = x.copy()
    axt = (ax[0], ax[1], ax[2])
    mass, g, J, A, j_r, dirs = veh.mass, veh.gravity, veh.J, veh.A, veh.j_r, veh.dirs
    for b in range(x.shape[0]):
        _advance_into_k(method, model, out[b], w[b], h, n, mass, g, J, A, j_r, dirs, axt)
    return out


class AnalyticPlant:
    """A batch of B vehicles integrated with one of the analytic models.

    Parameters
    ----------
    vehicle : Vehicle
    batch_size : int
    model : {"ne", "el", "cel"}
        ``ne`` (default) is the truth plant.
    sequence : str
        Euler sequence of the observed eta (the model's own coordinates use it too).
    plant_step : float, default 1e-3
        The model's integration step [s] (kept as the attribute ``plant_step``,
        :class:`plants.base.FixedStep`): every ``step(dt)`` is a whole number of them.
    integrator : {"euler", "ode3", "rk4"}
    """

    def __init__(self, vehicle: Vehicle, batch_size: int = 1, model: str = "ne",
                 sequence: str = kin.DEFAULT_SEQUENCE, plant_step: float = 1e-3, integrator: str = "rk4") -> None:
        self.vehicle = vehicle
        self.sequence = kin.check_sequence(sequence)
        self.batch_size, self.plant_step, self.integrator = check_plant_args(batch_size, plant_step, integrator)
        self.model = make_model(model, vehicle, self.sequence)
        self.time = 0.0
        self.x = np.zeros((self.batch_size, 12))

    def reset(self, q0: np.ndarray) -> None:
        """Set every vehicle's generalized state and the time to 0.

        Parameters
        ----------
        q0 : ndarray, shape (B, 12) or (12,)
            [p, p_dot, eta, eta_dot] (m, m/s, rad, rad/s), as :meth:`plants.base.Plant.reset`; converted to the
            model's coordinates, one (12,) state for every member.
        """
        q0 = np.broadcast_to(check_finite("q0", q0), (self.batch_size, 12))
        self.x = self.model.from_generalized(np.array(q0))
        self.time = 0.0

    def step(self, rotor_speeds: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` (a whole number of plant steps) holding ``rotor_speeds``.

        Parameters
        ----------
        rotor_speeds : ndarray, shape (B, n)
            Commands [rad/s]; their wrench A w^2 (eq. 3) acts through all ``dt / plant_step`` steps.
        dt : float
            [s], a control period (:func:`substeps` refuses one that is not a whole number of plant steps).
        """
        n = substeps(dt, self.plant_step)
        w = np.ascontiguousarray(rotor_speeds, dtype=float)
        self.x = _advance_b(integrators.METHOD_ID[self.integrator], self.model.model_id, self.x, w, dt / n, n,
                            self.model.vehicle.kernel_arrays(), kin.axes(self.model.sequence))
        self.time += dt

    def observe(self) -> np.ndarray:
        """The generalized state q (B, 12) [p, p_dot, eta, eta_dot]."""
        return self.model.to_generalized(self.x)

    def keep(self, index: np.ndarray) -> None:
        """Drop every member not in ``index`` (used to stop stepping diverged runs).

        Parameters
        ----------
        index : ndarray of int
            The rows of the state x to keep (positions in the current batch).
        """
        self.x = self.x[index]
        self.batch_size = int(self.x.shape[0])

    def fused_loop(self, period: float) -> FusedLoop:
        """This plant inside the fused closed loop (:class:`plants.base.FusedLoop`): the kernel
        :func:`fbl.kernels.loop._run_block` integrates the plant's model with its method, ``substeps`` steps of
        ``period / substeps`` per control period [s] (a multiple of the plant step).

        Parameters
        ----------
        period : float
            The control period h [s], ``substeps`` model steps.

        Returns
        -------
        FusedLoop
            Without rotor constants (the state is the model's 12 entries).
        """
        return FusedLoop(_run_block, integrators.METHOD_ID[self.integrator], self.model.model_id,
                         substeps(period, self.plant_step))

    def model_state(self) -> np.ndarray:
        """The state x (B, 12) in the model's own coordinates (N-E: ``[p, v_body, eta, omega]``,
        :data:`fbl.kernels.layout.X_ETA` ...; E-L: q), a copy."""
        return self.x.copy()

    def set_model_state(self, x: np.ndarray, time: float) -> None:
        """Take the state x (B, 12) in the model's coordinates (as :meth:`model_state` gives it) and the time [s]
        (what the fused loop hands back after advancing the plant inside its kernel).

        Parameters
        ----------
        x : ndarray, shape (B, 12)
            The state in the model's coordinates (N-E: ``[p, v_body, eta, omega]``; E-L: q).
        time : float
            The plant's time [s].
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (self.batch_size, STATE_SIZE):
            raise ParameterError("x", x.shape, f"shape ({self.batch_size}, {STATE_SIZE})")
        self.x = x
        self.time = float(time)
