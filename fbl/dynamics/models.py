"""The three multirotor dynamics models: N-E, literature E-L and corrected E-L.

* N-E (eqs. 2-3): state ``x = [p, v, eta, omega]`` with body velocity v and body
  rates omega; ``p_dot = R v``, ``eta_dot = W^-1 omega`` (eq. 10).
* literature E-L (eqs. 4-5, 12): state ``q = [p, p_dot, eta, eta_dot]``,
  ``J_R eta_ddot + C eta_dot = M`` with the angles named by body axis, as its authors write it; in fbl's eta
  order (rotation order) that is ``J_R eta_ddot + C eta_dot = W(0)^T M``, W(0) the permutation of
  :func:`fbl.dynamics.kinematics.body_axis_map` (the identity for ZYX).  Tait-Bryan sequences only.
* corrected E-L, c-E-L (eq. 32): same state, ``J_R eta_ddot + C eta_dot = W^T M``.

``J_R = W^T J W`` (eq. 13).  ``C eta_dot`` is computed from the Lagrangian
``L = 1/2 omega^T J omega`` as ``dJ_R/dt eta_dot - 1/2 d(eta_dot^T J_R eta_dot)/d eta``
(eq. 14 with the printed J_R read as its time derivative).

The rotor gyroscopic torque ``tau_g = -omega x h_r`` (``h_r = J_r sum_i d_i w_i e3``,
the rotors' angular momentum relative to the airframe, body frame) enters every
model: added to M in N-E and E-L, and premultiplied by W^T together with M in
c-E-L, as the paper says in 4.2.  Position dynamics (eqs. 5, 7) are the same in all three.

Each right-hand side is one numba kernel on one vehicle (``_rhs_into_k`` of the
kernel layer, :mod:`fbl.kernels.dynamics`: allocation-free, writing dx into a buffer;
``_rhs_k`` returns a new array), shared by the batch wrappers here, the analytic plant, the open-loop study and
the fused closed loop.  They
never raise on a singular attitude (a batched run must not die because one
member did); the simulation loop checks ``det W`` and stops that member.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numba import njit

from fbl.dynamics import kinematics as kin
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError, check_choice
from fbl.kernels.algebra import _m3, _store_v3, _v3
from fbl.kernels.dynamics import _convert_b, _coriolis_k, _rhs_into_k
from fbl.kernels.euler import _W_k
from fbl.kernels.handover import ModelId

__all__ = [
    "MODELS",
    "MODEL_ID",
    "rotated_inertia",
    "coriolis",
    "coriolis_closed_form",
    "gyroscopic_torque",
    "Model",
    "ModelConstructor",
    "NewtonEuler",
    "LiteratureEL",
    "CorrectedEL",
    "make_model",
    "generalized_state",
]

MODELS = ("ne", "el", "cel")
MODEL_ID = {"ne": ModelId.NE, "el": ModelId.EL, "cel": ModelId.CEL}
"""Codes of the models inside the kernels: the id map :class:`fbl.kernels.handover.ModelId` (shared with
:data:`fbl.control.compensation.COMPENSATION_ID`)."""


# ----------------------------------------------------------- batch wrappers
@njit(cache=True, error_model="numpy")
def _rhs_b(model: int, x: np.ndarray, w: np.ndarray, mass: float, g: float, J: np.ndarray, A: np.ndarray,
           j_r: float, dirs: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    axt = (ax[0], ax[1], ax[2])  # the axes as the fused loops hand them on: one compiled signature of the callees
    for b in range(x.shape[0]):
        _rhs_into_k(model, x[b], w[b], mass, g, J, A, j_r, dirs, axt, out[b])
    return out


@njit(cache=True, error_model="numpy")
def _coriolis_b(eta: np.ndarray, eta_dot: np.ndarray, J: np.ndarray, ax: np.ndarray) -> np.ndarray:
    out = np.empty_like(eta)
    Jm = _m3(J)
    axt = (ax[0], ax[1], ax[2])  # the axes as the fused loops hand them on: one compiled signature of the callees
    for b in range(eta.shape[0]):
        _store_v3(out[b], _coriolis_k(_W_k(_v3(eta[b]), axt), _v3(eta_dot[b]), Jm))
    return out


# ---------------------------------------------------------- public functions
def _pair(eta: np.ndarray, eta_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    eta, eta_dot = np.broadcast_arrays(np.asarray(eta, dtype=float), np.asarray(eta_dot, dtype=float))
    if eta.shape[-1:] != (3,):
        raise ParameterError("eta", eta.shape, "arrays whose last axis has length 3")
    lead = eta.shape[:-1]
    return np.ascontiguousarray(eta.reshape(-1, 3)), np.ascontiguousarray(eta_dot.reshape(-1, 3)), lead


def rotated_inertia(eta: np.ndarray, J: np.ndarray, sequence: str = kin.DEFAULT_SEQUENCE) -> np.ndarray:
    """J_R(eta) = W^T J W [kg m^2] (eq. 13).

    Parameters
    ----------
    eta, J, sequence
        As for :func:`coriolis`: Euler angles [rad] (..., 3), body inertia [kg m^2] (3, 3), Euler sequence.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    Wm = kin.W(eta, sequence)
    return np.swapaxes(Wm, -1, -2) @ J @ Wm


def coriolis(eta: np.ndarray, eta_dot: np.ndarray, J: np.ndarray,
             sequence: str = kin.DEFAULT_SEQUENCE) -> np.ndarray:
    """C(eta, eta_dot) eta_dot [N m] from the Lagrangian (eq. 14, corrected).

    ``C eta_dot = dJ_R/dt eta_dot - 1/2 d(eta_dot^T J_R eta_dot)/d eta`` with
    ``dJ_R/dt = W_dot^T J W + W^T J W_dot`` and
    ``d(eta_dot^T J_R eta_dot)/d eta_k = 2 omega^T J (dW/d eta_k) eta_dot``.

    Parameters
    ----------
    eta : ndarray, shape (..., 3)
        Euler angles [rad] (order of :mod:`fbl.dynamics.kinematics`: for ZYX [phi, theta, psi]).
    eta_dot : ndarray, shape (..., 3)
        Euler-angle rates [rad/s].
    J : ndarray, shape (3, 3)
        Body inertia matrix [kg m^2] (constant, symmetric).
    sequence : str, default "ZYX"
        Euler sequence of eta (one of :data:`fbl.dynamics.kinematics.SEQUENCES`).

    Returns
    -------
    ndarray, shape (..., 3)
    """
    e, ed, lead = _pair(eta, eta_dot)
    J = np.ascontiguousarray(J, dtype=float)
    return _coriolis_b(e, ed, J, kin.axes(sequence)).reshape(lead + (3,))


def coriolis_closed_form(eta: np.ndarray, eta_dot: np.ndarray, J: np.ndarray,
                         sequence: str = kin.DEFAULT_SEQUENCE) -> np.ndarray:
    """The closed form ``C eta_dot = W^T (J W_dot eta_dot + omega x J omega)`` [N m], valid for constant symmetric J.

    An independent check of :func:`coriolis` (eqs. 11 and 30 combined); plain numpy.

    Parameters
    ----------
    eta, eta_dot, J, sequence
        As for :func:`coriolis`.

    Returns
    -------
    ndarray, shape (..., 3)
    """
    eta_dot = np.asarray(eta_dot, dtype=float)
    Wm = kin.W(eta, sequence)
    omega = np.einsum("...ij,...j->...i", Wm, eta_dot)
    Wd_etad = np.einsum("...ij,...j->...i", kin.W_dot(eta, eta_dot, sequence), eta_dot)
    inner = np.einsum("ij,...j->...i", J, Wd_etad) + np.cross(omega, np.einsum("ij,...j->...i", J, omega))
    return np.einsum("...ji,...j->...i", Wm, inner)


def gyroscopic_torque(omega: np.ndarray, h_r: np.ndarray) -> np.ndarray:
    """Rotor gyroscopic torque on the airframe ``tau_g = -omega x h_r`` [N m].

    Parameters
    ----------
    omega : ndarray, shape (..., 3)
        Body angular velocity [rad/s].
    h_r : ndarray, shape (..., 3)
        The rotors' angular momentum relative to the airframe, body frame [N m s]
        (:meth:`fbl.dynamics.vehicle.Vehicle.rotor_momentum`).

    Returns
    -------
    ndarray, shape (..., 3)
    """
    return -kin.cross(np.asarray(omega, dtype=float), np.asarray(h_r, dtype=float))


def generalized_state(p: np.ndarray, p_dot: np.ndarray, eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """Stack [p, p_dot, eta, eta_dot] into the generalized state q.

    Parameters
    ----------
    p : ndarray, shape (..., 3)
        Position, inertial frame [m].
    p_dot : ndarray, shape (..., 3)
        Velocity, inertial frame [m/s].
    eta : ndarray, shape (..., 3)
        Euler angles [rad].
    eta_dot : ndarray, shape (..., 3)
        Euler-angle rates [rad/s].

    Returns
    -------
    ndarray, shape (..., 12)
    """
    return np.concatenate([p, p_dot, eta, eta_dot], axis=-1)


@dataclass(frozen=True, eq=False)
class Model:
    """A dynamics model of one vehicle under one Euler sequence.

    ``rhs(x, rotor_speeds)`` gives dx/dt (B, 12) for the model's own state x (B, 12)
    and rotor speeds (B, n) [rad/s]; ``to_generalized`` / ``from_generalized``
    convert to and from the common state ``q = [p, p_dot, eta, eta_dot]``.

    Parameters
    ----------
    vehicle : Vehicle
        Mass, inertia, rotor layout and coefficients.
    sequence : str, default "ZYX"
        Euler sequence of eta (one of :data:`fbl.dynamics.kinematics.SEQUENCES`).
    name : {"ne", "el", "cel"}, default "ne"
        N-E (eqs. 2-3, state ``[p, v_body, eta, omega]``), literature E-L (eq. 12) or corrected E-L
        (eq. 32), both with state ``q = [p, p_dot, eta, eta_dot]``.
    """

    vehicle: Vehicle
    sequence: str = kin.DEFAULT_SEQUENCE
    name: str = "ne"

    def __post_init__(self) -> None:
        object.__setattr__(self, "sequence", kin.check_sequence(self.sequence))
        check_choice("model", self.name, MODELS)
        if self.name == "el":
            kin.check_body_axis(self.sequence)

    @property
    def model_id(self) -> int:
        """The model's kernel code (:data:`MODEL_ID`, the kernels' model switch)."""
        return int(MODEL_ID[self.name])

    @property
    def kernel_args(self) -> tuple:
        """(mass, g, J, A, J_r, directions, axes): what the model kernels (:mod:`fbl.kernels.dynamics`,
        :mod:`fbl.kernels.integrate`) take of the vehicle (:meth:`~fbl.dynamics.vehicle.Vehicle.kernel_arrays`)
        and sequence, in their argument order."""
        k = self.vehicle.kernel_arrays()
        return (k.mass, k.gravity, k.J, k.A, k.j_r, k.dirs, kin.axes(self.sequence))

    def rhs(self, x: np.ndarray, rotor_speeds: np.ndarray) -> np.ndarray:
        """dx/dt of the model's own state.

        Parameters
        ----------
        x : ndarray, shape (B, 12) or (12,)
            State: ``[p, v_body, eta, omega]`` for N-E, ``[p, p_dot, eta, eta_dot]`` for the E-L models
            (SI units: m, m/s, rad, rad/s).
        rotor_speeds : ndarray, shape (B, n) or (n,)
            Rotor speeds w [rad/s] (broadcast over the batch).

        Returns
        -------
        ndarray, same shape as ``x``
        """
        x2 = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=float)))
        w2 = np.ascontiguousarray(np.broadcast_to(np.asarray(rotor_speeds, dtype=float),
                                                  (x2.shape[0], self.vehicle.n_rotors)))
        out = _rhs_b(self.model_id, x2, w2, *self.kernel_args)
        return out.reshape(np.shape(x))

    def to_generalized(self, x: np.ndarray) -> np.ndarray:
        """The common state q = [p, p_dot, eta, eta_dot] of the model's state x (identity for the E-L models).

        Parameters
        ----------
        x : ndarray, shape (B, 12) or (12,)
            The model's state.

        Returns
        -------
        ndarray, same shape as ``x``
        """
        x2 = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=float)))
        return _convert_b(self.model_id, x2, kin.axes(self.sequence), True).reshape(np.shape(x))

    def from_generalized(self, q: np.ndarray) -> np.ndarray:
        """The model's state x of the common state q = [p, p_dot, eta, eta_dot] (identity for the E-L models).

        Parameters
        ----------
        q : ndarray, shape (B, 12) or (12,)
            Generalized state (m, m/s, rad, rad/s).

        Returns
        -------
        ndarray, same shape as ``q``
        """
        q2 = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=float)))
        return _convert_b(self.model_id, q2, kin.axes(self.sequence), False).reshape(np.shape(q))


class ModelConstructor(Protocol):
    """What :data:`NewtonEuler`, :data:`LiteratureEL` and :data:`CorrectedEL` are: ``(vehicle, sequence) -> Model``."""

    def __call__(self, vehicle: Vehicle, sequence: str = ...) -> Model: ...


def _constructor(name: str, function: str, summary: str) -> ModelConstructor:
    """The constructor ``function(vehicle, sequence="ZYX")`` of the model ``name``: ``Model(vehicle, sequence,
    name)``, documented (``help``) like a function of its own."""

    def construct(vehicle: Vehicle, sequence: str = kin.DEFAULT_SEQUENCE) -> Model:
        return Model(vehicle, sequence, name)

    construct.__name__ = construct.__qualname__ = function
    construct.__doc__ = (f"{summary}: ``Model(vehicle, sequence, {name!r})``.\n\n"
                         "Parameters\n----------\nvehicle : Vehicle\n"
                         "    Mass, inertia, rotor layout and coefficients.\n"
                         'sequence : str, default "ZYX"\n    Euler sequence of eta (one of '
                         ":data:`fbl.dynamics.kinematics.SEQUENCES`).\n\nReturns\n-------\nModel\n")
    return construct


#: N-E model (eqs. 2-3) with state ``[p, v_body, eta, omega]``: ``NewtonEuler(vehicle, sequence="ZYX")``.
NewtonEuler = _constructor("ne", "NewtonEuler", "N-E model (eqs. 2-3) with state ``[p, v_body, eta, omega]``")
#: Literature E-L model (eqs. 4, 12): ``J_R eta_ddot + C eta_dot = M``.
LiteratureEL = _constructor("el", "LiteratureEL",
                            "Literature E-L model (eqs. 4, 12): ``J_R eta_ddot + C eta_dot = M``, M in body-axis "
                            "order (``W(0)^T M`` in eta's order, :func:`fbl.dynamics.kinematics.body_axis_map`; "
                            "Tait-Bryan sequences only)")
#: Corrected E-L model, c-E-L (eq. 32): ``J_R eta_ddot + C eta_dot = W^T M``.
CorrectedEL = _constructor("cel", "CorrectedEL",
                           "Corrected E-L model, c-E-L (eq. 32): ``J_R eta_ddot + C eta_dot = W^T M``")


def make_model(name: str, vehicle: Vehicle, sequence: str = kin.DEFAULT_SEQUENCE) -> Model:
    """The model called ``name`` for ``vehicle`` and ``sequence``.

    Parameters
    ----------
    name : {"ne", "el", "cel"}
        N-E (eqs. 2-3), literature E-L (eq. 12) or corrected E-L (eq. 32).
    vehicle, sequence
        As for :class:`Model`.

    Returns
    -------
    Model
    """
    check_choice("model", name, MODELS)
    return Model(vehicle, sequence, name)
