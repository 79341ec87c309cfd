"""Two cells run on the same seeds, compared as pairs: the exact McNemar test.

Episode i of every cell of a sweep has seed ``--seed + i``, and its part's hidden ``F_break``
is drawn from (object class, seed) alone (:func:`.fragility.draw_f_break`); so two cells of the
same class run on the same seeds met the same parts, and their outcomes are pairs, not two
independent samples. Comparing their rates as if independent throws that away: the pairs in
which both cells succeeded, or both failed, say nothing about which is better; only the
discordant pairs (one succeeded, the other not) do, and under "no difference" each of those
falls either way with probability 1/2.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from .metrics import EpisodeFacts

__all__ = ["ALPHA", "PairedComparison", "mcnemar_exact", "pair_by_seed"]

ALPHA = 0.05  # the level the report calls a difference significant at


def mcnemar_exact(b: int, c: int) -> float:
    """The two-sided p-value of the exact McNemar test of ``b`` pairs in which only the first
    succeeded against ``c`` in which only the second did (the concordant pairs do not enter)."""
    if b < 0 or c < 0:
        raise ValueError(f"need b >= 0 and c >= 0 discordant pairs, got b={b}, c={c}")
    # McNemar 1947 (Psychometrika 12:153-157), in its exact (binomial) form: under H0, b ~ Binomial(b + c, 1/2);
    # p = min(1, 2 P[X <= min(b, c)]) = min(1, 2 sum_{i=0}^{min(b,c)} C(b+c, i) / 2^(b+c)); no discordant pair: p = 1
    n = b + c
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1))
    p: float = 2 * tail / 2**n  # int / int: one correctly rounded division of exact integers, for any n
    return min(1.0, p)


@dataclass(frozen=True)
class PairedComparison:
    """Two cells' outcomes on their common seeds: how many pairs each way, and the test's p."""

    pairs: int  # seeds both cells ran
    both: int  # pairs in which both succeeded
    only_a: int  # ... only the first
    only_b: int  # ... only the second
    neither: int
    p_value: float  # :func:`mcnemar_exact` of (only_a, only_b)

    @property
    def successes_a(self) -> int:
        return self.both + self.only_a

    @property
    def successes_b(self) -> int:
        return self.both + self.only_b

    def significant(self, alpha: float = ALPHA) -> bool:
        return self.p_value < alpha


def _by_seed(facts: Iterable[EpisodeFacts], name: str) -> dict[int, EpisodeFacts]:
    out: dict[int, EpisodeFacts] = {}
    for f in facts:
        if f.seed in out:
            raise ValueError(f"seed {f.seed} twice in {name} ({f.cell}): a cell runs each seed once")
        out[f.seed] = f
    return out


def pair_by_seed(a: Iterable[EpisodeFacts], b: Iterable[EpisodeFacts],
                 outcome: Callable[[EpisodeFacts], bool] = lambda f: f.succeeded) -> PairedComparison:
    """Cell ``a``'s and cell ``b``'s episodes paired by seed (a seed only one of them ran is left
    out), each counted by ``outcome`` (default success, :attr:`.metrics.EpisodeFacts.succeeded`;
    e.g. ``lambda f: f.broken`` for breaks), and tested.

    Raises ``ValueError`` if a seed appears twice in one cell, or if a pair's ``F_break`` differ:
    then the two did not meet the same part (another class, or another fragility table)."""
    by_a, by_b = _by_seed(a, "a"), _by_seed(b, "b")
    common = sorted(set(by_a) & set(by_b))
    for seed in common:
        if by_a[seed].f_break_n != by_b[seed].f_break_n:
            raise ValueError(f"seed {seed}: F_break {by_a[seed].f_break_n} N in {by_a[seed].cell} but "
                             f"{by_b[seed].f_break_n} N in {by_b[seed].cell}: not the same part, not a pair")
    outcomes = [(outcome(by_a[s]), outcome(by_b[s])) for s in common]
    only_a, only_b = outcomes.count((True, False)), outcomes.count((False, True))
    return PairedComparison(pairs=len(common), both=outcomes.count((True, True)), only_a=only_a, only_b=only_b,
                            neither=outcomes.count((False, False)), p_value=mcnemar_exact(only_a, only_b))
