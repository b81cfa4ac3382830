"""Fixed-step explicit integrators and an adaptive cross-check.

``f(t, x)`` returns dx/dt for a batch ``x`` of shape (B, n); inputs that are
functions of time are evaluated inside ``f`` at each stage time, so a
rotor-speed input ``u(t)`` is seen by every stage exactly as Simulink's
fixed-step solvers see it.

* ``euler``: explicit Euler, order 1.
* ``ode3``: Bogacki-Shampine, order 3 (Simulink's default fixed-step solver,
  most likely the paper's: Tables 1-2 show the c-E-L error falling ~1000x for a
  10x smaller step).
* ``rk4``: classical Runge-Kutta, order 4.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fbl.errors import check_choice, check_positive

__all__ = ["INTEGRATORS", "ORDER", "step", "euler_step", "ode3_step", "rk4_step", "solve_ivp_reference"]

Rhs = Callable[[float, np.ndarray], np.ndarray]


def euler_step(f: Rhs, t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One explicit Euler step."""
    return x + h * f(t, x)


def ode3_step(f: Rhs, t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One Bogacki-Shampine step (the third-order solution; no error control)."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, x + 0.5 * h * k1)
    k3 = f(t + 0.75 * h, x + 0.75 * h * k2)
    return x + h * ((2.0 / 9.0) * k1 + (1.0 / 3.0) * k2 + (4.0 / 9.0) * k3)


def rk4_step(f: Rhs, t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, x + 0.5 * h * k1)
    k3 = f(t + 0.5 * h, x + 0.5 * h * k2)
    k4 = f(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


_STEPS = {"euler": euler_step, "ode3": ode3_step, "rk4": rk4_step}
INTEGRATORS = tuple(_STEPS)
ORDER = {"euler": 1, "ode3": 3, "rk4": 4}
"""Global order of accuracy of each fixed-step method."""


def step(method: str) -> Callable[[Rhs, float, np.ndarray, float], np.ndarray]:
    """The one-step function of the fixed-step method called ``method``."""
    check_choice("integrator", method, INTEGRATORS)
    return _STEPS[method]


def solve_ivp_reference(f: Rhs, x0: np.ndarray, t_eval: np.ndarray, rtol: float = 1e-10,
                        atol: float = 1e-12) -> np.ndarray:
    """Adaptive reference solution with :func:`scipy.integrate.solve_ivp` (DOP853).

    ``x0`` is (B, n); returns (len(t_eval), B, n).  Used to cross-check the
    fixed-step methods; the batch is flattened into one ODE system.
    """
    from scipy.integrate import solve_ivp

    check_positive("rtol", rtol)
    x0 = np.asarray(x0, dtype=float)
    shape = x0.shape
    sol = solve_ivp(lambda t, y: f(t, y.reshape(shape)).ravel(), (t_eval[0], t_eval[-1]), x0.ravel(),
                    method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol)
    return sol.y.T.reshape((len(t_eval),) + shape)
