"""Periodic references whose tilt changes along the path, set by their peak tilt: the shapes of issue 31.

* the **figure-eight** at a constant heading (:class:`trajectories.shapes.Lissajous`, ``lissajous``);
* the **circle at a constant heading** (:func:`trajectories.shapes.CircleFixedHeading`,
  ``circle-fixed-heading``): a constant tilt whose direction turns in the body frame;
* the **lemniscate with the heading along the path** (:class:`trajectories.shapes.Lemniscate`,
  ``lemniscate``): the figure-eight's curve (Gerono's lemniscate) flown nose first.

Each is set by its **peak tilt**, the largest angle between the reference thrust and the vertical along one period,
``max_t atan(|a_xy(t)| / (g + a_z(t)))``.  All three are planar (a_z = 0) and their accelerations scale with the
square of the rate, so the peak tilt at rate W is ``atan(c W^2 / g)`` with ``c`` the peak horizontal acceleration
at unit rate: :func:`rate_for_peak_tilt` inverts it in closed form once c is known (found on the shape itself,
:func:`peak_acceleration`).  :func:`peak_tilt` measures any trajectory's.
"""

from __future__ import annotations

import numpy as np

from fbl.errors import ParameterError, check_finite, check_positive
from fbl.kernels.layout import REF_A
from trajectories.reference import Trajectory

__all__ = ["rms_tilt", "peak_tilt", "peak_acceleration", "rate_for_peak_tilt"]


def _horizontal_acceleration(trajectory: Trajectory, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rows = trajectory.tabulate(times)  # type: ignore[attr-defined]
    a = rows[..., REF_A]
    return np.hypot(a[..., 0], a[..., 1]), a[..., 2]


def _tilts(trajectory: Trajectory, period: float, gravity: float, samples: int) -> np.ndarray:
    """(K, B) the thrust tilt atan(|a_xy| / (g + a_z)) [rad] at ``samples`` evenly spaced times of one period (its
    end, which repeats its start, left out)."""
    period = float(check_positive("period", period))
    t = np.linspace(0.0, period, int(samples))[:-1]
    axy, az = _horizontal_acceleration(trajectory, t)
    return np.arctan2(axy, gravity + az)


def peak_tilt(trajectory: Trajectory, period: float, gravity: float = 9.81, samples: int = 20001) -> np.ndarray:
    """(B,) the largest thrust tilt [rad] along one period of a tabulated trajectory: the largest sample, refined
    by the parabola through it and its two neighbours (periodic).

    Parameters
    ----------
    trajectory : Trajectory
        A shape of :mod:`trajectories.shapes` (anything with ``tabulate``).
    period : float
        Its period [s], > 0.
    gravity : float, default 9.81
        g [m/s^2].
    samples : int, default 20001
        Samples over the period (the last one, at the period, repeats the first and is left out).
    """
    tilt = _tilts(trajectory, period, gravity, samples)  # (K, B)
    K, cols = tilt.shape[0], np.arange(tilt.shape[1])
    k = np.argmax(tilt, axis=0)
    y0, y1, y2 = tilt[(k - 1) % K, cols], tilt[k, cols], tilt[(k + 1) % K, cols]
    curv = y0 - 2 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(curv < 0, y1 - 0.125 * (y0 - y2) ** 2 / curv, y1)
    return np.maximum(vertex, y1)


def rms_tilt(trajectory: Trajectory, period: float, gravity: float = 9.81, samples: int = 4001) -> np.ndarray:
    """(B,) the root-mean-square thrust tilt [rad] over one period of a tabulated trajectory: the tilt of
    :func:`peak_tilt` at evenly spaced times.

    Parameters
    ----------
    trajectory, period, gravity
        As :func:`peak_tilt`.
    samples : int, default 4001
        Samples over the period (the last one, at the period, repeats the first and is left out).
    """
    return np.sqrt(np.mean(_tilts(trajectory, period, gravity, samples) ** 2, axis=0))


def peak_acceleration(trajectory: Trajectory, period: float) -> np.ndarray:
    """(B,) the largest horizontal acceleration [m/s^2] along one period (:func:`peak_tilt` at g = 1 gives
    ``atan(c)``; computed from it so that both use the same refinement).

    Parameters
    ----------
    trajectory : Trajectory
        A planar shape (a_z = 0).
    period : float
        Its period [s].
    """
    return np.tan(peak_tilt(trajectory, period, gravity=1.0))


def rate_for_peak_tilt(peak_tilt_rad: float, peak_accel_at_unit_rate: float, gravity: float = 9.81) -> float:
    """The rate W [rad/s] at which a planar shape whose peak horizontal acceleration at W = 1 is ``c`` has the peak
    tilt ``peak_tilt_rad``: ``W = sqrt(g tan(peak) / c)`` (accelerations scale with W^2).

    Parameters
    ----------
    peak_tilt_rad : float
        The peak tilt [rad], in (0, pi/2).
    peak_accel_at_unit_rate : float
        c [m/s^2 per (rad/s)^2] (:func:`peak_acceleration` of the shape at rate 1).
    gravity : float, default 9.81
        g [m/s^2].
    """
    tilt = float(check_finite("peak_tilt", peak_tilt_rad))
    if not (0.0 < tilt < np.pi / 2):
        raise ParameterError("peak_tilt", float(np.degrees(tilt)), "a peak tilt in (0, 90) deg")
    c = float(check_positive("peak_accel_at_unit_rate", peak_accel_at_unit_rate))
    return float(np.sqrt(gravity * np.tan(tilt) / c))
