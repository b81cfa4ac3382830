"""The preset vehicles: the assumed ones of the paper's examples and the published parameter sets.

``docs/vehicles.md`` is :func:`preset_table` (``fbl vehicle --table``), generated from :data:`PRESETS`, so the page
cannot drift from the code; NOTES.md "Real vehicles" says where each published set comes from.
"""

from __future__ import annotations

import numpy as np

from fbl.dynamics.vehicle import Vehicle
from fbl.errors import ParameterError

__all__ = ["PRESETS", "preset", "preset_table"]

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
    # the Crazyflie 2.x's rotor layout, k_m and rotor inertia, carried over (the notes say where from)
    return _crazyflie().replace(
        name="crazyflie-brushless", mass=0.044, inertia=np.diag([3.3e-5, 3.6e-5, 5.9e-5]), k_f=4.052e-8,
        motor_time_constant=0.05, max_rotor_speed=3100.0,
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
