"""report on results folders written here by hand (a preset's sweep.json files, no episodes):
the transfer table pairs only the same cell (its backend and model included), and every cell's
outcomes carry their Wilson intervals. The report of a real sweep, its figures drawn from the
bags, is in ``tests/test_metrics.py`` (it reuses that file's sweep)."""
from __future__ import annotations

import json
from pathlib import Path

from forgeplus_eval import report
from forgeplus_eval.metrics import EpisodeFacts, cell_metrics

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
