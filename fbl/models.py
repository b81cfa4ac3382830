"""The three multirotor dynamics models: N-E, literature E-L and corrected E-L.

* N-E (eqs. 2-3): state ``x = [p, v, eta, omega]`` with body velocity v and body
  rates omega; ``p_dot = R v``, ``eta_dot = W^-1 omega`` (eq. 10).
* literature E-L (eqs. 4-5, 12): state ``q = [p, p_dot, eta, eta_dot]``,
  ``J_R eta_ddot + C eta_dot = M``.
* corrected E-L, c-E-L (eq. 32): same state, ``J_R eta_ddot + C eta_dot = W^T M``.

``J_R = W^T J W`` (eq. 13).  ``C eta_dot`` is computed from the Lagrangian
``L = 1/2 omega^T J omega`` as ``dJ_R/dt eta_dot - 1/2 d(eta_dot^T J_R eta_dot)/d eta``
(eq. 14 with the printed J_R read as its time derivative).

The rotor gyroscopic torque ``tau_g = -omega x h_r`` (h_r the rotors' angular
momentum, body frame) enters every model: added to M in N-E and E-L, and
premultiplied by W^T together with M in c-E-L, as the paper says in 4.2.
Position dynamics (eqs. 5, 7) are the same in all three.

All right-hand sides are batch-first: ``x`` (B, 12), rotor speeds (B, n).
They never raise on a singular attitude (a batched run must not die because
one member did); the simulation loop checks ``det W`` and stops that member.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fbl import kinematics as kin
from fbl.errors import check_choice
from fbl.vehicle import Vehicle

__all__ = [
    "MODELS",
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
E3 = np.array([0.0, 0.0, 1.0])


def _mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", A, x)


def _mtv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("...ji,...j->...i", A, x)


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
    eta_dot = np.asarray(eta_dot, dtype=float)
    Wm = kin.W(eta, sequence)
    dW = kin.dW_deta(eta, sequence)
    Wd = np.einsum("...kij,...k->...ij", dW, eta_dot)
    omega = _mv(Wm, eta_dot)
    Jomega = _mv(J, omega)
    jr_dot_etadot = _mtv(Wd, Jomega) + _mtv(Wm, _mv(J, _mv(Wd, eta_dot)))
    half_grad = np.einsum("...i,...kij,...j->...k", Jomega, dW, eta_dot)
    return jr_dot_etadot - half_grad


def coriolis_closed_form(eta: np.ndarray, eta_dot: np.ndarray, J: np.ndarray,
                         sequence: str = kin.DEFAULT_SEQUENCE) -> np.ndarray:
    """The closed form ``C eta_dot = W^T (J W_dot eta_dot + omega x J omega)``, valid for constant symmetric J.

    Used as an independent check of :func:`coriolis` (eqs. 11 and 30 combined).
    """
    eta_dot = np.asarray(eta_dot, dtype=float)
    Wm = kin.W(eta, sequence)
    omega = _mv(Wm, eta_dot)
    inner = _mv(J, _mv(kin.W_dot(eta, eta_dot, sequence), eta_dot)) + np.cross(omega, _mv(J, omega))
    return _mtv(Wm, inner)


def gyroscopic_torque(omega: np.ndarray, h_r: np.ndarray) -> np.ndarray:
    """Rotor gyroscopic torque on the airframe ``tau_g = -omega x h_r`` [N m], shape (..., 3)."""
    return -np.cross(omega, h_r)


def generalized_state(p: np.ndarray, p_dot: np.ndarray, eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """Stack [p, p_dot, eta, eta_dot] into the generalized state q, shape (..., 12)."""
    return np.concatenate([p, p_dot, eta, eta_dot], axis=-1)


@dataclass(frozen=True, eq=False)
class Model:
    """A dynamics model of one vehicle under one Euler sequence.

    ``rhs(x, rotor_speeds)`` gives dx/dt for the model's own state;
    ``to_generalized`` / ``from_generalized`` convert to and from the common
    state ``q = [p, p_dot, eta, eta_dot]`` in which results are compared.
    """

    vehicle: Vehicle
    sequence: str = kin.DEFAULT_SEQUENCE
    name: str = "?"

    def __post_init__(self) -> None:
        object.__setattr__(self, "sequence", kin.check_sequence(self.sequence))

    def rhs(self, x: np.ndarray, rotor_speeds: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_generalized(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float)

    def from_generalized(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(q, dtype=float)

    def _forces(self, rotor_speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T, M = self.vehicle.wrench(rotor_speeds)
        return T, M, self.vehicle.rotor_momentum(rotor_speeds)

    def _translational(self, eta: np.ndarray, T: np.ndarray) -> np.ndarray:
        """p_ddot = T R e3 / m - g e3 (eqs. 5, 7)."""
        veh = self.vehicle
        acc = kin.rotation(eta, self.sequence)[..., :, 2] * (T / veh.mass)[..., None]
        acc[..., 2] -= veh.gravity
        return acc


class NewtonEuler(Model):
    """N-E model (eqs. 2-3) with state ``[p, v_body, eta, omega]``."""

    def __init__(self, vehicle: Vehicle, sequence: str = kin.DEFAULT_SEQUENCE) -> None:
        super().__init__(vehicle, sequence, "ne")

    def rhs(self, x: np.ndarray, rotor_speeds: np.ndarray) -> np.ndarray:
        veh = self.vehicle
        v, eta, omega = x[..., 3:6], x[..., 6:9], x[..., 9:12]
        T, M, h_r = self._forces(rotor_speeds)
        R = kin.rotation(eta, self.sequence)
        J = veh.inertia
        dx = np.empty_like(x)
        dx[..., 0:3] = _mv(R, v)
        g_body = veh.gravity * R[..., 2, :]  # g R^T e3
        dx[..., 3:6] = -np.cross(omega, v) - g_body
        dx[..., 5] += T / veh.mass
        dx[..., 6:9] = np.linalg.solve(kin.W(eta, self.sequence), omega[..., None])[..., 0]
        torque = M + gyroscopic_torque(omega, h_r) - np.cross(omega, _mv(J, omega))
        dx[..., 9:12] = np.linalg.solve(J, torque[..., None])[..., 0]
        return dx

    def to_generalized(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        eta = x[..., 6:9]
        p_dot = _mv(kin.rotation(eta, self.sequence), x[..., 3:6])
        eta_dot = np.linalg.solve(kin.W(eta, self.sequence), x[..., 9:12, None])[..., 0]
        return generalized_state(x[..., 0:3], p_dot, eta, eta_dot)

    def from_generalized(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        eta = q[..., 6:9]
        v = _mtv(kin.rotation(eta, self.sequence), q[..., 3:6])
        omega = _mv(kin.W(eta, self.sequence), q[..., 9:12])
        return np.concatenate([q[..., 0:3], v, eta, omega], axis=-1)


class _EulerLagrange(Model):
    """Shared E-L machinery; subclasses choose the generalized torque."""

    def generalized_torque(self, Wm: np.ndarray, torque: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def rhs(self, x: np.ndarray, rotor_speeds: np.ndarray) -> np.ndarray:
        veh = self.vehicle
        eta, eta_dot = x[..., 6:9], x[..., 9:12]
        T, M, h_r = self._forces(rotor_speeds)
        Wm = kin.W(eta, self.sequence)
        omega = _mv(Wm, eta_dot)
        J_R = np.swapaxes(Wm, -1, -2) @ veh.inertia @ Wm
        tau = self.generalized_torque(Wm, M + gyroscopic_torque(omega, h_r))
        dx = np.empty_like(x)
        dx[..., 0:3] = x[..., 3:6]
        dx[..., 3:6] = self._translational(eta, T)
        dx[..., 6:9] = eta_dot
        rhs = tau - coriolis(eta, eta_dot, veh.inertia, self.sequence)
        dx[..., 9:12] = np.linalg.solve(J_R, rhs[..., None])[..., 0]
        return dx


class LiteratureEL(_EulerLagrange):
    """Literature E-L model (eqs. 4, 12): ``J_R eta_ddot + C eta_dot = M``."""

    def __init__(self, vehicle: Vehicle, sequence: str = kin.DEFAULT_SEQUENCE) -> None:
        super().__init__(vehicle, sequence, "el")

    def generalized_torque(self, Wm: np.ndarray, torque: np.ndarray) -> np.ndarray:
        return torque


class CorrectedEL(_EulerLagrange):
    """Corrected E-L model, c-E-L (eq. 32): ``J_R eta_ddot + C eta_dot = W^T M``."""

    def __init__(self, vehicle: Vehicle, sequence: str = kin.DEFAULT_SEQUENCE) -> None:
        super().__init__(vehicle, sequence, "cel")

    def generalized_torque(self, Wm: np.ndarray, torque: np.ndarray) -> np.ndarray:
        return _mtv(Wm, torque)


_CLASSES = {"ne": NewtonEuler, "el": LiteratureEL, "cel": CorrectedEL}


def make_model(name: str, vehicle: Vehicle, sequence: str = kin.DEFAULT_SEQUENCE) -> Model:
    """The model called ``name`` (``ne``, ``el`` or ``cel``) for ``vehicle`` and ``sequence``."""
    check_choice("model", name, MODELS)
    return _CLASSES[name](vehicle, sequence)
