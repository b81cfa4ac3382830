"""The helix-against-periodic-paths study (sweeps.periodic_study): its comparison states what it compares.

On the circle flown at a constant heading the tilt is constant, so its RMS tilt is its peak tilt and the helix at
either is the same penalty map; the study's two comparisons must then agree cell by cell. Bad specifications are
refused naming the parameter."""

from __future__ import annotations

import numpy as np
import pytest

from fbl.errors import ParameterError
from sweeps.periodic_study import StudySpec, compare, table


def test_on_the_fixed_heading_circle_the_helix_at_the_rms_tilt_is_the_helix_at_the_peak():
    r = compare("paper-x-jr0", "circle-fixed-heading", 15.0, radius=1.0, n=2)
    assert r["plant"] == "analytic" and r["cells"] == 4
    assert r["rms_tilt_deg"] == pytest.approx(15.0, abs=0.05)  # the period's 20 ms rounding moves the tilt a little
    peak = np.array(r["penalty_helix_peak"], dtype=float)
    rms = np.array(r["penalty_helix_rms"], dtype=float)
    np.testing.assert_allclose(rms, peak, atol=2e-3)  # 0.05 deg of tilt apart
    assert r["flyable"] >= 1 and r["vs_peak"]["median_pp"] == pytest.approx(r["vs_rms"]["median_pp"], abs=0.2)
    assert "circle-fixed-heading" in table({"rows": [r]})


@pytest.mark.parametrize(("kwargs", "name"), [({"vehicles": ("nope",)}, "nope"), ({"paths": ("helix",)}, "path"),
                                              ({"peak_tilt_deg": 0.0}, "peak_tilt_deg"), ({"n": 1}, "n"),
                                              ({"radius": -1.0}, "radius")])
def test_a_bad_study_is_refused_naming_the_parameter(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        StudySpec(**kwargs)


def test_a_path_the_rotors_cannot_fly_is_a_row_saying_so_not_a_map_of_no_stable_ki():
    """The X500's 1 m nose-first lemniscate at 20 deg asks for yaw drag torques its rotors cannot make: the row
    names why (the peak tilt, the radius that fits) and its cells are "not flyable"; the helix side is still there."""
    row = compare("x500", "lemniscate", 20.0, 1.0, n=2)
    assert row["refused"] is not None and "peak_tilt_deg = 20" in row["refused"] and "radius >= about" in row["refused"]
    assert row["flyable"] == 0 and row["penalty_path"] == [None] * 4
    assert set(row["status_path"]["cel"]) == {"not flyable"}
    assert compare("crazyflie-brushless", "lemniscate", 20.0, 1.0, n=2)["refused"] is None
