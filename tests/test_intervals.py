"""The Wilson score interval against published values, its ends, and its bad inputs."""
from __future__ import annotations

import pytest

from forgeplus_eval.intervals import wilson_interval


# Newcombe 1998 (Stat. Med. 17:857-872), table I, method 3 (score interval, no continuity correction)
@pytest.mark.parametrize(("k", "n", "lower", "upper"), [
    (81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718)])
def test_wilson_matches_newcombes_table(k: int, n: int, lower: float, upper: float):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(lower, abs=5e-5) and hi == pytest.approx(upper, abs=5e-5)


def test_wilson_ends_and_symmetry():
    assert wilson_interval(0, 10) == (0.0, pytest.approx(1.96**2 / (10 + 1.96**2)))  # z^2 / (n + z^2)
    assert wilson_interval(10, 10) == (pytest.approx(10 / (10 + 1.96**2)), 1.0)
    lo, hi = wilson_interval(3, 8)
    assert (1 - hi, 1 - lo) == pytest.approx(wilson_interval(5, 8))  # failures' interval mirrors successes'
    assert wilson_interval(0, 0) == (0.0, 1.0)  # no episodes: nothing known
    narrow, wide = wilson_interval(5, 10, z=1.0), wilson_interval(5, 10, z=2.58)
    assert wide[0] < narrow[0] < 0.5 < narrow[1] < wide[1]


@pytest.mark.parametrize(("k", "n", "z"), [(3, 2, 1.96), (-1, 5, 1.96), (1, 5, 0.0)])
def test_wilson_rejects_impossible_counts(k: int, n: int, z: float):
    with pytest.raises(ValueError, match="must be positive|0 <= k <= n"):
        wilson_interval(k, n, z)
