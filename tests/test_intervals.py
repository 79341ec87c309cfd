"""The Wilson score interval against published values, its ends, and its bad inputs; the exact
McNemar test by hand and by its definition, and two cells' episodes paired by seed."""
from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import pytest

from forgeplus_eval.intervals import wilson_interval
from forgeplus_eval.metrics import EpisodeFacts
from forgeplus_eval.pairs import mcnemar_exact, pair_by_seed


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


# ---- the exact McNemar test and pairing by seed (forgeplus_eval.pairs) ----------------------

@pytest.mark.parametrize(("b", "c", "p"), [
    (0, 5, 2 / 32), (5, 0, 2 / 32),  # 2 * 0.5^5
    (0, 6, 2 / 64), (1, 6, 2 * (1 + 7) / 128), (2, 8, 2 * (1 + 10 + 45) / 1024), (1, 9, 2 * (1 + 10) / 1024),
    (3, 3, 1.0), (0, 0, 1.0), (4, 5, 1.0),  # b = c, and b, c one apart: P[X <= min] >= 1/2
    (0, 1, 1.0)])  # one discordant pair can never be significant
def test_mcnemar_exact_by_hand(b: int, c: int, p: float):
    assert mcnemar_exact(b, c) == pytest.approx(p, rel=1e-12)


def test_mcnemar_exact_is_the_sum_of_the_outcomes_no_likelier_than_the_observed():
    """The two-sided p by its definition: the probability, under Binomial(n, 1/2), of every split of the
    n discordant pairs at most as likely as the observed one, summed in exact fractions."""
    for n in range(13):
        pmf = [Fraction(math.comb(n, i), 2**n) for i in range(n + 1)]
        for b in range(n + 1):
            p = sum((q for q in pmf if q <= pmf[b]), Fraction(0))
            assert mcnemar_exact(b, n - b) == pytest.approx(float(p), rel=1e-12), (b, n - b)
    # many pairs: integers up to the last division (no float overflow of C(1000, i) or 2^1000)
    assert 0.0 < mcnemar_exact(400, 600) < 1e-8 and mcnemar_exact(500, 500) == 1.0
    assert mcnemar_exact(480, 520) == pytest.approx(mcnemar_exact(520, 480)) and 0.2 < mcnemar_exact(480, 520) < 0.3
    with pytest.raises(ValueError, match="discordant"):
        mcnemar_exact(-1, 3)


def _ep(seed: int, ok: bool, cell: str = "c", f_break_n: float | None = None) -> EpisodeFacts:
    return EpisodeFacts(cell=cell, seed=seed, seated=ok, timed_out=not ok, broken=False, f_max_n=10.0,
                        f_break_n=30.0 + seed if f_break_n is None else f_break_n, peak_contact_n=9.0,
                        saturated_ticks=0, attempts=0, actions=(), bad_release=False, release_contact_n=None)


def test_pair_by_seed_counts_the_pairs_each_way():
    a = [_ep(s, ok, "a") for s, ok in ((0, True), (1, True), (2, True), (3, False), (4, True), (5, False), (9, True))]
    b = [_ep(s, ok, "b") for s, ok in ((5, True), (4, False), (3, False), (2, True), (1, False), (0, True), (7, False))]
    c = pair_by_seed(a, b)  # seeds 0-5 both ran; 9 (a only) and 7 (b only) are left out, whatever the order
    assert (c.pairs, c.both, c.only_a, c.only_b, c.neither) == (6, 2, 2, 1, 1)
    assert (c.successes_a, c.successes_b) == (4, 3) and c.p_value == 1.0 and not c.significant()
    flipped = pair_by_seed(b, a)
    assert (flipped.only_a, flipped.only_b, flipped.p_value) == (1, 2, c.p_value)
    # a broken seat is no success: only the first of these succeeded
    broke = dataclasses.replace(_ep(0, True, "b"), broken=True)
    assert pair_by_seed([_ep(0, True)], [broke]).only_a == 1
    six = pair_by_seed([_ep(s, True) for s in range(6)], [_ep(s, False) for s in range(6)])
    assert six.p_value == pytest.approx(2 / 64) and six.significant() and not six.significant(alpha=0.01)
    assert pair_by_seed([_ep(0, True)], [_ep(1, True)]).pairs == 0


def test_pair_by_seed_refuses_what_is_no_pair():
    with pytest.raises(ValueError, match="not the same part"):  # same seed, another F_break draw
        pair_by_seed([_ep(3, True, "a")], [_ep(3, True, "b", f_break_n=99.0)])
    with pytest.raises(ValueError, match="seed 2 twice"):
        pair_by_seed([_ep(2, True), _ep(2, False)], [_ep(2, True)])
