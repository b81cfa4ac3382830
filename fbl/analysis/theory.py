"""Linear theory of the attitude loop, with python-control.

Three levels, each checkable against the next:

1. **Continuous, exact inversion** (Routh-Hurwitz).  Each axis error obeys
   ``e''' + K_d e'' + K_p e' + K_i e = 0``; the cubic is Hurwitz iff
   ``K_i < K_p K_d`` (all gains > 0): :func:`routh_hurwitz_boundary`.
2. **Sampled data, exact inversion.**  The controller runs at rate 1/h with a
   zero-order hold: each axis is a double integrator ``eta'' = v`` driven by
   the held v, discretised exactly (``control.c2d(..., 'zoh')``), closed by the
   discrete PID as implemented in :mod:`fbl.control.controller` (``xi_k = xi_{k-1} + h e_k``):
   :func:`axis_loop`, :func:`sampled_boundary`.
3. **The whole nonlinear closed loop, linearised** at a relative equilibrium
   (hover, or the yaw-tangent helix, whose reference attitude is constant up to
   a steady yaw rate).  In coordinates that turn with the reference (position
   and velocity errors in the heading frame, yaw relative to the reference
   yaw) one control tick of controller + plant is a time-invariant map F; its
   fixed point and Jacobian (central differences of the batched simulator
   itself) give a discrete-time ``control.StateSpace`` whose poles decide
   stability: :func:`closed_loop_linearization`, :func:`linear_boundary`.
   This captures what level 2 leaves out: the E-L compensation's model error,
   the gyroscopic terms, the outer loop and the allocation.

The invariance in level 3 needs the first rotation of the Euler sequence to be
about the world z axis (ZYX, ZXY, ZXZ, ZYZ): then turning the world about z
only shifts eta[2].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import control as ct
import numpy as np

from fbl.analysis import bisection
from fbl.analysis.linear_engine import (
    Group,
    LoopSettings,
    TabulatedTrajectory,
    ki_boundaries,
    linearize_groups,
    single_gain_set,
)
from fbl.control.compensation import Compensation
from fbl.control.controller import Gains
from fbl.dynamics import kinematics as kin
from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError, check_positive
from trajectories.reference import Trajectory

__all__ = [
    "routh_hurwitz_boundary",
    "continuous_axis_poles",
    "axis_loop",
    "axis_loop_gain",
    "sampled_boundary",
    "ClosedLoopLinearization",
    "closed_loop_linearization",
    "linear_boundary",
    "el_gain_matrix",
    "rotated_axis_boundary",
    "modal_axis_boundary",
    "el_modal_gains",
    "bisect_boundary",
]


#: Largest dimensionless discrete gain (K_p h^2, K_d h) the sampled-data analysis accepts.
_MAX_DISCRETE_GAIN = 1e6


def routh_hurwitz_boundary(kp: float, kd: float) -> float:
    """Largest stable K_i of ``s^3 + K_d s^2 + K_p s + K_i`` (continuous time, exact inversion): K_p K_d.

    Parameters
    ----------
    kp, kd : float
        K_p [1/s^2], K_d [1/s].

    Returns
    -------
    float
        K_p K_d [1/s^3] (Routh-Hurwitz: stable iff 0 < K_i < K_p K_d).
    """
    kp, kd = float(check_positive("kp", kp)), float(check_positive("kd", kd))
    if not np.isfinite(kp * kd):
        raise ParameterError("kp * kd", f"{kp:g} * {kd:g}", "a finite product (it overflows a float)")
    return kp * kd


def continuous_axis_poles(kp: float, ki: float, kd: float) -> np.ndarray:
    """Poles of one axis of the continuous exact-inversion loop, via ``control.tf``.

    Parameters
    ----------
    kp, ki, kd : float
        K_p [1/s^2], K_i [1/s^3], K_d [1/s].

    Returns
    -------
    ndarray of complex, shape (3,)
        Roots of ``s^3 + K_d s^2 + K_p s + K_i`` [1/s].
    """
    return ct.poles(ct.tf([1.0], [1.0, kd, kp, ki]))


def _axis_parts(kp: float, ki: float, kd: float, rate: float) -> tuple[ct.StateSpace, ct.StateSpace]:
    """(plant, controller) of one axis at control rate ``rate`` [Hz], as :func:`axis_loop` describes them.

    Plant: ``eta'' = v`` with v held over each period h (exact ZOH discretisation), output [eta, eta_dot].
    Controller (negative feedback folded in): state zeta = -xi, ``zeta_k = zeta_{k-1} + h eta_k``,
    ``v = -(K_p + K_i h) eta - K_d eta_dot - K_i zeta_{k-1}``.
    """
    h = 1.0 / float(check_positive("rate", rate))
    plant = ct.c2d(ct.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), np.zeros((2, 1))), h, "zoh")
    ctrl = ct.ss([[1.0]], [[h, 0.0]], [[-ki]], [[-(kp + ki * h), -kd]], h)
    return plant, ctrl


def axis_loop(kp: float, ki: float, kd: float, rate: float) -> ct.StateSpace:
    """Discrete closed loop of one axis (state [eta, eta_dot, xi]) at control rate ``rate`` [Hz].

    Plant: ``eta'' = v`` with v held over each period h (exact ZOH discretisation).
    Controller, as :class:`fbl.control.controller.Controller` implements it at a zero
    reference: ``e = -eta``, ``e_dot = -eta_dot``, ``xi_k = xi_{k-1} + h e_k`` and
    ``v = K_p e + K_i xi_k + K_d e_dot``.

    Parameters
    ----------
    kp, ki, kd : float
        K_p [1/s^2], K_i [1/s^3], K_d [1/s].
    rate : float
        Control rate [Hz] (sampling period h = 1 / rate, zero-order hold).

    Returns
    -------
    control.StateSpace
        Discrete, dt = h.
    """
    plant, ctrl = _axis_parts(kp, ki, kd, rate)
    return ct.feedback(plant, ctrl, sign=1)


def axis_loop_gain(kp: float, ki: float, kd: float, rate: float) -> ct.StateSpace:
    """Loop transfer of one axis broken at v (controller times plant), for ``control.stability_margins``;
    discrete (dt = h), as :func:`axis_loop`.

    Parameters
    ----------
    kp, ki, kd, rate : float
        As :func:`axis_loop`.

    Returns
    -------
    control.StateSpace
    """
    plant, ctrl = _axis_parts(kp, ki, kd, rate)
    return ct.series(plant, -ctrl)


def bisect_boundary(stable_at, lo: float, hi: float, rtol: float) -> float:
    """Largest x in [lo, hi] with stable_at(x), given stable_at(lo), to relative ``rtol``: the value of
    :func:`fbl.analysis.bisection.bisect` (``hi`` doubles while it is still stable; an unstable ``lo``
    raises :class:`~fbl.errors.FblError`).

    Parameters
    ----------
    stable_at : callable
        ``stable_at(x) -> bool``, monotone: stable below the boundary, unstable above it.
    lo, hi : float
        The starting bracket.
    rtol : float
        Relative width of the final bracket.

    Returns
    -------
    float
        The final bracket's midpoint.
    """
    return bisection.bisect(stable_at, lo, hi, rtol, name="K_i").value


def sampled_boundary(kp: float, kd: float, rate: float, rtol: float = 1e-6) -> float:
    """Largest stable K_i of :func:`axis_loop` (spectral radius < 1 by ``control.poles``), by bisection.

    Parameters
    ----------
    kp, kd : float
        K_p [1/s^2], K_d [1/s].
    rate : float
        Control rate [Hz] (sampling period h = 1 / rate, zero-order hold).
    rtol : float, default 1e-6
        Relative width of the bisection's final bracket.

    Returns
    -------
    float
        K_i [1/s^3].
    """
    theory = routh_hurwitz_boundary(kp, kd)
    h = 1.0 / float(check_positive("rate", rate))
    if not (kp * h * h <= _MAX_DISCRETE_GAIN and kd * h <= _MAX_DISCRETE_GAIN):
        raise ParameterError("kp, kd, rate", (kp, kd, rate),
                             f"gains and rate with K_p h^2 and K_d h at most {_MAX_DISCRETE_GAIN:g} (h = 1 / rate); "
                             "beyond that the sampled loop is not numerically representable")
    return bisect_boundary(lambda ki: np.max(np.abs(ct.poles(axis_loop(kp, ki, kd, rate)))) < 1.0,
                           1e-3 * theory, 1.5 * theory, rtol)


def rotated_axis_boundary(kp: float, kd: float, rate: float, angle: float, rtol: float = 1e-6) -> float:
    """Largest stable K_i of the sampled axis loop (:func:`axis_loop`) when the plant realises ``e^{i angle} v``.

    The modal form of E-L's inertia error for ZYX: on a yaw-tangent helix tilted by ``angle`` [rad] the matrix
    ``G`` (:func:`el_gain_matrix`) has eigenvalues ``{1, e^{+-i angle}}``, so in G's eigenbasis each mode is
    one axis loop whose commanded acceleration is turned by ``angle`` in the complex plane (a rotation of
    the commanded eta_ddot in the pitch-yaw plane, not a gain reduction).  ``angle = 0`` is
    :func:`sampled_boundary`; :func:`modal_axis_boundary` with ``lam = e^{i angle}``.

    Parameters
    ----------
    kp, kd : float
        K_p [1/s^2], K_d [1/s].
    rate : float
        Control rate [Hz] (sampling period h = 1 / rate, zero-order hold).
    angle : float
        The turn [rad] of the realised acceleration (the helix tilt).
    rtol : float, default 1e-6
        Relative width of the bisection's final bracket.

    Returns
    -------
    float
        K_i [1/s^3].
    """
    angle = float(angle)
    if not (np.isfinite(angle) and abs(angle) < np.pi / 2):
        raise ParameterError("angle", angle, "a rotation |angle| < pi/2 rad")
    return modal_axis_boundary(kp, kd, rate, np.exp(1j * angle), rtol)


def modal_axis_boundary(kp: float, kd: float, rate: float, lam: complex, rtol: float = 1e-6) -> float:
    """Largest stable K_i of the sampled axis loop (:func:`axis_loop`) when the plant realises ``lam v``.

    One mode of E-L's inertia error: in the eigenbasis of ``G`` (:func:`el_gain_matrix`) each mode is an axis
    loop whose commanded acceleration is multiplied by an eigenvalue ``lam`` of G (:func:`el_modal_gains`): a
    rotation ``e^{i tilt}`` for ZYX, a real gain ``cos tilt`` for ZXY.  The plant and controller of
    :func:`axis_loop`; bisection on the spectral radius of the closed loop (complex, so in numpy rather than
    python-control).  0 where no K_i > 0 is stable (the rotated PD loop itself is unstable).

    Parameters
    ----------
    kp, kd : float
        K_p [1/s^2], K_d [1/s].
    rate : float
        Control rate [Hz] (sampling period h = 1 / rate, zero-order hold).
    lam : complex
        The modal gain, with ``Re lam > 0`` (an eigenvalue of G away from gimbal lock).
    rtol : float, default 1e-6
        Relative width of the bisection's final bracket.

    Returns
    -------
    float
        K_i [1/s^3].
    """
    kp, kd = float(check_positive("kp", kp)), float(check_positive("kd", kd))
    check_positive("rate", rate)
    lam = complex(lam)
    if not (np.isfinite(lam.real) and np.isfinite(lam.imag) and lam.real > 0):
        raise ParameterError("lam", lam, "a modal gain with Re lam > 0")

    def stable(ki: float) -> bool:
        # the loop of axis_loop with the plant's input multiplied by lam: x+ = Ap x + lam Bp u, u = Cc z + Dc x
        plant, ctrl = _axis_parts(kp, ki, kd, rate)
        A = np.block([[plant.A + lam * plant.B @ ctrl.D, lam * plant.B @ ctrl.C], [ctrl.B, ctrl.A]])
        return bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)

    theory = routh_hurwitz_boundary(kp, kd)
    if not stable(1e-3 * theory):
        return 0.0
    return bisect_boundary(stable, 1e-3 * theory, 1.5 * theory, rtol)


def el_modal_gains(tilt: float, sequence: str = kin.DEFAULT_SEQUENCE) -> np.ndarray:
    """The eigenvalues of E-L's inertia map G (:func:`el_gain_matrix`) at the banked attitude of a yaw-tangent helix.

    On such a helix the thrust leans toward the axis, perpendicular to the heading: the attitude is a bank by
    ``tilt`` about the body x axis (``R = R_z(psi) R_x(tilt)``).  Since ``W G W^-1 = J^-1 W(0) W^T J``, the
    eigenvalues of G are those of ``W(0) W^T``: they depend on the sequence and the attitude, not on J or psi.

    * ZYX: the bank is phi (eta[0]), ``W^T`` turns the pitch-yaw plane by the tilt: ``{1, e^{+-i tilt}}``, a
      rotation (no stable K_i where the PD loop's phase margin is below the tilt).
    * ZXY: the bank is the middle angle (eta[1]), ``W(0) W^T`` is lower triangular with diagonal
      ``(1, 1, cos tilt)``: a real gain reduction of one mode, never a rotation.  In continuous time the modal
      loop ``cos(tilt) L`` keeps a stable K_i range, ``K_i < cos(tilt) K_p K_d``: a penalty of 1 - cos tilt.

    Parameters
    ----------
    tilt : float
        Bank angle [rad], |tilt| < pi/2.
    sequence : str, default "ZYX"
        A Tait-Bryan sequence.

    Returns
    -------
    ndarray of complex, shape (3,)
        The eigenvalues, sorted by angle then modulus.
    """
    tilt = float(tilt)
    if not (np.isfinite(tilt) and abs(tilt) < np.pi / 2):
        raise ParameterError("tilt", tilt, "a bank angle |tilt| < pi/2 rad")
    eta = kin.euler_from_rotation(kin.elementary(0, np.asarray(tilt)), sequence)
    lam = np.linalg.eigvals(el_gain_matrix(eta, np.eye(3), sequence))
    return lam[np.lexsort((np.abs(lam), np.angle(lam)))]


def el_gain_matrix(eta: np.ndarray, J: np.ndarray, sequence: str = kin.DEFAULT_SEQUENCE) -> np.ndarray:
    """G = W^-1 J^-1 W(0) W^T J W: with E-L compensation the plant turns the desired v into ``eta'' = G v + ...``.

    (c-E-L gives G = I.)  W(0) is the body-axis map of the literature model
    (:func:`fbl.dynamics.kinematics.body_axis_map`; the identity for ZYX), so G = I at level attitude for every
    Tait-Bryan sequence.  At a tilted attitude G != I: on a yaw-tangent helix its eigenvalues are
    ``{1, e^{+-i tilt}}``, a rotation of the commanded eta_ddot in the pitch-yaw plane (not a gain
    reduction); :func:`rotated_axis_boundary` is what that alone does to the boundary.

    Parameters
    ----------
    eta : ndarray, shape (..., 3)
        Euler angles [rad].
    J : ndarray, shape (3, 3)
        Body inertia [kg m^2].
    sequence : str, default "ZYX"
        Euler sequence of eta.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    Wm = kin.W(eta, sequence)
    rows = np.argmax(kin.body_axis_map(sequence), axis=1)  # W(0) X as a row permutation: exact, no arithmetic
    return np.linalg.solve(Wm, np.linalg.solve(J, (np.swapaxes(Wm, -1, -2) @ J @ Wm)[..., rows, :]))


@dataclass
class ClosedLoopLinearization:
    """The sampled closed loop linearised at its relative equilibrium.

    Parameters
    ----------
    sys : control.StateSpace
        Discrete (dt = control period), state
        [dp (heading frame), dv (heading frame), eta0, eta1, eta2 - psi_ref, eta_dot, xi, w_prev].
    y_eq : ndarray
        The fixed point in those coordinates.
    spectral_radius : float
        max |pole|; the loop is stable iff it is < 1.
    residual : float
        max |F(y) - y| at Newton's last check (the fixed point's accuracy).
    """

    sys: ct.StateSpace
    y_eq: np.ndarray
    spectral_radius: float
    residual: float

    @property
    def stable(self) -> bool:
        """Whether ``spectral_radius < 1``."""
        return self.spectral_radius < 1.0

    @property
    def poles(self) -> np.ndarray:
        """The poles of ``sys`` (eigenvalues of the tick map's Jacobian)."""
        return ct.poles(self.sys)


def closed_loop_linearization(vehicle: Vehicle, compensation: str | Compensation, gains: Gains, trajectory: Trajectory,
                              rate: float = 1000.0, plant_step: float = 1e-3, integrator: str = "rk4",
                              sequence: str = kin.DEFAULT_SEQUENCE, newton_steps: int = 8) -> ClosedLoopLinearization:
    """Linearise one control tick of the closed loop at its relative equilibrium on ``trajectory``.

    ``trajectory`` must be a relative equilibrium: a :class:`~trajectories.shapes.Hover`
    or a :class:`~trajectories.shapes.Helix` with ``yaw="tangent"`` (B = 1).
    The fixed point of F is found by Newton's method from the flatness
    solution; the result's ``sys`` is ``control.ss(dF/dy, 0, I, 0, dt=h)``.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (plant and controller model).
    compensation : str
        ``"el"``, ``"cel"`` or ``"none"`` (:mod:`fbl.control.compensation`).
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
    newton_steps : int, default 8
        Newton iterations for the fixed point.

    Returns
    -------
    ClosedLoopLinearization
    """
    kp, ki, kd, kp_pos, kd_pos, r = single_gain_set(gains)
    settings = LoopSettings.of(vehicle, rate=rate, plant_step=plant_step, integrator=integrator, sequence=sequence,
                               yaw_ratio=r)
    lin = linearize_groups(settings, [Group(cast(TabulatedTrajectory, trajectory), compensation, np.array([kp]),
                                            np.array([kd]), kp_pos, kd_pos)], newton_steps)
    A = lin.jacobian(ki)[0]
    y = lin.y_eq[0].copy()
    if ki > 0:  # K_i xi is the same at every K_i's equilibrium (linear_engine, fact 1)
        y[12:15] *= lin.ki_ref[0] / ki
    dim = A.shape[0]
    sys = ct.ss(A, np.zeros((dim, 1)), np.eye(dim), np.zeros((dim, 1)), lin.h)
    return ClosedLoopLinearization(sys, y, float(np.max(np.abs(np.linalg.eigvals(A)))), float(lin.residual[0]))


def linear_boundary(vehicle: Vehicle, compensation: str, trajectory: TabulatedTrajectory,
                    kp: float = float(Gains.kp), kd: float = float(Gains.kd), kp_pos: float = float(Gains.kp_pos),
                    kd_pos: float = float(Gains.kd_pos), rate: float = 1000.0, plant_step: float = 1e-3,
                    integrator: str = "rk4", sequence: str = kin.DEFAULT_SEQUENCE,
                    rtol: float = 1e-4, *, plant: str = "analytic", allocation: str = "auto",
                    controller_vehicle: Vehicle | None = None, yaw_ratio: float = 1.0) -> float:
    """Largest K_i at which the sampled closed loop linearised at its relative equilibrium is stable.

    One cell of the batched engine (:mod:`fbl.analysis.linear_engine`): the tick map of
    :func:`closed_loop_linearization` (on ``plant``), its Jacobian affine in K_i, and the spectral-radius
    search of :func:`fbl.analysis.linear_engine.ki_boundaries`: the bracket starts at [0.05, 1.2] K_p K_d; if its
    bottom is unstable it widens downward (K_i / 4 at a time) to 1e-4 K_p K_d, and if no K_i there is stable
    the answer is 0.0 (the loop has no stable K_i > 0: E-L on a tilted helix at some high K_p, whose
    linearisation grows even as K_i -> 0); a stable top doubles.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (plant and controller model).
    compensation : str
        ``"el"``, ``"cel"`` or ``"none"`` (:mod:`fbl.control.compensation`).
    trajectory : Trajectory
        A relative equilibrium (B = 1): :class:`~trajectories.shapes.Hover` or a
        :class:`~trajectories.shapes.Helix` with ``yaw="tangent"``.
    kp, kd : float, default 400, 40
        Attitude K_p [1/s^2], K_d [1/s].
    kp_pos, kd_pos : float, default 4
        Position K_p [1/s^2], K_d [1/s].
    rate : float, default 1000
        Control rate [Hz].
    plant_step : float, default 1e-3
        The plant's integration step [s].
    integrator : str, default "rk4"
        The plant's fixed-step method (:data:`fbl.dynamics.integrators.INTEGRATORS`).
    sequence : str, default "ZYX"
        Euler sequence of eta.
    rtol : float, default 1e-4
        Relative width of the bisection's final bracket.
    plant : {"analytic", "analytic-rotors"}, default "analytic"
        The plant linearised: the paper's N-E plant, or the same airframe with rotor dynamics (motor lag,
        rotor momentum and the reaction torque; :class:`plants.rotors.RotorPlant`).
    allocation : str, default "auto"
        The controller's allocation (``auto``: resolved for the plant as in a flight).
    controller_vehicle : Vehicle, optional
        The vehicle the controller's model uses when it is not ``vehicle`` (model error).
    yaw_ratio : float, default 1
        The yaw loop's bandwidth relative to roll and pitch (:func:`fbl.control.controller.yaw_scaled`); ``kp``,
        ``kd`` and the K_i returned are roll/pitch's.

    Returns
    -------
    float
        K_i [1/s^3].
    """
    routh_hurwitz_boundary(kp, kd)  # the gains' checks
    settings = LoopSettings.of(vehicle, plant_name=plant, rate=rate, plant_step=plant_step, integrator=integrator,
                               sequence=sequence, allocation=allocation, controller_vehicle=controller_vehicle,
                               yaw_ratio=yaw_ratio)
    lin = linearize_groups(settings, [Group(trajectory, compensation, np.array([float(kp)]), np.array([float(kd)]),
                                            float(kp_pos), float(kd_pos))])
    return float(ki_boundaries(lin, rtol).ki[0])
