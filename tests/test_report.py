"""report on results folders written here by hand (a preset's sweep.json files and journals, no
bags): the transfer table pairs only the same cell (its backend and model included), every cell's
outcomes and rates carry their Wilson intervals, and cells on the same seeds are compared as
pairs. The report of a real sweep, its figures drawn from the bags, is in ``tests/test_metrics.py``
(it reuses that file's sweep)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from forgeplus_eval import figures, report
from forgeplus_eval.intervals import wilson_interval
from forgeplus_eval.metrics import EpisodeFacts, cell_metrics, facts_from_record

SLIP = "supervisor-supervisor-{}-abs_gear-slip_tilt"


def _row(cell: str, seated: list[bool]) -> dict[str, object]:
    return cell_metrics(cell, [EpisodeFacts(cell=cell, seed=i, seated=ok, timed_out=not ok, broken=False, f_max_n=10.0,
                                            f_break_n=30.0, peak_contact_n=9.0, saturated_ticks=0, attempts=1,
                                            actions=("regrasp",), bad_release=False, release_contact_n=0.5)
                               for i, ok in enumerate(seated)])


def _sweep(folder: Path, gripper: str, seated: list[bool], **config: object) -> None:
    folder.mkdir(parents=True)
    doc = {"config": {"backend": "reasoned", "model": None, "flow": "pinned", "step_cap_s": 50.0, "seed": 7200,
                      **config}, "budgets": {}, "cells": [_row(SLIP.format(gripper), seated)], "episodes": [],
           "timing": {}}
    (folder / "sweep.json").write_text(json.dumps(doc))
    (folder / "journal.jsonl").write_text("")


def _table(md: str, heading: str) -> list[list[str]]:
    """The cells of the markdown table under ``heading`` (its header row first)."""
    lines = md.split(heading, 1)[1].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    table = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        table.append([c.strip() for c in line.strip("|").split("|")])
    return [table[0], *table[2:]]


def test_transfer_of_a_preset_keeps_the_local_model_apart(tmp_path: Path):
    """The recovery preset's reasoned groups seat every slip, its local-model groups (the same cell
    names, written after them) none: the report shows both, each with its own backend and model."""
    run = tmp_path / "run"
    _sweep(run / "recovery-franka", "franka_hand", [True, True])
    _sweep(run / "recovery-2f140", "robotiq_2f140", [True, True])
    local = {"backend": "openai", "model": "smollm2-135m-local"}
    _sweep(run / "recovery-franka-local", "franka_hand", [False], **local)
    _sweep(run / "recovery-2f140-local", "robotiq_2f140", [False], **local)
    groups = ("recovery-franka", "recovery-2f140", "recovery-franka-local", "recovery-2f140-local")
    (run / "preset.json").write_text(json.dumps({"preset": "recovery", "scale": "smoke", "wall_s": 1.0,
                                                 "groups": {g: {} for g in groups}}))
    md = report.write_report(run, tmp_path / "report").read_text()

    header, *rows = _table(md, "## Cross-gripper transfer (metric 7)")
    rates = sorted((r[header.index("franka_hand_success_rate")], r[header.index("robotiq_2f140_success_rate")])
                   for r in rows)
    assert rates == [("0.0", "0.0"), ("1.0", "1.0")]  # the reasoned cell's 1.0 / 1.0 is not overwritten
    got = {(r[header.index("backend")], r[header.index("model")]): dict(zip(header, r, strict=True)) for r in rows}
    assert set(got) == {("reasoned", "-"), ("openai", "smollm2-135m-local")}
    for key, rate, n in ((("reasoned", "-"), "1.0", "2"), (("openai", "smollm2-135m-local"), "0.0", "1")):
        r = got[key]
        assert r["cell"] == "supervisor-supervisor-abs_gear-slip_tilt" and r["flow"] == "pinned"
        assert (r["franka_hand_success_rate"], r["robotiq_2f140_success_rate"]) == (rate, rate)
        assert (r["franka_hand_episodes"], r["robotiq_2f140_episodes"]) == (n, n)

    header, *rows = _table(md, "## Outcomes per cell")
    assert header == ["cell", "episodes", "success", "breaks", "timeouts"] and len(rows) == 4
    by_cell = {r[0]: r for r in rows}
    # Wilson 95 %: 2 of 2 is [0.34, 1], 0 of 2 [0, 0.66]; 0 of 1 [0, 0.79], 1 of 1 [0.21, 1]
    assert by_cell[f"recovery-franka: {SLIP.format('franka_hand')}"][2:] == [
        "2/2 (0.34-1.00)", "0/2 (0.00-0.66)", "0/2 (0.00-0.66)"]
    local_label = f"recovery-2f140-local: {SLIP.format('robotiq_2f140')} [openai:smollm2-135m-local]"
    assert by_cell[local_label][2:] == ["0/1 (0.00-0.79)", "0/1 (0.00-0.79)", "1/1 (0.21-1.00)"]
    assert (tmp_path / "report" / "fig_outcomes.png").is_file() and "](fig_outcomes.png)" in md


def _record(cell: str, seed: int, ok: bool, f_max_n: float = 10.0) -> dict[str, object]:
    """A journal line of one episode (what the metrics read of it), its bag absent."""
    return {"cell": cell, "seed": seed, "f_max_n": f_max_n, "bag": f"{cell}/ep_{seed}",
            "control": {"completed": ok, "timed_out": not ok, "attempts": 1, "decisions": [], "phase_log": []},
            "verdict": {"broken": False, "f_break_n": 30.0 + seed % 7, "peak_contact_n": 9.0}}


def _journal_sweep(folder: Path, outcomes: dict[str, list[bool]], first_seed: int = 7200, f_max_n: float = 10.0,
                   f_max_of: dict[str, float] | None = None, **config: object) -> None:
    """A sweep of the cells ``outcomes`` names, an episode per flag on seeds ``first_seed + i``, at
    ``F_max`` ``f_max_n`` (or the cell's in ``f_max_of``): its ``sweep.json`` rows and its journal, as
    the sweep writes them."""
    folder.mkdir(parents=True)
    records = {c: [_record(c, first_seed + i, ok, (f_max_of or {}).get(c, f_max_n)) for i, ok in enumerate(oks)]
               for c, oks in outcomes.items()}
    rows = [cell_metrics(c, [facts_from_record(c, r) for r in rs]) for c, rs in records.items()]
    doc = {"config": {"backend": "reasoned", "model": None, "flow": "pinned", "step_cap_s": 50.0, "seed": first_seed,
                      "task": "gear", "policy_note": "learned", **config},
           "budgets": {}, "cells": rows, "episodes": [], "timing": {}}
    (folder / "sweep.json").write_text(json.dumps(doc))
    (folder / "journal.jsonl").write_text("".join(json.dumps(r) + "\n" for rs in records.values() for r in rs))


def test_selectors_on_the_same_seeds_are_compared_as_pairs(tmp_path: Path):
    """Three selectors on the same eight seeds (the same parts), a local model's chain beside them at the
    same F_max, budgets side by side: each two compared seed by seed by the exact McNemar test, the
    difference named not significant where p >= 0.05; a cell on other seeds or another F_max is no pair."""
    run = tmp_path / "run"
    cell = "supervisor-{}-franka_hand-abs_gear-slip_tilt"
    _journal_sweep(run / "recovery-franka", {cell.format("supervisor"): [True] * 8,
                                             cell.format("rules"): [False, False, True, True, True, True, True, False],
                                             cell.format("none"): [True, True] + [False] * 6})
    local = {"backend": "openai", "model": "m"}
    _journal_sweep(run / "recovery-franka-local", {cell.format("supervisor"): [True, False] * 4,
                                                   cell.format("none"): [False] * 8}, **local)  # "none" again: once
    _journal_sweep(run / "recovery-2f140", {c.replace("franka_hand", "robotiq_2f140"): [True] * 4
                                            for c in (cell.format("supervisor"), cell.format("none"))},
                   first_seed=7300)  # both on 7300-7303: a pair of their own
    _journal_sweep(run / "recovery-2f140-local", {cell.format("supervisor").replace("franka_hand", "robotiq_2f140"):
                                                  [True] * 4}, f_max_n=12.0, **local)  # another budget: no pair
    _journal_sweep(run / "recovery-franka-short", {cell.format("press_harder"): [False] * 8},
                   step_cap_s=25.0)  # the same seeds under another step cap: no pair with the 50 s cells
    budget = "{}-none-franka_hand-abs_gear-none"
    _journal_sweep(run / "budget", {budget.format(b): [b == "supervisor"] * 4 for b in ("supervisor", "fixed", "oracle")},
                   f_max_of={budget.format("fixed"): 60.0})  # the oracle's ceiling the budget setter's: not compared
    groups = ("recovery-franka", "recovery-franka-local", "recovery-2f140", "recovery-2f140-local",
              "recovery-franka-short", "budget")
    (run / "preset.json").write_text(json.dumps({"preset": "recovery", "scale": "smoke", "wall_s": 1.0,
                                                 "groups": {g: {} for g in groups}}))
    md = report.write_report(run, tmp_path / "report").read_text()

    header, *rows = _table(md, "## Paired comparisons (the same seeds, the same parts)")
    assert header == ["cell (* varies)", "step cap s", "groups", "A", "B", "pairs", "A success", "B success",
                      "only A", "only B", "McNemar p", "at 0.05"]
    got = {(r[0], r[3], r[4]): r[5:] for r in rows}
    franka, robotiq = "supervisor-*-franka_hand-abs_gear-slip_tilt", "supervisor-*-robotiq_2f140-abs_gear-slip_tilt"
    local_chain = "supervisor [openai:m]"
    assert got == {
        (franka, "supervisor", "rules"): ["8", "8/8", "5/8", "3", "0", "0.25", "not significant at 0.05"],
        (franka, "supervisor", "none"): ["8", "8/8", "2/8", "6", "0", "0.0312", "significant at 0.05"],  # 2 / 2^6
        (franka, "supervisor", local_chain): ["8", "8/8", "4/8", "4", "0", "0.125", "not significant at 0.05"],
        (franka, "rules", "none"): ["8", "5/8", "2/8", "5", "2", "0.453", "not significant at 0.05"],  # 58 / 128
        (franka, "rules", local_chain): ["8", "5/8", "4/8", "2", "1", "1", "not significant at 0.05"],
        (franka, "none", local_chain): ["8", "2/8", "4/8", "1", "3", "0.625", "not significant at 0.05"],
        (robotiq, "supervisor", "none"): ["4", "4/4", "4/4", "0", "0", "1", "not significant at 0.05"],
        ("*-none-franka_hand-abs_gear-none", "supervisor", "fixed"): [
            "4", "4/4", "0/4", "4", "0", "0.125", "not significant at 0.05"],
        ("*-none-franka_hand-abs_gear-none", "oracle", "fixed"): ["4", "0/4", "0/4", "0", "0", "1",
                                                                  "not significant at 0.05"]}
    by_pair = {(r[0], r[3], r[4]): r for r in rows}
    assert by_pair[franka, "supervisor", local_chain][2] == "recovery-franka, recovery-franka-local"
    assert by_pair[franka, "supervisor", "none"][1] == "50"
    assert md.index("## Paired comparisons") < md.index("## Outcomes per cell")

    # the recovery table: each rate with its interval; Wilson 8 of 8 is [0.68, 1], 0 of 8 [0, 0.32]
    assert "| supervisor | 100% (8/8) [0.68-1.00] | 0 [0.00-0.32] | 0 |" in md
    assert "| none | 25% (2/8) [0.07-0.59] | 0 [0.00-0.32] | 6 |" in md
    # the metric tables: an interval column per rate
    header, *rows = _table(md, "### recovery-franka")
    supervisor = dict(zip(header, rows[0], strict=True))
    assert (supervisor["success_rate_ci95"], supervisor["breakage_rate_ci95"]) == ("0.676-1.000", "0.000-0.324")
    assert supervisor["recovery_efficacy_ci95"] == "0.676-1.000"  # every episode ran a recovery (attempts 1)
    # 4 of 8, rounded once: 0.2152 and 0.7848 (not 0.215 -> 0.21 in one table and 0.22 in the other)
    assert "| 50% (4/8) [0.22-0.78] |" in md and "| 4/8 (0.22-0.78) |" in md
    header, *rows = _table(md, "### recovery-franka-local")
    assert dict(zip(header, rows[0], strict=True))["success_rate_ci95"] == "0.215-0.785"
    assert (tmp_path / "report" / "fig_recovery.png").stat().st_size > 10_000


def test_rates_of_a_cell_with_no_episodes_and_of_rows_older_than_the_intervals(tmp_path: Path):
    """A bottle cell not run yet (no episodes: no rate, no interval) beside one run; its sweep.json
    written before the rows carried intervals: the report's tables get them from the counts."""
    run = tmp_path / "run"
    cell = "supervisor-supervisor-franka_hand-{}-rim_wedge"
    _journal_sweep(run / "bottle-recovery", {cell.format("glass_bottle"): [True, True, False]})
    doc = json.loads((run / "bottle-recovery" / "sweep.json").read_text())
    doc["cells"] = [{k: v for k, v in r.items() if "_ci95_" not in k} for r in doc["cells"]]
    doc["cells"].append(cell_metrics(cell.format("plastic_bottle"), []))
    (run / "bottle-recovery" / "sweep.json").write_text(json.dumps(doc))
    (run / "preset.json").write_text(json.dumps({"preset": "bottle", "scale": "smoke", "wall_s": 1.0,
                                                 "groups": {"bottle-recovery": {}}}))
    md = report.write_report(run, tmp_path / "report").read_text()
    header, *rows = _table(md, "## Bottle: rim-wedge recovery")
    got = {r[0]: r[1] for r in rows}
    assert got == {cell.format("glass_bottle"): "2/3 [0.21-0.94]", cell.format("plastic_bottle"): "0/0 [-]"}
    header, *rows = _table(md, "### bottle-recovery")
    ci = {r[0]: r[header.index("success_rate_ci95")] for r in rows}
    assert ci == {cell.format("glass_bottle"): "0.208-0.939", cell.format("plastic_bottle"): "-"}
    header, *rows = _table(md, "## Outcomes per cell")
    assert [r[1:] for r in rows] == [["3", "2/3 (0.21-0.94)", "0/3 (0.00-0.56)", "1/3 (0.06-0.79)"],
                                     ["0", "0/0 (0.00-1.00)", "0/0 (0.00-1.00)", "0/0 (0.00-1.00)"]]  # nothing known


def test_interval_errors_reach_the_wilson_bounds():
    err = figures.interval_errors([(2, 2), (0, 2), (1, 2), (0, 0)])
    assert err.shape == (2, 4)
    lo, hi = wilson_interval(1, 2)
    assert err[:, 0] == pytest.approx([1 - wilson_interval(2, 2)[0], 0.0])  # the rate 1 to [0.34, 1]
    assert err[:, 1] == pytest.approx([0.0, wilson_interval(0, 2)[1]])
    assert err[:, 2] == pytest.approx([0.5 - lo, hi - 0.5]) and err[:, 3] == pytest.approx([0.0, 1.0])  # none of none
    assert figures.interval_errors([]).shape == (2, 0)
