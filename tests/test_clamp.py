"""ForceClamp: the applied force never exceeds F_max or 120 N, whatever is asked."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forgeplus_control import GLOBAL_CAP_N, ControlError, ForceClamp

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
HUGE = st.floats(min_value=-1e300, max_value=1e300)
COMPONENT = st.one_of(ANY_FLOAT, HUGE, st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0]))
BUDGET = st.one_of(st.floats(min_value=1e-3, max_value=1e6), st.sampled_from([10.0, 100.0, 120.0, 500.0]))


@settings(max_examples=400, deadline=None)
@given(f_max=BUDGET, command=st.lists(COMPONENT, min_size=3, max_size=3))
def test_applied_force_is_bounded(f_max: float, command: list[float]) -> None:
    clamp = ForceClamp(f_max)
    out = clamp.clamp(np.array(command))
    assert out.shape == (3,) and np.all(np.isfinite(out))
    assert np.linalg.norm(out) <= min(f_max, GLOBAL_CAP_N) * (1 + 1e-12)
    assert clamp.stats.peak_command_n <= min(f_max, GLOBAL_CAP_N) * (1 + 1e-12)


@settings(max_examples=200, deadline=None)
@given(
    axes=st.lists(st.floats(min_value=0.1, max_value=1e4), min_size=3, max_size=3),
    command=st.lists(COMPONENT, min_size=3, max_size=3),
)
def test_per_axis_budget_is_bounded(axes: list[float], command: list[float]) -> None:
    clamp = ForceClamp(50.0, per_axis_n=np.array(axes))
    out = clamp.clamp(np.array(command))
    assert np.all(np.abs(out) <= np.minimum(axes, 50.0) * (1 + 1e-12))
    assert np.linalg.norm(out) <= 50.0 * (1 + 1e-12)


def test_in_budget_command_passes_unchanged() -> None:
    clamp = ForceClamp(10.0)
    assert np.array_equal(clamp.clamp(np.array([0.0, 3.0, -4.0])), [0.0, 3.0, -4.0])
    assert clamp.stats.saturations == 0


def test_saturations_and_non_finite_are_recorded() -> None:
    clamp = ForceClamp(10.0)
    clamp.clamp(np.array([0.0, 0.0, -50.0]))
    clamp.clamp(np.array([math.nan, 0.0, 1.0]))
    assert clamp.stats.saturations == 1 and clamp.stats.non_finite == 1
    assert clamp.stats.saturation_log[0] == (1, 50.0, 10.0)


def test_f_max_is_immutable() -> None:
    clamp = ForceClamp(10.0)
    with pytest.raises(ControlError, match="immutable"):
        clamp._f_max = 100.0  # noqa: SLF001 - the point of the test
    with pytest.raises(AttributeError, match="f_max_n.*no setter"):
        clamp.f_max_n = 100.0  # type: ignore[misc]
    assert clamp.f_max_n == 10.0


def test_budget_above_the_cap_is_capped_and_bad_budgets_refused() -> None:
    assert ForceClamp(500.0).f_max_n == GLOBAL_CAP_N
    for bad in (0.0, -5.0, math.nan, math.inf):
        with pytest.raises(ControlError, match="finite positive"):
            ForceClamp(bad)


def test_overshoot_is_measured_not_hidden() -> None:
    clamp = ForceClamp(10.0)
    assert clamp.record_contact(8.0) == 0.0
    assert clamp.record_contact(15.5) == pytest.approx(5.5)
    assert clamp.stats.peak_overshoot_n == pytest.approx(5.5) and clamp.stats.overshoot_ticks == 1
