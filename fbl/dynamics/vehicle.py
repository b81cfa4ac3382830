"""The multirotor parameter object: the single source of truth for every model.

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
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fbl.errors import ParameterError, check_finite, check_positive
from fbl.io.reading import note_input
from fbl.kernels.layout import VehicleArrays

__all__ = ["Vehicle", "preset", "PRESETS", "load_vehicle", "preset_table", "IDEAL_SERVO_STEPS"]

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

        The one place the vehicle is packed for the kernel layer (models, plants, controller, fused loop)."""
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
            Rotor speeds w [rad/s], signed as the commands (>= 0 for a normal rotor).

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
        thrust : ndarray, shape (B,)
            Total thrust T [N] along body z.
        torque : ndarray, shape (B, 3)
            Body torque M [N m].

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

    # ----------------------------------------------------------------- TOML
    def to_toml(self) -> str:
        """The vehicle in the package's TOML form (see ``fbl vehicle NAME``).

        Only parameters are written as fields; what they imply (the hover speeds, the thrust-to-weight ratio at
        ``max_rotor_speed``, the motor lag in ms) is written as comments, so that an edited copy (a changed mass)
        loads without deleting a derived line.  A documented ``hover_speed`` (:attr:`hover_speed_documented`) is a
        check a hand-written file may carry; it is not written here."""
        J = self.inertia
        lines = [
            "name = " + _toml_string(self.name),
            f"mass = {_num(self.mass)}                  # kg",
            f"gravity = {_num(self.gravity)}             # m/s^2",
            "inertia = [" + ", ".join("[" + ", ".join(_num(v) for v in row) + "]" for row in J)
            + "]  # kg m^2, body frame, about the centre of mass",
            f"k_f = {_num(self.k_f)}             # N s^2: each rotor's thrust is k_f w^2 along +z_body",
            f"k_m = {_num(self.k_m)}             # N m s^2: each rotor's drag torque is k_m w^2",
            f"rotor_inertia = {_num(self.rotor_inertia)}        # kg m^2, about the spin axis",
            f"motor_time_constant = {_num(self.motor_time_constant)}  # s: rotor speed lag "
            + (f"({1e3 * self.motor_time_constant:.4g} ms)" if self.motor_time_constant else "(0 = ideal motor)"),
        ]
        if self.motor_torque_max is not None:
            lines.append(f"motor_torque_max = {_num(self.motor_torque_max)}  # N m, accelerating torque limit")
        if self.max_rotor_speed is not None:
            lines.append(f"max_rotor_speed = {_num(self.max_rotor_speed)}  # rad/s")
        if self.source:
            lines.append("source = " + _toml_string(self.source))
        if self.notes:
            lines.append("notes = " + _toml_string(self.notes))
        lines.append("# derived from the fields above (comments, not read back): " + self.derived_summary())
        for p, d in zip(self.rotor_positions, self.rotor_directions, strict=True):
            lines += [
                "[[rotor]]",
                "position = [" + ", ".join(_num(v) for v in p) + "]   # m, from the centre of mass, body frame",
                f"direction = {int(d)}               # +1: spins about +z_body (drag torque -k_m w^2 about z_body)",
            ]
        return "\n".join(lines) + "\n"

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

    @classmethod
    def from_toml(cls, text: str, *, source: str = "<string>") -> Vehicle:
        """Parse the TOML form; errors name the source, the line (where TOML gives it) and the field.

        Parameters
        ----------
        text : str
            The TOML text (the form :meth:`to_toml` writes).
        source : str, default "<string>"
            Where the text comes from (a file name), for the error messages.

        Returns
        -------
        Vehicle
        """
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError(f"{source}", "<TOML>", "valid TOML", str(exc)) from exc
        return cls.from_dict(data, source=source)

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "<dict>") -> Vehicle:
        """Build a vehicle from the dictionary form of the TOML file.

        Parameters
        ----------
        data : dict
            The parsed TOML: ``name``, ``mass``, ``inertia``, ``k_f``, ``k_m`` and ``rotor`` required.
        source : str, default "<dict>"
            Where the data comes from, for the error messages.

        Returns
        -------
        Vehicle
        """
        known = {"name", "mass", "gravity", "inertia", "k_f", "k_m", "rotor_inertia", "rotor",
                 "notes", "source", "hover_speed", "motor_time_constant", "motor_torque_max", "max_rotor_speed"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ParameterError(f"{source}: field {unknown[0]}", data[unknown[0]],
                                 "one of " + ", ".join(sorted(known)))
        for key in ("name", "mass", "inertia", "k_f", "k_m", "rotor"):
            if key not in data:
                raise ParameterError(f"{source}: field {key}", "<missing>", "present")
        for key in ("mass", "gravity", "k_f", "k_m", "rotor_inertia", "hover_speed"):  # TOML true is not 1.0
            if key in data and (isinstance(data[key], bool) or not isinstance(data[key], (int, float))):
                raise ParameterError(f"{source}: field {key}", data[key], "a real number (not a string or true/false)")
        for key in ("name", "notes", "source"):
            if key in data and not isinstance(data[key], str):
                raise ParameterError(f"{source}: field {key}", data[key], 'a string (in quotes, "...")')
        rotors = data["rotor"]
        if not isinstance(rotors, list) or not all(isinstance(r, dict) for r in rotors):
            raise ParameterError(f"{source}: field rotor", rotors, "an array of [[rotor]] tables")
        for i, r in enumerate(rotors):
            for key in ("position", "direction"):
                if key not in r:
                    raise ParameterError(f"{source}: rotor[{i}].{key}", "<missing>", "present")
            extra = sorted(set(r) - {"position", "direction"})
            if extra:
                raise ParameterError(f"{source}: rotor[{i}].{extra[0]}", r[extra[0]], "one of direction, position")
            pos = r["position"]
            if not (isinstance(pos, list) and len(pos) == 3
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pos)):
                raise ParameterError(f"{source}: rotor[{i}].position", pos, "3 numeric values [x, y, z] in metres")
        try:
            positions = np.array([r["position"] for r in rotors], dtype=float)
            directions = np.array([r["direction"] for r in rotors], dtype=float)
            inertia = np.array(data["inertia"], dtype=float)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"{source}: rotor/inertia", "<array>", "numeric arrays", str(exc)) from exc
        try:
            vehicle = cls(
                name=data["name"],
                mass=data["mass"],
                gravity=data.get("gravity", 9.81),
                inertia=inertia,
                rotor_positions=positions,
                rotor_directions=directions,
                k_f=data["k_f"],
                k_m=data["k_m"],
                rotor_inertia=data.get("rotor_inertia", 0.0),
                notes=data.get("notes", ""),
                source=data.get("source", ""),
                hover_speed_documented=data.get("hover_speed"),
                motor_time_constant=data.get("motor_time_constant", 0.0),
                motor_torque_max=data.get("motor_torque_max"),
                max_rotor_speed=data.get("max_rotor_speed"),
            )
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc.name}", exc.value, exc.valid) from exc
        if vehicle.hover_speed_documented is not None:  # a documented hover speed must agree with m, g and k_f
            implied = vehicle.hover_speeds()
            hover = vehicle.hover_speed_documented
            if not np.allclose(implied, hover, rtol=HOVER_RTOL, atol=0.0):
                lo, hi = float(np.min(implied)), float(np.max(implied))
                shown = f"{lo:.6g}" if np.isclose(lo, hi, rtol=1e-9) else f"{lo:.6g} .. {hi:.6g}"
                raise ParameterError(f"{source}: field hover_speed", hover,
                                     f"the hover speed that mass, gravity and k_f imply, {shown} rad/s, within "
                                     f"{HOVER_RTOL:.0%}; it is only a check: set it to {shown} or delete the line "
                                     f"'hover_speed = ...'")
        return _mark_if_edited(vehicle)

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


#: Relative tolerance between a TOML file's documented ``hover_speed`` and the one its mass, gravity and k_f imply
#: (a documented value is rounded to a few digits; a 1 % difference in speed is a 2 % difference in thrust).
HOVER_RTOL = 0.01


#: The fields that define a vehicle's physics (what :func:`_mark_if_edited` compares with the preset of the same name).
_PHYSICAL_FIELDS = ("mass", "gravity", "inertia", "rotor_positions", "rotor_directions", "k_f", "k_m",
                    "rotor_inertia", "motor_time_constant", "motor_torque_max", "max_rotor_speed")


def _mark_if_edited(vehicle: Vehicle) -> Vehicle:
    """A loaded vehicle named like a preset but with other physics is renamed ``"<preset> (edited: <fields>)"`` and
    its notes say so, so that results never record an edited copy as the preset (issue 21: an edited
    ``fbl vehicle paper-x > my.toml`` kept the name "paper-x")."""
    if vehicle.name not in PRESETS:
        return vehicle
    ref = preset(vehicle.name)
    changed = [f for f in _PHYSICAL_FIELDS if not _same_value(getattr(vehicle, f), getattr(ref, f))]
    if not changed:
        return vehicle
    edit = f"Edited from the preset {vehicle.name!r}: {', '.join(changed)} changed (the source describes the preset)."
    return vehicle.replace(name=f"{vehicle.name} (edited: {', '.join(changed)})",
                           notes=edit + (" " + vehicle.notes if vehicle.notes else ""))


def _same_value(a: object, b: object) -> bool:
    """Equal parameters: both None, or arrays of the same shape and values."""
    if a is None or b is None:
        return a is b
    return bool(np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float)))


def _num(v: float) -> str:
    v = float(v)
    return "0" if v == 0 else repr(v)


def _toml_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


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


# --------------------------------------------------------------------- presets
_PAPER_NOTE = (
    "ASSUMED, not from the paper (which publishes no vehicle): m = 1.2 kg, arm 0.225 m, "
    "Ixx = Iyy = 0.0131, Izz = 0.0234 kg m^2 and k_m/k_f = 0.0237 m from a later paper of the same group "
    "as re-implemented by a third party; k_f chosen so hover is 476.05 rad/s, matching the paper's input; "
    "rotor inertia 6e-5 kg m^2 is a plausible 10-inch-propeller value."
)
_PAPER_HOVER = 476.05
_PAPER_MASS = 1.2
_PAPER_KF = _PAPER_MASS * 9.81 / (4 * _PAPER_HOVER**2)


def _ring(n: int, arm: float, phase: float, first_direction: int) -> tuple[np.ndarray, np.ndarray]:
    ang = phase + 2 * np.pi * np.arange(n) / n
    pos = np.round(np.stack([arm * np.cos(ang), arm * np.sin(ang), np.zeros(n)], axis=1), 12)
    dirs = first_direction * (-1.0) ** np.arange(n)
    return pos, dirs


def _paper(layout: str) -> Vehicle:
    # '+': rotors on +x, +y, -x, -y; 'x': front-right, front-left, rear-left, rear-right.
    pos, dirs = _ring(4, 0.225, 0.0 if layout == "+" else -np.pi / 4, 1)
    return Vehicle(
        name="paper" if layout == "+" else "paper-x",
        mass=_PAPER_MASS,
        inertia=np.diag([0.0131, 0.0131, 0.0234]),
        rotor_positions=pos,
        rotor_directions=dirs,
        k_f=_PAPER_KF,
        k_m=0.0237 * _PAPER_KF,
        rotor_inertia=6e-5,
        gravity=9.81,
        notes=_PAPER_NOTE + f" Layout: {'plus' if layout == '+' else 'X'}.",
        hover_speed_documented=_PAPER_HOVER,
        source="none: assumed (Martini et al. 2024 publish no vehicle; see notes)",
    )


def _hexa() -> Vehicle:
    hover = 520.0
    mass = 2.0
    k_f = mass * 9.81 / (6 * hover**2)
    pos, dirs = _ring(6, 0.275, 0.0, 1)
    return Vehicle(
        name="hexa", mass=mass, inertia=np.diag([0.030, 0.030, 0.055]),
        rotor_positions=pos, rotor_directions=dirs, k_f=k_f, k_m=0.02 * k_f, rotor_inertia=8e-5,
        notes="ASSUMED generic 2 kg hexacopter (arm 0.275 m, alternating spin), k_f set for hover at 520 rad/s.",
        hover_speed_documented=hover, source="none: assumed",
    )


# ----------------------------------------------------------- published parameter sets (NOTES.md "Real vehicles")
#: RotorPy's rotor order r1..r4: front-left, front-right, rear-right, rear-left (unit vectors times the arm).
_ROTORPY_X = np.array([[1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [-1.0, -1.0, 0.0], [-1.0, 1.0, 0.0]]) * np.sqrt(0.5)
#: RotorPy's ``rotor_directions`` [1, -1, 1, -1] make the yaw torque ``+k_m d_i w_i^2``; fbl's convention is
#: ``-k_m d_i w_i^2`` (d = +1 spins about +z_body), so the same rotors have fbl directions of the other sign.
_ROTORPY_DIRS = -np.array([1.0, -1.0, 1.0, -1.0])
_ROTORPY_NOTE = ("Spin directions: RotorPy's rotor_directions [1, -1, 1, -1] give the yaw torque +k_m d w^2, fbl's "
                 "convention -k_m d w^2, so fbl's directions are their negatives (the same physical rotors). "
                 "Rotor hubs in the body plane (z = 0); no motor torque limit is published (unlimited).")
#: PX4 / rotors_simulator motors (the X500's and the Iris's): first-order spin-up and spin-down time constants [s].
_PX4_TAU_UP, _PX4_TAU_DOWN = 0.0125, 0.025
_PX4_KF = 8.54858e-6  # motorConstant [N s^2]
_PX4_KM = 0.016 * _PX4_KF  # momentConstant 0.016 m times k_f [N m s^2]
_PX4_LAG_NOTE = (f"Motor lag: the source gives {1e3 * _PX4_TAU_UP:g} ms spin-up and {1e3 * _PX4_TAU_DOWN:g} ms "
                 f"spin-down; fbl models one first-order lag (plants and the controller's servo model), the slower "
                 f"{1e3 * _PX4_TAU_DOWN:g} ms: the conservative choice for a stability boundary, and a linearised "
                 f"analysis sees one time constant. The {1e3 * _PX4_TAU_UP:g} ms spin-up is not modelled. "
                 "k_m = momentConstant 0.016 m x k_f. Rotor hubs in the body plane: the source's hub heights change "
                 "no torque of the model (thrust is along z_body); no motor torque limit is published (unlimited).")


def _crazyflie() -> Vehicle:
    return Vehicle(
        name="crazyflie", mass=0.03, inertia=np.diag([1.43e-5, 1.43e-5, 1.43e-5 + 1.43e-5]),
        rotor_positions=0.043 * _ROTORPY_X, rotor_directions=_ROTORPY_DIRS, k_f=2.3e-8, k_m=7.8e-10,
        rotor_inertia=3.5e-8, motor_time_constant=0.072, max_rotor_speed=2500.0,
        source="RotorPy rotorpy/vehicles/crazyflie_params.py (Crazyflie 2.x: mass, inertia, arm 0.043 m X, k_eta, "
               "k_m, tau_m, rotor_speed_max); motor time constant 0.072 s identified from flight data: Eschmann, "
               "Albani, Loianno 2024, arXiv 2404.07837; rotor inertia: utiasDSL drone-models",
        notes="Inertia: the published Izz = 2.89e-5 kg m^2 exceeds Ixx + Iyy = 2.86e-5 by 1 % (no rigid body has "
              "that: the triangle inequality); ASSUMED Izz = Ixx + Iyy (the flat-plate limit, the physical value "
              "nearest the published one). Rotor inertia 3.5e-8 kg m^2 ASSUMED from utiasDSL drone-models "
              "(RotorPy publishes none; marked uncertain at that source). RotorPy's own notes: k_eta is inferred "
              "from 14.5 g of thrust at 2500 rad/s and its k_m 'is mostly made up'. " + _ROTORPY_NOTE,
    )


def _crazyflie_brushless() -> Vehicle:
    return Vehicle(
        name="crazyflie-brushless", mass=0.044, inertia=np.diag([3.3e-5, 3.6e-5, 5.9e-5]),
        rotor_positions=0.043 * _ROTORPY_X, rotor_directions=_ROTORPY_DIRS, k_f=4.052e-8, k_m=7.8e-10,
        rotor_inertia=3.5e-8, motor_time_constant=0.05, max_rotor_speed=3100.0,
        source="RotorPy rotorpy/vehicles/crazyfliebrushless_params.py (Crazyflie 2.1 Brushless with propeller "
               "guards: mass, inertia, k_eta, tau_m, rotor_speed_max), which cites Grafe et al. 2026, "
               "arXiv 2603.05944",
        notes="ASSUMED where nothing is identified for the brushless: the arm 0.043 m and k_m 7.8e-10 N m s^2 are "
              "the values of RotorPy's file, carried over from its Crazyflie 2.x file (the same arm constant and the "
              "same Forster 2015 citation); the rotor inertia 3.5e-8 kg m^2 is the Crazyflie 2.x's (utiasDSL), "
              "not published for the brushless, whose larger propellers make it likely larger (up to ~2x). "
              + _ROTORPY_NOTE,
    )


def _hummingbird() -> Vehicle:
    r, m_rotor = 0.10, 0.009
    return Vehicle(
        name="hummingbird", mass=0.5, inertia=np.diag([3.65e-3, 3.68e-3, 7.03e-3]),
        rotor_positions=0.17 * _ROTORPY_X, rotor_directions=_ROTORPY_DIRS, k_f=5.57e-6, k_m=1.36e-7,
        rotor_inertia=m_rotor * (2 * r) ** 2 / 12, motor_time_constant=0.005, max_rotor_speed=1500.0,
        source="RotorPy rotorpy/vehicles/hummingbird_params.py (AscTec Hummingbird: mass, inertia, arm 0.17 m X, "
               "k_eta, k_m, tau_m, rotor_speed_max, rotor_radius 0.10 m)",
        notes=f"Rotor inertia ASSUMED {m_rotor * (2 * r) ** 2 / 12:.3g} kg m^2 (not published): a {1e3 * m_rotor:g} g "
              f"two-blade propeller (the rotor mass of rotors_simulator's hummingbird.xacro) of radius {r:g} m "
              "(RotorPy's rotor_radius) as a thin rod of length 2r, m (2r)^2 / 12. RotorPy's rotor_speed_max 1500 "
              "rad/s gives a thrust-to-weight ratio of about 10, kept as published (a loose bound). " + _ROTORPY_NOTE,
    )


def _x500() -> Vehicle:
    a, m_rotor = 0.174, 0.016076923076923075
    # PX4 order: rotor_0 front-right ccw, rotor_1 rear-left ccw, rotor_2 front-left cw, rotor_3 rear-right cw
    pos = np.array([[a, -a, 0.0], [-a, a, 0.0], [a, a, 0.0], [-a, -a, 0.0]])
    return Vehicle(
        name="x500", mass=2.0 + 4 * m_rotor, inertia=np.diag([0.02166666666666667, 0.02166666666666667,
                                                              0.04000000000000001]),
        rotor_positions=pos, rotor_directions=np.array([1.0, 1.0, -1.0, -1.0]), k_f=_PX4_KF, k_m=_PX4_KM,
        rotor_inertia=2.649858234714004e-05, motor_time_constant=_PX4_TAU_DOWN, max_rotor_speed=1000.0,
        source="PX4-gazebo-models models/x500_base/model.sdf (Holybro X500: base link mass and inertia; rotor links' "
               "mass, hub positions (+-0.174, +-0.174) m, Izz, spin directions) and models/x500/model.sdf (motor "
               "plugin: motorConstant, momentConstant, timeConstantUp/Down, maxRotVelocity)",
        notes="Mass = base link 2.0 kg + 4 rotor links of 0.016077 kg; the inertia is the base link's: the rotor "
              "links as point masses at the hubs would add ~0.0022 kg m^2 about x and y and ~0.0039 about z "
              "(~10 %), not added. Spin directions: PX4's ccw rotors 0 and 1 are +1 (about +z_body). " + _PX4_LAG_NOTE,
    )


def _iris() -> Vehicle:
    ixx, iyy = 0.0347563, 0.0458929
    m_rotor, r = 0.005, 0.1
    # rotors_simulator order: front_right ccw, back_left ccw, front_left cw, back_right cw
    pos = np.array([[0.13, -0.22, 0.0], [-0.13, 0.20, 0.0], [0.13, 0.22, 0.0], [-0.13, -0.20, 0.0]])
    j_r = m_rotor * (4 * r**2 + 0.015**2) / 12  # the source's cuboid rotor without its x10 slowdown factor
    return Vehicle(
        name="iris", mass=1.5 + 4 * m_rotor, inertia=np.diag([ixx, iyy, ixx + iyy]),
        rotor_positions=pos, rotor_directions=np.array([1.0, 1.0, -1.0, -1.0]), k_f=_PX4_KF, k_m=_PX4_KM,
        rotor_inertia=j_r, motor_time_constant=_PX4_TAU_DOWN, max_rotor_speed=838.0,
        source="ethz-asl/rotors_simulator rotors_description/urdf/iris.xacro (3DR Iris: mass, body inertia, rotor "
               "positions and directions, rotor mass and radius, motor_constant, moment_constant, "
               "time_constant_up/down, max_rot_velocity)",
        notes="Rotor layout not square, as published: hubs at x = +-0.13 m, y = +-0.22 m (front) and +-0.20 m "
              "(back). Inertia: the published Izz = 0.0977 kg m^2 exceeds Ixx + Iyy = 0.0806 (no rigid body has "
              "that: the triangle inequality); ASSUMED Izz = Ixx + Iyy (the flat-plate limit, the physical value "
              f"nearest the published one), Ixx and Iyy as published. Rotor inertia {j_r:.4g} kg m^2: the source's "
              "cuboid rotor (5 g, 0.2 x 0.015 m) without its x10 'rotor_velocity_slowdown_sim' factor (the published "
              "value is 10x the physical one, a simulation device). Mass = base 1.5 kg + 4 rotors of 0.005 kg. "
              "Motors: the X500's constants. " + _PX4_LAG_NOTE,
    )


def _paper_x_jr0() -> Vehicle:
    v = _paper("x")
    return v.replace(name="paper-x-jr0", rotor_inertia=0.0,
                     notes=v.notes + " Variant with rotor inertia 0: no gyroscopic or rotor-reaction torque, so the "
                     "MuJoCo plant and the N-E model describe the same physics (see docs/mujoco_agreement.md).")


PRESETS = {"paper": lambda: _paper("+"), "paper-x": lambda: _paper("x"), "paper-x-jr0": _paper_x_jr0,
           "hexa": _hexa, "crazyflie": _crazyflie, "crazyflie-brushless": _crazyflie_brushless,
           "hummingbird": _hummingbird, "x500": _x500, "iris": _iris}
"""Preset factories by name."""


def preset(name: str) -> Vehicle:
    """One of the preset vehicles (``PRESETS``): the assumed ``paper`` (plus layout), ``paper-x``, ``paper-x-jr0`` and
    ``hexa``, and the published ``crazyflie``, ``crazyflie-brushless``, ``hummingbird``, ``x500`` and ``iris``
    (``docs/vehicles.md``).

    Parameters
    ----------
    name : str
        A key of ``PRESETS``.

    Returns
    -------
    Vehicle
    """
    if name not in PRESETS:
        raise ParameterError("vehicle", name, "a preset name (" + ", ".join(PRESETS) + ") or a .toml file")
    return PRESETS[name]()


def load_vehicle(spec: str | Path | Vehicle) -> Vehicle:
    """A vehicle from a preset name, a TOML file path, or a :class:`Vehicle` (returned as is).

    Parameters
    ----------
    spec : str, Path or Vehicle
        A preset name (``PRESETS``), a path to a ``.toml`` vehicle file, or a vehicle.

    Returns
    -------
    Vehicle
    """
    if isinstance(spec, Vehicle):
        return spec
    text = str(spec)
    if text in PRESETS:
        return preset(text)
    path = Path(text)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ParameterError("vehicle", text,
                                 "a preset name (" + ", ".join(PRESETS) + ") or an existing .toml file")
        note_input(path, "the vehicle")
        try:
            content = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) else "it looks binary or is in another encoding"
            raise ParameterError("vehicle", text, "a readable UTF-8 TOML vehicle file", why) from None
        return Vehicle.from_toml(content, source=str(path))
    return preset(text)


def _cell(v: float | None, unit: float = 1.0) -> str:
    return "-" if v is None else f"{float(v) * unit:.6g}"


def preset_table() -> str:
    """The presets as two Markdown tables (parameters; source and assumptions), as ``docs/vehicles.md`` shows them
    and ``fbl vehicle --table`` prints them: generated from :data:`PRESETS`, so the page cannot drift from the code.

    Returns
    -------
    str
        Markdown text ending with a newline.
    """
    head = ("| preset | mass [kg] | arm [m] | inertia diag [kg m^2] | k_f [N s^2] | k_m [N m s^2] | motor lag [ms] "
            "| max speed [rad/s] | rotor inertia [kg m^2] | hover [rad/s] | thrust/weight at max |")
    rows = [head, "|" + "---|" * head.count(" | ") + "---|"]
    cites = ["| preset | source | assumptions and departures from the source |", "|---|---|---|"]
    for name in PRESETS:
        v = preset(name)
        arm, hover = v.arm_lengths(), v.hover_speeds()
        arm_s = _cell(arm[0]) if np.allclose(arm, arm[0], rtol=1e-12) else f"{np.min(arm):.6g} .. {np.max(arm):.6g}"
        hov_s = (_cell(hover[0]) if np.allclose(hover, hover[0], rtol=1e-12)
                 else f"{np.min(hover):.6g} .. {np.max(hover):.6g}")
        J = v.inertia
        j_s = ", ".join(_cell(x) for x in np.diag(J)) + ("" if np.count_nonzero(J - np.diag(np.diag(J))) == 0
                                                          else " (full matrix)")
        lag = _cell(v.motor_time_constant, 1e3) if v.motor_time_constant else "0 (ideal)"
        tw = v.thrust_to_weight()
        rows.append(f"| {name} | {_cell(v.mass)} | {arm_s} | {j_s} | {_cell(v.k_f)} | {_cell(v.k_m)} | {lag} "
                    f"| {_cell(v.max_rotor_speed)} | {_cell(v.rotor_inertia)} | {hov_s} | "
                    f"{'-' if tw is None else f'{tw:.3g}'} |")
        cites.append(f"| {name} | {v.source.replace('|', '/') or '-'} | {v.notes.replace('|', '/') or '-'} |")
    return "\n".join(rows) + "\n\n" + "\n".join(cites) + "\n"
