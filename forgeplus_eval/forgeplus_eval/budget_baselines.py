"""Budget baselines of FORGE-plus (section 5.3), each labelled as a baseline.

- ``oracle``: F_break - 5 N, the "optimal" budget if clamp fidelity were perfect. It
  cheats by reading the hidden per-episode draw, which is why it lives here, on the
  evaluator's side: the one budget allowed to read it.
- ``fixed``: one global ceiling of 60 N for every object.
- ``no_ceiling``: the 120 N global cap alone.

The system under test sets its budget from the object's identity instead
(``forgeplus_llm.budget``; the class table of the paper's budgets: ``forgeplus_control.budgets``).
"""
from __future__ import annotations

from dataclasses import dataclass

from forgeplus_control.clamp import GLOBAL_CAP_N

from .errors import EvalError
from .fragility import draw_f_break

__all__ = ["BUDGETS", "BUDGET_BASELINES", "ORACLE_MARGIN_N", "FIXED_BUDGET_N", "NO_CEILING_N", "BaselineBudget",
           "baseline_budget"]

BUDGET_BASELINES: tuple[str, ...] = ("oracle", "fixed", "no_ceiling")
# every budget setter a sweep offers, in the tables' order. supervisor (the default): the budget
# setter's F_max from the object's identity, asked once per class before the shards run;
# class_table: the paper's class budgets (forgeplus_control.budgets), a labelled baseline like the others
BUDGETS: tuple[str, ...] = ("supervisor", "class_table", *BUDGET_BASELINES)
ORACLE_MARGIN_N = 5.0  # the paper's epsilon
FIXED_BUDGET_N = 60.0
NO_CEILING_N = GLOBAL_CAP_N  # the ForceClamp's global cap alone
_MIN_BUDGET_N = 0.5  # a ceiling must stay positive even for a part that breaks below the margin


@dataclass(frozen=True)
class BaselineBudget:
    name: str
    f_max_n: float
    baseline: bool = True
    note: str = ""


def baseline_budget(name: str, object_class: str, seed: int) -> BaselineBudget:
    """The baseline ``name``'s ceiling [N] for episode ``seed`` of ``object_class``."""
    if name == "oracle":
        f = draw_f_break(object_class, seed) - ORACLE_MARGIN_N
        return BaselineBudget(name, min(max(f, _MIN_BUDGET_N), NO_CEILING_N), note="reads the hidden F_break draw")
    if name == "fixed":
        return BaselineBudget(name, FIXED_BUDGET_N, note="one global ceiling for every object")
    if name == "no_ceiling":
        return BaselineBudget(name, NO_CEILING_N, note="the 120 N global cap alone")
    raise EvalError(f"unknown budget baseline {name!r}; valid choices: {', '.join(BUDGET_BASELINES)}")
