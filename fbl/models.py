"""The three multirotor dynamics models: N-E, literature E-L and corrected E-L.

* N-E (eqs. 2-3): state ``x = [p, v, eta, omega]`` with body velocity v and body
  rates omega; ``p_dot = R v``, ``eta_dot = W^-1 omega`` (eq. 10).
* literature E-L (eqs. 4-5, 12): state ``q = [p, p_dot, eta, eta_dot]``,
  ``J_R eta_ddot + C eta_dot = M``.
* corrected E-L, c-E-L (eq. 32): same state, ``J_R eta_ddot + C eta_dot = W^T M``.

``J_R = W^T J W`` (eq. 13).  ``C eta_dot`` is computed from the Lagrangian
``L = 1/2 omega^T J omega`` as ``dJ_R/dt eta_dot - 1/2 d(eta_dot^T J_R eta_dot)/d eta``
(eq. 14 with the printed J_R read as its time derivative).

The rotor gyroscopic torque ``tau_g = -omega x h_r`` (``h_r = J_r sum_i d_i w_i e3``,
the rotors' angular momentum relative to the airframe, body frame) enters every
model: added to M in N-E and E-L, and premultiplied by W^T together with M in
c-E-L, as the paper says in 4.2.  Position dynamics (eqs. 5, 7) are the same in all three.

Each right-hand side is one numba kernel on one vehicle (``_rhs_k``), shared
by the batch wrappers here, the analytic plant and the fused closed loop.  They
never raise on a singular attitude (a batched run must not die because one
member did); the simulation loop checks ``det W`` and stops that member.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from fbl import kinematics as kin
from fbl.errors import ParameterError, check_choice
from fbl.kinematics import _cross_k, _rotation_k, _solve3_k, _W_dot_k, _W_k
from fbl.vehicle import Vehicle

__all__ = [
    "MODELS",
    "MODEL_ID",
    "rotated_inertia",
    "coriolis",
    "coriolis_closed_form",
    "gyroscopic_torque",
    "Model",
    "NewtonEuler",
    "LiteratureEL",
    "CorrectedEL",
    "make_model",
    "generalized_state",
]

MODELS = ("ne", "el", "cel")
MODEL_ID = {"ne": 0, "el": 1, "cel": 2}
"""Integer codes of the models inside the kernels."""


# ----------------------------------------------------------------- kernels
@njit(cache=True, error_model="numpy")
def _coriolis_k(Wm: np.ndarray, eta_dot: np.ndarray, J: np.ndarray) -> np.ndarray:
    """C eta_dot from the Lagrangian, for W = Wm (eq. 14 with dJ_R/dt).

    ``dJ_R/dt eta_dot = W_dot^T J omega + W^T J W_dot eta_dot`` and
    ``1/2 d(eta_dot^T J_R eta_dot)/d eta_k = (J omega) . (dW/d eta_k eta_dot)``.
    """
    Wd = _W_dot_k(Wm, eta_dot)
    omega = Wm @ eta_dot
    Jw = J @ omega
    jr_dot = Wd.T @ Jw + Wm.T @ (J @ (Wd @ eta_dot))
    # dW/d eta_0 eta_dot = eta_dot1 (-c0 x c1) + eta_dot2 (-c0 x c2); dW/d eta_1 eta_dot = eta_dot2 (-c1 x c2)
    c0, c1, c2 = Wm[:, 0].copy(), Wm[:, 1].copy(), Wm[:, 2].copy()
    d0 = -(eta_dot[1] * _cross_k(c0, c1) + eta_dot[2] * _cross_k(c0, c2))
    d1 = -eta_dot[2] * _cross_k(c1, c2)
    out = jr_dot.copy()
    out[0] -= Jw @ d0
    out[1] -= Jw @ d1
    return out


@njit(cache=True, error_model="numpy")
def _wrench_k(w: np.ndarray, A: np.ndarray) -> np.ndarray:
    """[T, M1, M2, M3] = A w^2."""
    return A @ (w * w)


@njit(cache=True, error_model="numpy")
def _rhs_k(model: int, x: np.ndarray, w: np.ndarray, mass: float, g: float, J: np.ndarray,
           A: np.ndarray, j_r: float, dirs: np.ndarray, ax: np.ndarray) -> np.ndarray:
    """dx/dt of one vehicle for model 0 (N-E), 1 (E-L) or 2 (c-E-L)."""
    tm = _wrench_k(w, A)
    T = tm[0]
    M = tm[1:].copy()
    h_r = np.zeros(3)
    h_r[2] = j_r * (dirs @ w)
    eta = x[6:9].copy()
    R = _rotation_k(eta, ax)
    Wm = _W_k(eta, ax)
    dx = np.empty(12)
    if model == 0:
        v = x[3:6].copy()
        omega = x[9:12].copy()
        dx[0:3] = R @ v
        dx[3:6] = -_cross_k(omega, v) - g * R[2, :]
        dx[5] += T / mass
        dx[6:9] = _solve3_k(Wm, omega)
        torque = M - _cross_k(omega, h_r) - _cross_k(omega, J @ omega)
        dx[9:12] = _solve3_k(J, torque)
    else:
        eta_dot = x[9:12].copy()
        omega = Wm @ eta_dot
        tau = M - _cross_k(omega, h_r)
        if model == 2:
            tau = Wm.T @ tau
        J_R = Wm.T @ J @ Wm
        dx[0:3] = x[3:6]
        dx[3:6] = (T / mass) * R[:, 2]
        dx[5] -= g
        dx[6:9] = eta_dot
        dx[9:12] = _solve3_k(J_R, tau - _coriolis_k(Wm, eta_dot, J))
    return dx


@njit(cache=True, error_model="numpy")
def _to_generalized_k(model: int, x: np.ndarray, ax: np.ndarray) -> np.ndarray:
    if model != 0:
        return x.copy()
    eta = x[6:9].copy()
    q = x.copy()
    q[3:6] = _rotation_k(eta, ax) @ x[3:6]
    q[9:12] = _solve3_k(_W_k(eta, ax), x[9:12].copy())
    return q


@njit(cache=True, error_model="numpy")
def _from_generalized_k(model: int, q: np.ndarray, ax: np.ndarray) -> np.ndarray:
    if model != 0:
        return q.copy()
    eta = q[6:9].copy()
    x = q.copy()
    x[3:6] = _rotation_k(eta, ax).T @ q[3:6]
    x[9:12] = _W_k(eta, ax) @ q[9:12]
    return x


@njit(cache=True, error_model="numpy")
def _rhs_b(model: int, x: np.ndarray, w: np.ndarray, mass: float, g: float, J: np.ndarray, A: np.ndarray,
           j_r: float, dirs: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    for b in range(x.shape[0]):
        out[b] = _rhs_k(model, x[b], w[b], mass, g, J, A, j_r, dirs, ax)
    return out


@njit(cache=True, error_model="numpy")
def _convert_b(model: int, x: np.ndarray, ax: np.ndarray, to_generalized: bool) -> np.ndarray:
    out = np.empty_like(x)
    for b in range(x.shape[0]):
        out[b] = _to_generalized_k(model, x[b], ax) if to_generalized else _from_generalized_k(model, x[b], ax)
    return out


@njit(cache=True, error_model="numpy")
def _coriolis_b(eta: np.ndarray, eta_dot: np.ndarray, J: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty_like(eta)
    for b in range(eta.shape[0]):
        out[b] = _coriolis_k(_W_k(eta[b], ax), eta_dot[b], J)
    return out


# ---------------------------------------------------------- public functions
def _pair(eta: np.ndarray, eta_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    eta, eta_dot = np.broadcast_arrays(np.asarray(eta, dtype=float), np.asarray(eta_dot, dtype=float))
    if eta.shape[-1:] != (3,):
        raise ParameterError("eta", eta.shape, "arrays whose last axis has length 3")
    lead = eta.shape[:-1]
    return np.ascontiguousarray(eta.reshape(-1, 3)), np.ascontiguousarray(eta_dot.reshape(-1, 3)), lead


def rotated_inertia(eta: np.ndarray, J: np.ndarray, sequence: str = kin.DEFAULT_SEQUENCE) -> np.ndarray:
    """J_R(eta) = W^T J W [kg m^2] (eq. 13), shape (..., 3, 3)."""
    Wm = kin.W(eta, sequence)
    return np.swapaxes(Wm, -1, -2) @ J @ Wm


def coriolis(eta: np.ndarray, eta_dot: np.ndarray, J: np.ndarray,
             sequence: str = kin.DEFAULT_SEQUENCE) -> np.ndarray:
    """C(eta, eta_dot) eta_dot [N m] from the Lagrangian (eq. 14, corrected), shape (..., 3).

    ``C eta_dot = dJ_R/dt eta_dot - 1/2 d(eta_dot^T J_R eta_dot)/d eta`` with
    ``dJ_R/dt = W_dot^T J W + W^T J W_dot`` and
    ``d(eta_dot^T J_R eta_dot)/d eta_k = 2 omega^T J (dW/d eta_k) eta_dot``.
    """
    e, ed, lead = _pair(eta, eta_dot)
    J = np.ascontiguousarray(J, dtype=float)
    return _coriolis_b(e, ed, J, kin.axes(sequence)).reshape(lead + (3,))


def coriolis_closed_form(eta: np.ndarray, eta_dot: np.ndarray, J: np.ndarray,
                         sequence: str = kin.DEFAULT_SEQUENCE) -> np.ndarray:
    """The closed form ``C eta_dot = W^T (J W_dot eta_dot + omega x J omega)``, valid for constant symmetric J.

    An independent check of :func:`coriolis` (eqs. 11 and 30 combined); plain numpy.
    """
    eta_dot = np.asarray(eta_dot, dtype=float)
    Wm = kin.W(eta, sequence)
    omega = np.einsum("...ij,...j->...i", Wm, eta_dot)
    Wd_etad = np.einsum("...ij,...j->...i", kin.W_dot(eta, eta_dot, sequence), eta_dot)
    inner = np.einsum("ij,...j->...i", J, Wd_etad) + np.cross(omega, np.einsum("ij,...j->...i", J, omega))
    return np.einsum("...ji,...j->...i", Wm, inner)


def gyroscopic_torque(omega: np.ndarray, h_r: np.ndarray) -> np.ndarray:
    """Rotor gyroscopic torque on the airframe ``tau_g = -omega x h_r`` [N m], shape (..., 3)."""
    return -kin.cross(np.asarray(omega, dtype=float), np.asarray(h_r, dtype=float))


def generalized_state(p: np.ndarray, p_dot: np.ndarray, eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """Stack [p, p_dot, eta, eta_dot] into the generalized state q, shape (..., 12)."""
    return np.concatenate([p, p_dot, eta, eta_dot], axis=-1)


@dataclass(frozen=True, eq=False)
class Model:
    """A dynamics model of one vehicle under one Euler sequence.

    ``rhs(x, rotor_speeds)`` gives dx/dt (B, 12) for the model's own state x (B, 12)
    and rotor speeds (B, n) [rad/s]; ``to_generalized`` / ``from_generalized``
    convert to and from the common state ``q = [p, p_dot, eta, eta_dot]``.
    """

    vehicle: Vehicle
    sequence: str = kin.DEFAULT_SEQUENCE
    name: str = "ne"

    def __post_init__(self) -> None:
        object.__setattr__(self, "sequence", kin.check_sequence(self.sequence))
        check_choice("model", self.name, MODELS)

    @property
    def model_id(self) -> int:
        return MODEL_ID[self.name]

    @property
    def kernel_args(self) -> tuple:
        """(mass, g, J, A, J_r, directions, axes): what the kernels need of the vehicle and sequence."""
        v = self.vehicle
        return (v.mass, v.gravity, np.ascontiguousarray(v.inertia), np.ascontiguousarray(v.allocation),
                v.rotor_inertia, np.ascontiguousarray(v.rotor_directions), kin.axes(self.sequence))

    def rhs(self, x: np.ndarray, rotor_speeds: np.ndarray) -> np.ndarray:
        x2 = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=float)))
        w2 = np.ascontiguousarray(np.broadcast_to(np.asarray(rotor_speeds, dtype=float),
                                                  (x2.shape[0], self.vehicle.n_rotors)))
        out = _rhs_b(self.model_id, x2, w2, *self.kernel_args)
        return out.reshape(np.shape(x))

    def to_generalized(self, x: np.ndarray) -> np.ndarray:
        x2 = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=float)))
        return _convert_b(self.model_id, x2, kin.axes(self.sequence), True).reshape(np.shape(x))

    def from_generalized(self, q: np.ndarray) -> np.ndarray:
        q2 = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=float)))
        return _convert_b(self.model_id, q2, kin.axes(self.sequence), False).reshape(np.shape(q))


def NewtonEuler(vehicle: Vehicle, sequence: str = kin.DEFAULT_SEQUENCE) -> Model:
    """N-E model (eqs. 2-3) with state ``[p, v_body, eta, omega]``."""
    return Model(vehicle, sequence, "ne")


def LiteratureEL(vehicle: Vehicle, sequence: str = kin.DEFAULT_SEQUENCE) -> Model:
    """Literature E-L model (eqs. 4, 12): ``J_R eta_ddot + C eta_dot = M``."""
    return Model(vehicle, sequence, "el")


def CorrectedEL(vehicle: Vehicle, sequence: str = kin.DEFAULT_SEQUENCE) -> Model:
    """Corrected E-L model, c-E-L (eq. 32): ``J_R eta_ddot + C eta_dot = W^T M``."""
    return Model(vehicle, sequence, "cel")


def make_model(name: str, vehicle: Vehicle, sequence: str = kin.DEFAULT_SEQUENCE) -> Model:
    """The model called ``name`` (``ne``, ``el`` or ``cel``) for ``vehicle`` and ``sequence``."""
    check_choice("model", name, MODELS)
    return Model(vehicle, sequence, name)
