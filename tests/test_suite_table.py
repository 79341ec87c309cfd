"""The recovery suite's table: a row per fault family, a column per selector, intervals and pairs."""
from __future__ import annotations

import json
from pathlib import Path

from forgeplus_eval import suite_table


def _record(recovery: str, family: str, seed: int, seated: bool, broken: bool = False,
            gripper: str = "franka_hand") -> dict[str, object]:
    cell = f"supervisor-{recovery}-{gripper}-abs_gear-{family}"
    return {"cell": cell, "seed": seed, "f_max_n": 10.0,
            "control": {"completed": seated, "seated": seated, "timed_out": not seated, "attempts": 1, "decisions": [],
                        "fault": {"family": family, "tilt_deg": 6.0}},
            "verdict": {"broken": broken, "f_break_n": 20.0 + seed % 7, "peak_contact_n": 5.0,
                        # a baseline is served by the supervisor node: the evaluator's record says "supervisor"
                        "config": {"disturbance": family, "gripper": gripper, "object_class": "abs_gear",
                                   "recovery": "supervisor"}}}


def _sweep(folder: Path, records: list[dict[str, object]]) -> None:
    folder.mkdir(parents=True)
    (folder / "sweep.json").write_text(json.dumps({"config": {"backend": "reasoned", "model": None}}))
    (folder / "journal.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))


def test_each_selector_of_each_family_with_its_interval_and_its_pairs_with_the_supervisor(tmp_path: Path) -> None:
    seeds = range(100, 110)
    # the supervisor seats all ten tilted parts, none seats two of them (on seeds 100, 101)
    records = [_record("supervisor", "tilt", s, True) for s in seeds]
    records += [_record("none", "tilt", s, s < 102) for s in seeds]
    records += [_record("press_harder", "stall", s, False, broken=s < 103) for s in seeds]
    _sweep(tmp_path / "suite-gear", records)
    rows = suite_table.write_suite(tmp_path)
    by = {(r["family"], r["selector"]): r for r in rows if r["gripper"] != "all"}
    sup, none = by[("tilt", "supervisor:reasoned")], by[("tilt", "none")]
    assert (sup["success"], sup["episodes"], sup["success_rate_ci95_lo"]) == (10, 10, 0.722)
    assert (none["success"], none["timeouts"]) == (2, 8)
    assert none["vs_reference"] == "0:8 of 10" and none["p_value"] == 0.0078  # 2 * 0.5^8, exact
    assert none["breaks_vs_reference"] == "0:0 of 10" and none["breaks_p_value"] == 1.0
    harder = by[("stall", "press_harder")]
    assert (harder["breaks"], harder["vs_reference"]) == (3, None)  # no supervisor ran the stall: no pairs
    md = (tmp_path / "suite.md").read_text()
    assert "| tilt | franka_hand | abs_gear | 30 | 10/10 (0.72-1.00) | 2/10 (0.06-0.51) [0:8 of 10, p=0.0078 *] | - |" in md
    assert (tmp_path / "suite.csv").exists() and json.loads((tmp_path / "suite.json").read_text())["rows"]


def test_a_familys_pooled_row_sums_the_discordant_pairs_of_its_cells(tmp_path: Path) -> None:
    """Three discordant pairs of four on each gripper are not significant alone (p = 0.25) but
    six of eight are, pooled (p = 2 x 0.5^6); each pair is still one seed of one gripper."""
    records = []
    for gripper in ("franka_hand", "robotiq_2f140"):
        records += [_record("supervisor", "tilt", s, True, gripper=gripper) for s in range(4)]
        records += [_record("none", "tilt", s, s == 0, gripper=gripper) for s in range(4)]
    _sweep(tmp_path / "suite-gear", records)
    rows = suite_table.write_suite(tmp_path)
    cell = next(r for r in rows if r["selector"] == "none" and r["gripper"] == "robotiq_2f140")
    pooled = next(r for r in rows if r["selector"] == "none" and r["gripper"] == "all")
    assert (cell["vs_reference"], cell["p_value"]) == ("0:3 of 4", 0.25)
    assert (pooled["episodes"], pooled["success"], pooled["vs_reference"], pooled["p_value"]) == (8, 2, "0:6 of 8", 0.0312)
    md = (tmp_path / "suite.md").read_text()
    assert "| tilt | all | all | 30 | 8/8 (0.68-1.00) | 2/8 (0.07-0.59) [0:6 of 8, p=0.0312 *] |" in md


def test_a_folder_without_a_sweep_is_refused(tmp_path: Path, capsys: object) -> None:
    assert suite_table.main([str(tmp_path)]) == 2
