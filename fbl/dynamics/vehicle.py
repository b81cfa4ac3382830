"""The multirotor parameter object that every model, plant and controller of the package reads.

A :class:`Vehicle` holds mass, inertia, gravity, rotor layout and rotor
coefficients.  The analytic models, the controller's compensation and the
MuJoCo plant (generated from it) all read the same object, so they cannot
drift apart.

Frames follow the paper: world z up, gravity ``-g e3``; body x forward, y left,
z up; each rotor's thrust ``k_f w^2`` acts along ``+z_body``.  A rotor with
``direction = +1`` spins about ``+z_body``; its drag torque on the airframe is
``-k_m w^2`` about ``z_body`` (and ``-1`` the reverse).

The wrench map (rotor speeds squared -> thrust and torque) is linear,
``[T, M1, M2, M3]^T = A w^2`` with the 4 x n allocation matrix ``A``; its
inverse (exact for n = 4, the minimum-norm pseudo-inverse for n > 4) gives the
rotor speeds for a commanded wrench.

The preset vehicles are :mod:`fbl.dynamics.presets`, the TOML form and loading (``to_toml``, ``from_toml``,
``load_vehicle``) :mod:`fbl.dynamics.vehicle_toml`: both import :class:`Vehicle`, and this module imports neither.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fbl.errors import ParameterError, check_finite, check_positive
from fbl.kernels.layout import VehicleArrays

__all__ = ["Vehicle", "IDEAL_SERVO_STEPS"]

#: Relative tolerance used when validating inertia symmetry.
_SYM_RTOL = 1e-9

#: Plant steps of the rotor servo that simulates an ideal motor (``motor_time_constant = 0``) in the
#: plants with rotor dynamics: the stiffest first-order servo the explicit integrators take
#: (h / tau = 0.5, inside Euler's real stability limit 2 and RK4's 2.79).
IDEAL_SERVO_STEPS = 2.0


@dataclass(frozen=True, eq=False)
class Vehicle:
    """Rigid multirotor parameters (SI units).

    Parameters
    ----------
    name : str
        Label carried into every result file.
    mass : float
        Total mass m [kg], > 0.
    inertia : array_like, shape (3, 3)
        Body-frame inertia J about the centre of mass [kg m^2]: symmetric,
        positive definite, principal moments obeying the triangle inequality.
    rotor_positions : array_like, shape (n, 3)
        Rotor hub positions from the centre of mass, body frame [m]; n >= 4.
    rotor_directions : array_like of {+1, -1}, shape (n,)
        Spin direction about ``+z_body``.
    k_f : float
        Thrust coefficient [N s^2]: thrust ``k_f w^2``.
    k_m : float
        Drag-torque coefficient [N m s^2]: drag torque ``k_m w^2``.
    rotor_inertia : float
        Each rotor's inertia about its spin axis J_r [kg m^2], >= 0.
    gravity : float
        g [m/s^2], > 0.
    notes : str
        Free text: what was assumed where the source publishes nothing, and any departure from the source.
    hover_speed_documented : float or None
        The hover speed [rad/s] the preset documents, checked by the tests.
    motor_time_constant : float
        tau_m [s], >= 0: first-order response of each rotor's speed to its command,
        ``dw/dt = (w_cmd - w) / tau_m``.  0 (default) is an ideal speed-controlled motor,
        as the paper assumes: the speed equals the command at once.
    motor_torque_max : float or None
        The largest torque [N m] a motor can apply to accelerate or brake its rotor (beyond
        holding its drag torque k_m w^2); None: unlimited.
    max_rotor_speed : float or None
        The largest rotor speed [rad/s]; the controller clips its commands to
        [0, max_rotor_speed] (clipped ticks are counted).  None: unlimited.
    source : str
        The citation of the published parameter set (repository and file, or paper); empty or
        ``"none: ..."`` for an assumed vehicle.
    """

    name: str
    mass: float
    inertia: np.ndarray
    rotor_positions: np.ndarray
    rotor_directions: np.ndarray
    k_f: float
    k_m: float
    rotor_inertia: float = 0.0
    gravity: float = 9.81
    notes: str = ""
    hover_speed_documented: float | None = None
    motor_time_constant: float = 0.0
    motor_torque_max: float | None = None
    max_rotor_speed: float | None = None
    source: str = ""
    _allocation: np.ndarray = field(init=False, repr=False)
    _allocation_pinv: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError("name", self.name, "a non-empty string")
        for label in ("notes", "source"):
            if not isinstance(getattr(self, label), str):
                raise ParameterError(label, getattr(self, label), "a string")
        mass = float(check_positive("mass", self.mass))
        gravity = float(check_positive("gravity", self.gravity))
        k_f = float(check_positive("k_f", self.k_f))
        k_m = float(check_positive("k_m", self.k_m, allow_zero=True))
        j_r = float(check_positive("rotor_inertia", self.rotor_inertia, allow_zero=True))
        if self.hover_speed_documented is not None:
            hover = float(check_positive("hover_speed", self.hover_speed_documented))
            object.__setattr__(self, "hover_speed_documented", hover)
        tau_m = float(check_positive("motor_time_constant", self.motor_time_constant, allow_zero=True))
        if tau_m > 1.0:
            raise ParameterError("motor_time_constant", tau_m, "a motor time constant in [0, 1] s")
        object.__setattr__(self, "motor_time_constant", tau_m)
        for name in ("motor_torque_max", "max_rotor_speed"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, float(check_positive(name, getattr(self, name))))
        inertia = _validate_inertia(self.inertia)
        pos = check_finite("rotor_positions", self.rotor_positions)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ParameterError("rotor_positions", self.rotor_positions, "an (n, 3) array of metres")
        if pos.shape[0] < 4:
            raise ParameterError("rotor count", pos.shape[0], "at least 4 rotors")
        dirs = check_finite("rotor_directions", self.rotor_directions)
        if dirs.shape != (pos.shape[0],) or not np.all(np.isin(dirs, (-1.0, 1.0))):
            raise ParameterError(
                "rotor_directions", self.rotor_directions, f"{pos.shape[0]} entries, each +1 or -1"
            )
        for name, value in (("mass", mass), ("gravity", gravity), ("k_f", k_f), ("k_m", k_m),
                            ("rotor_inertia", j_r)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "inertia", inertia)
        object.__setattr__(self, "rotor_positions", pos)
        object.__setattr__(self, "rotor_directions", dirs)
        A = np.vstack([
            np.full(pos.shape[0], k_f),
            k_f * pos[:, 1],
            -k_f * pos[:, 0],
            -k_m * dirs,
        ])
        sv = np.linalg.svd(A, compute_uv=False)
        if sv[-1] <= 1e-9 * sv[0]:
            raise ParameterError(
                "rotor layout", pos.tolist(), "a layout whose allocation matrix has rank 4",
                f"singular values {sv.tolist()}: thrust, roll, pitch and yaw torque are not independent",
            )
        A.setflags(write=False)
        pinv = np.linalg.pinv(A)
        pinv.setflags(write=False)
        object.__setattr__(self, "_allocation", A)
        object.__setattr__(self, "_allocation_pinv", pinv)
        if self.max_rotor_speed is not None and np.max(self.hover_speeds()) >= self.max_rotor_speed:
            raise ParameterError("max_rotor_speed", self.max_rotor_speed,
                                 f"a speed above the hover speeds {np.max(self.hover_speeds()):.6g} rad/s")
        for arr in (inertia, pos, dirs):
            arr.setflags(write=False)

    # ------------------------------------------------------------------ maps
    @property
    def n_rotors(self) -> int:
        """Number of rotors n."""
        return int(self.rotor_positions.shape[0])

    @property
    def allocation(self) -> np.ndarray:
        """The 4 x n matrix A with ``[T, M]^T = A w^2``."""
        return self._allocation

    def kernel_arrays(self) -> VehicleArrays:
        """The vehicle as the kernels take it (:class:`fbl.kernels.layout.VehicleArrays`): mass, g, J, A, A^+,
        J_r and the spin directions, the read-only C-contiguous arrays of this vehicle (no copies).

        How the vehicle is packed for the kernel layer (models, plants, controller, fused loop)."""
        c = np.ascontiguousarray
        return VehicleArrays(self.mass, self.gravity, c(self.inertia), c(self._allocation), c(self._allocation_pinv),
                             self.rotor_inertia, c(self.rotor_directions))

    @property
    def weight(self) -> float:
        """m g [N]."""
        return self.mass * self.gravity

    def wrench(self, rotor_speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Total thrust T [N] and body torque M [N m] from rotor speeds: ``[T, M]^T = A w^2``.

        Parameters
        ----------
        rotor_speeds : ndarray, shape (B, n)
            Rotor speeds w [rad/s], signed as the commands (>= 0 for a normal rotor).

        Returns
        -------
        T : ndarray, shape (B,)
        M : ndarray, shape (B, 3)
        """
        w = np.asarray(rotor_speeds, dtype=float)
        tm = (w * w) @ self._allocation.T
        return tm[..., 0], tm[..., 1:]

    def rotor_momentum(self, rotor_speeds: np.ndarray) -> np.ndarray:
        """Total rotor angular momentum in the body frame ``h_r = J_r sum_i d_i w_i e3`` [N m s].

        Parameters
        ----------
        rotor_speeds : ndarray, shape (B, n)
            As for :meth:`wrench` [rad/s].

        Returns
        -------
        ndarray, shape (B, 3)
        """
        w = np.asarray(rotor_speeds, dtype=float)
        h = np.zeros(w.shape[:-1] + (3,))
        h[..., 2] = self.rotor_inertia * (w @ self.rotor_directions)
        return h

    def rotor_speeds_squared(self, thrust: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """Unclipped ``w^2`` [rad^2/s^2] realising thrust T and torque M (may be negative): ``A^+ [T, M]^T``.

        Parameters
        ----------
        thrust : ndarray, shape (B,)
            Total thrust T [N] along body z.
        torque : ndarray, shape (B, 3)
            Body torque M [N m].

        Returns
        -------
        ndarray, shape (B, n)
        """
        tm = np.concatenate([np.asarray(thrust, float)[..., None], np.asarray(torque, float)], axis=-1)
        return tm @ self._allocation_pinv.T

    def rotor_speeds(self, thrust: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """Rotor speeds w [rad/s] realising thrust and torque; negative ``w^2`` is clipped to 0.

        Parameters
        ----------
        thrust, torque
            As for :meth:`rotor_speeds_squared`: T [N], (B,), and M [N m], (B, 3).

        Returns
        -------
        ndarray, shape (B, n)
        """
        return np.sqrt(np.maximum(self.rotor_speeds_squared(thrust, torque), 0.0))

    def hover_speeds(self) -> np.ndarray:
        """Rotor speeds [rad/s], shape (n,), that give T = m g and M = 0."""
        return self.rotor_speeds(np.array([self.weight]), np.zeros((1, 3)))[0]

    def servo_time_constant(self, plant_step: float) -> float:
        """tau_r [s] of the rotor servo of a plant integrated with ``plant_step`` [s].

        ``motor_time_constant`` for a motor with a lag; for an ideal motor (0) the stiffest servo the
        integrator takes, ``IDEAL_SERVO_STEPS * plant_step``.  A lag shorter than that cannot be integrated at
        this step: :class:`ParameterError`.

        Parameters
        ----------
        plant_step : float
            The plant's integration step [s], > 0.

        Returns
        -------
        float
        """
        tau_min = IDEAL_SERVO_STEPS * float(plant_step)
        tau = self.motor_time_constant
        if tau == 0.0:
            return tau_min
        if tau < tau_min:
            raise ParameterError("motor_time_constant", tau,
                                 f"0 (ideal motor) or >= {tau_min:.4g} s ({IDEAL_SERVO_STEPS:g} plant steps of "
                                 f"{plant_step:g} s: a faster lag cannot be integrated at this step)")
        return tau

    def arm_lengths(self) -> np.ndarray:
        """Distance of each rotor hub from the z_body axis [m], shape (n,)."""
        return np.hypot(self.rotor_positions[:, 0], self.rotor_positions[:, 1])

    def thrust_to_weight(self) -> float | None:
        """Thrust-to-weight ratio with every rotor at ``max_rotor_speed``: ``n k_f w_max^2 / (m g)``; None without a
        maximum."""
        if self.max_rotor_speed is None:
            return None
        return float(self.n_rotors * self.k_f * self.max_rotor_speed**2 / self.weight)

    def derived_summary(self) -> str:
        """One line of what the parameters imply: hover speed(s) [rad/s], thrust-to-weight at the maximum speed,
        motor lag [ms]."""
        h = self.hover_speeds()
        lo, hi = float(np.min(h)), float(np.max(h))
        parts = ["hover speed " + (f"{lo:.6g}" if np.isclose(lo, hi, rtol=1e-9) else f"{lo:.6g} .. {hi:.6g}")
                 + " rad/s"]
        tw = self.thrust_to_weight()
        if tw is not None:
            parts.append(f"thrust/weight at max_rotor_speed {tw:.3g}")
        parts.append(f"motor lag {1e3 * self.motor_time_constant:.4g} ms" if self.motor_time_constant
                     else "ideal motor")
        return "; ".join(parts)

    def __copy__(self) -> Vehicle:
        return self

    def __deepcopy__(self, memo: dict) -> Vehicle:
        """The vehicle itself: it is immutable (frozen, its arrays read-only), so a deep copy of what holds it (a
        controller's twin, :mod:`fbl.sim.closed_loop`) shares it.  A copy would hand the kernels writable arrays,
        a second compiled signature of every kernel they reach (numba types read-only arrays apart)."""
        return self

    def replace(self, **changes: object) -> Vehicle:
        """A copy with some fields changed (validated again).

        Parameters
        ----------
        **changes
            Field names and their new values (``mass=1.3``, ``rotor_inertia=0.0``, ...).

        Returns
        -------
        Vehicle
        """
        fields = dict(
            name=self.name, mass=self.mass, inertia=np.array(self.inertia),
            rotor_positions=np.array(self.rotor_positions), rotor_directions=np.array(self.rotor_directions),
            k_f=self.k_f, k_m=self.k_m, rotor_inertia=self.rotor_inertia, gravity=self.gravity,
            notes=self.notes, hover_speed_documented=self.hover_speed_documented,
            motor_time_constant=self.motor_time_constant, motor_torque_max=self.motor_torque_max,
            max_rotor_speed=self.max_rotor_speed, source=self.source,
        )
        fields.update(changes)
        return Vehicle(**fields)  # type: ignore[arg-type]

    def as_dict(self) -> dict:
        """Plain-data form (JSON-friendly), as stored in result files."""
        return {
            "name": self.name, "mass": self.mass, "gravity": self.gravity,
            "inertia": self.inertia.tolist(), "k_f": self.k_f, "k_m": self.k_m,
            "rotor_inertia": self.rotor_inertia, "motor_time_constant": self.motor_time_constant,
            "motor_torque_max": self.motor_torque_max, "max_rotor_speed": self.max_rotor_speed,
            "source": self.source, "notes": self.notes,
            "rotor": [{"position": p.tolist(), "direction": int(d)}
                      for p, d in zip(self.rotor_positions, self.rotor_directions, strict=True)],
        }


def _validate_inertia(inertia: object) -> np.ndarray:
    J = check_finite("inertia", inertia)
    if J.shape != (3, 3):
        raise ParameterError("inertia", inertia, "a 3x3 matrix [kg m^2]")
    scale = np.max(np.abs(J))
    if scale == 0 or not np.allclose(J, J.T, rtol=0, atol=_SYM_RTOL * scale):
        raise ParameterError("inertia", J.tolist(), "a symmetric matrix (J = J^T)")
    J = 0.5 * (J + J.T)
    ev = np.linalg.eigvalsh(J)
    if ev[0] <= 0:
        raise ParameterError("inertia", J.tolist(), "positive definite (all principal moments > 0)",
                             f"principal moments {ev.tolist()}")
    tol = 1e-12 * ev[-1]
    if ev[0] + ev[1] < ev[2] - tol:
        raise ParameterError("inertia", J.tolist(),
                             "principal moments obeying the triangle inequality I1 + I2 >= I3",
                             f"principal moments {ev.tolist()}")
    return J

