"""Budget baselines: the oracle reads the draw (through the evaluator), the others are fixed."""
from __future__ import annotations

import pytest

from forgeplus_eval import draw_f_break
from forgeplus_eval.budget_baselines import baseline_budget


def test_oracle_is_the_draw_minus_5_n():
    for seed in range(5):
        b = baseline_budget("oracle", "abs_gear", seed)
        assert b.baseline and b.f_max_n == pytest.approx(draw_f_break("abs_gear", seed) - 5.0)


def test_oracle_stays_within_the_cap_and_positive():
    assert baseline_budget("oracle", "steel_gear", 0).f_max_n <= 120.0  # steel breaks near 230 N


def test_fixed_and_no_ceiling():
    assert baseline_budget("fixed", "glass_bottle", 0).f_max_n == 60.0
    assert baseline_budget("no_ceiling", "abs_gear", 3).f_max_n == 120.0


def test_unknown_baseline_names_the_choices():
    with pytest.raises(Exception, match="valid choices: oracle, fixed, no_ceiling"):
        baseline_budget("cautious", "abs_gear", 0)
