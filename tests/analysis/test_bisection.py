"""The one bisection (``fbl.analysis.bisection``) on synthetic monotone predicates with known thresholds."""

from __future__ import annotations

import numpy as np
import pytest

from fbl.analysis import bisection as bs
from fbl.errors import FblError, ParameterError

RTOL = 1e-6


def below(x0: float):
    """Stable strictly below x0: the threshold is exactly x0."""
    return lambda x: x < x0


@pytest.mark.parametrize("geometric", [False, True])
@pytest.mark.parametrize("x0", [3.7, 0.012, 1234.5])
def test_final_bracket_contains_the_threshold_and_is_rtol_wide(x0, geometric):
    r = bs.bisect(below(x0), 0.5 * x0, 1.5 * x0, RTOL, geometric=geometric)
    assert r.ok
    assert r.stable < x0 <= r.unstable
    assert r.unstable - r.stable <= RTOL * r.stable
    expected_mid = np.sqrt(r.stable * r.unstable) if geometric else 0.5 * (r.stable + r.unstable)
    assert r.value == expected_mid


def test_a_decreasing_bracket_is_narrowed_from_its_stable_end():
    # a lower gain margin: stable at 1, unstable at 0.01, the loop turns unstable at 0.3 and below
    a, b = bs.narrow(lambda _, k: k > 0.3, [1.0], [0.01], RTOL, geometric=True)
    assert b[0] <= 0.3 < a[0] and abs(b[0] - a[0]) <= RTOL * a[0]


def test_widens_upward_while_stable():
    x0 = 37.0
    r = bs.bisect(below(x0), 1.0, 2.0, RTOL)  # top starts 18x below the threshold: it doubles 5 times
    assert r.ok and r.stable < x0 <= r.unstable


def test_widens_downward_with_shrink():
    x0 = 0.01
    r = bs.bisect(below(x0), 1.0, 2.0, RTOL, shrink=4.0, floor=1e-6)
    assert r.ok and r.stable < x0 <= r.unstable and r.unstable - r.stable <= RTOL * r.stable


def test_no_stable_value_down_to_the_floor():
    r = bs.bisect(lambda x: False, 1.0, 2.0, RTOL, shrink=4.0, floor=1e-3)
    assert r.status == bs.NO_STABLE_VALUE and not r.ok
    assert r.value == 0.0 and r.unstable == 1e-3  # the floor itself was tried


def test_unstable_lower_end_without_shrink_is_an_error():
    with pytest.raises(FblError, match="K_i = 1"):
        bs.bisect(lambda x: False, 1.0, 2.0, RTOL, name="K_i")


def test_no_unstable_value_up_to_the_ceiling():
    r = bs.bisect(lambda x: True, 1.0, 2.0, RTOL, ceiling=100.0)
    assert r.status == bs.NO_UNSTABLE_VALUE and r.stable <= 100.0 < r.unstable


def test_integer_values_end_at_adjacent_integers():
    seen = []

    def stable(d: float) -> bool:
        seen.append(d)
        return d <= 17  # a delay of 17 ticks is the last stable one

    r = bs.bisect(stable, 0.0, 200.0, RTOL, integer=True)
    assert (r.stable, r.unstable) == (17.0, 18.0)
    assert all(float(d).is_integer() for d in seen)


def test_batched_integer_points_are_whole_numbers_without_repeats():
    calls = []

    def fly(points, values):
        calls.append(values.copy())
        return values <= np.array([3, 40])[points]

    res = bs.bisect_batched(fly, np.array([0.0, 0.0]), np.array([9.0, 200.0]), candidates=5, integer=True)
    assert res["stable"].tolist() == [3.0, 40.0] and res["unstable"].tolist() == [4.0, 41.0]
    for v in calls[1:]:
        assert np.all(v == np.round(v))


def test_batched_equals_scalar_bit_for_bit():
    rng = np.random.default_rng(0)
    x0 = rng.uniform(1.0, 100.0, 12)
    lo, hi = 0.5 * x0, 1.5 * x0
    for geometric in (False, True):
        res = bs.bisect_batched(lambda p, v: v < x0[p], lo, hi, rtol=RTOL, candidates=1, geometric=geometric,
                                max_rounds=400)
        for i in range(x0.size):
            r = bs.bisect(below(x0[i]), lo[i], hi[i], RTOL, geometric=geometric)
            assert (r.stable, r.unstable, r.value) == (res["stable"][i], res["unstable"][i], res["value"][i])


def test_batched_brackets_shrink_by_candidates_plus_one_per_round():
    x0 = np.array([0.3, 0.7])
    res = bs.bisect_batched(lambda p, v: v < x0[p], np.zeros(2) + 0.1, np.ones(2), rtol=1e-3, candidates=3)
    assert res["status"] == ["ok", "ok"]
    assert np.all(res["stable"] < x0) and np.all(x0 <= res["unstable"])
    # each round divides the width 0.9 by 4 (+ 1 round for the ends); done at width <= 1e-3 a with a in
    # [0.1, 1): between ceil(log4(0.9 / 1e-3)) = 5 and ceil(log4(0.9 / 1e-4)) = 7 narrowing rounds
    assert 1 + 5 <= res["rounds"] <= 1 + 7


def test_batched_reports_wrong_ends():
    res = bs.bisect_batched(lambda p, v: v < np.array([5.0, 0.5, 50.0])[p], np.ones(3), np.full(3, 10.0))
    assert res["status"] == ["ok", "unstable at the stable end", "stable at the unstable end"]
    assert np.isnan(res["value"][1:]).all()


@pytest.mark.parametrize("rtol", [0.0, -1e-3, 0.5, 1.0, float("nan"), "0.1"])
def test_rtol_out_of_range_is_a_parameter_error(rtol):
    with pytest.raises(ParameterError, match="rtol"):
        bs.bisect(below(1.0), 0.5, 2.0, rtol)


def test_signed_search_brackets_every_root_to_rtol_from_either_side():
    # f = log(x / x0): negative (stable) below x0; starting brackets below, around and above the roots
    x0 = np.array([0.003, 0.7, 1.0, 55.0])
    br = bs.solve_signed(lambda i, x: np.log(x / x0[i]), np.full(4, 0.05), np.full(4, 1.2), RTOL,
                         np.full(4, 1e-4), np.full(4, 1e3))
    assert list(br.status) == [bs.OK] * 4
    assert np.all((br.lower < x0) & (x0 <= br.upper))
    assert np.all(br.upper - br.lower <= RTOL * br.lower)
    assert np.all((br.f_lower < 0) & (br.f_upper >= 0))  # both ends are evaluated points


def test_signed_search_gives_up_at_its_floor_and_ceiling():
    br = bs.solve_signed(lambda i, x: np.where(i == 0, 1.0, -1.0), np.full(2, 0.05), np.full(2, 1.2), RTOL,
                         np.full(2, 1e-4), np.full(2, 1e3))
    assert list(br.status) == [bs.NO_STABLE_VALUE, bs.NO_UNSTABLE_VALUE]
    assert br.lower[0] == pytest.approx(1e-4) and br.upper[1] >= 1e3


def test_the_downward_ladder_descends_to_its_floor_below_lo():
    ladder = bs.ladder_down(1.0, 1e-3)
    assert ladder[:3] == [0.9, 0.5, 0.25] and ladder[-1] == 1e-3
    assert all(a > b for a, b in zip(ladder, ladder[1:], strict=False)) and max(ladder) < 1.0
