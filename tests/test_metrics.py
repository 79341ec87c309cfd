"""The seven metrics: a small sweep with a break and a recovery in it, its own table, and
the table ``replay`` recomputes from its bags alone, which must be the same, cell by cell."""
from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from forgeplus_eval.intervals import wilson_interval
from forgeplus_eval.metrics import (METRIC_COLUMNS, RATES, TRANSFER_COLUMNS, UNUSED, EpisodeFacts, cell_metrics,
                                    completed, transfer_rows, uses_backend, with_intervals, with_run,
                                    write_metric_tables)

pytestmark = pytest.mark.xdist_group("ros_graph")


def _facts(**kw: object) -> EpisodeFacts:
    base: dict[str, object] = dict(cell="c", seed=0, seated=True, timed_out=False, broken=False, f_max_n=10.0,
                                   f_break_n=38.0, peak_contact_n=12.0, saturated_ticks=0, attempts=0, actions=(),
                                   bad_release=False, release_contact_n=0.5)
    return EpisodeFacts(**{**base, **kw})  # type: ignore[arg-type]


def test_cell_metrics_by_hand():
    facts = [_facts(seed=0, peak_contact_n=12.0),  # seated, 2 N over its 10 N budget
             _facts(seed=1, seated=False, broken=True, peak_contact_n=40.0, f_break_n=35.0, attempts=1,
                    actions=("regrasp",)),  # recovered? no: broke
             _facts(seed=2, seated=False, timed_out=True, peak_contact_n=9.0, saturated_ticks=4, attempts=2,
                    actions=("regrasp", "wiggle_search"), release_contact_n=None),  # held back by its ceiling
             _facts(seed=3, f_max_n=40.0, f_break_n=33.0, peak_contact_n=20.0, attempts=1, actions=("regrasp",))]
    row = cell_metrics("c", facts)
    assert (row["episodes"], row["success"], row["breaks"], row["timeouts"]) == (4, 2, 1, 1)
    assert cell_metrics("c", [_facts(broken=True)])["success"] == 0  # a seat that broke the part is no success
    assert row["success_rate"] == 0.5 and row["breakage_rate"] == 0.25
    assert row["over_budget"] == 1 and row["under_budget"] == 1  # 40 N > 33 N; the saturated timeout
    assert row["margin_min_n"] == -7.0 and row["margin_mean_n"] == round((28 + 25 + 28 - 7) / 4, 2)
    assert (row["with_recovery"], row["recovered"], row["recovery_efficacy"]) == (3, 1, round(1 / 3, 3))
    assert row["decisions"] == "regrasp:3 wiggle_search:1"
    assert row["peak_max_n"] == 40.0 and row["peak_per_success_n"] == 16.0  # (12 + 20) / 2
    assert row["overshoot_max_n"] == 30.0 and row["overshoot_episodes"] == 2  # 40 - 10, and 12 - 10
    assert row["overshoot_mean_n"] == 8.0  # (2 + 30 + 0 + 0) / 4
    assert row["release_mean_n"] == 0.5
    # each rate's 95 % Wilson interval of its own count and denominator: 2 of 4, 1 of 4, 1 of 3
    assert (row["success_rate_ci95_lo"], row["success_rate_ci95_hi"]) == (0.15, 0.85)
    assert (row["breakage_rate_ci95_lo"], row["breakage_rate_ci95_hi"]) == tuple(round(x, 3) for x in wilson_interval(1, 4))
    assert (row["recovery_efficacy_ci95_lo"], row["recovery_efficacy_ci95_hi"]) == (0.061, 0.792)
    assert list(row) == list(METRIC_COLUMNS)


def test_intervals_of_a_cell_without_recoveries_and_of_an_older_row():
    row = cell_metrics("c", [_facts(seed=i) for i in range(5)])
    assert (row["success_rate_ci95_lo"], row["success_rate_ci95_hi"]) == (round(5 / (5 + 1.96**2), 3), 1.0)
    assert (row["breakage_rate_ci95_lo"], row["breakage_rate_ci95_hi"]) == (0.0, round(1.96**2 / (5 + 1.96**2), 3))
    # no episode ran a recovery: no efficacy, and no interval of it (not the (0, 1) of no trials)
    assert row["recovery_efficacy"] is None and row["recovery_efficacy_ci95_lo"] is row["recovery_efficacy_ci95_hi"] is None
    assert cell_metrics("c", [])["success_rate_ci95_lo"] is None
    # a row written before the rows carried intervals gets them from its counts, the same as a new one
    older = {k: v for k, v in row.items() if "_ci95_" not in k}
    assert with_intervals(older) == row and with_intervals(row) == row
    assert {f"{r}_ci95_lo" for r in RATES} <= set(METRIC_COLUMNS) and all(r.endswith(("_rate", "_efficacy")) for r in RATES)


def test_the_tables_keep_intervals_as_numbers_in_csv_and_one_column_in_md(tmp_path: Path):
    rows = [cell_metrics(f"supervisor-none-{g}-abs_gear-none", [_facts(seed=i, seated=i < k) for i in range(4)])
            for g, k in (("franka_hand", 4), ("robotiq_2f140", 1))]
    write_metric_tables(tmp_path, "sweep", rows, "Policy: test.")
    with open(tmp_path / "sweep.csv", newline="") as f:
        read = list(csv.DictReader(f))
    assert list(read[0]) == list(METRIC_COLUMNS)
    assert [(float(r["success_rate_ci95_lo"]), float(r["success_rate_ci95_hi"])) for r in read] == [
        (rows[0]["success_rate_ci95_lo"], 1.0), (rows[1]["success_rate_ci95_lo"], rows[1]["success_rate_ci95_hi"])]
    assert read[0]["recovery_efficacy_ci95_lo"] == ""  # none: an empty field, as every other none
    md = (tmp_path / "sweep.md").read_text().splitlines()
    header = [c.strip() for c in md[2].strip("|").split("|")]
    assert header[:5] == ["cell", "episodes", "success", "success_rate", "success_rate_ci95"]
    assert "breakage_rate_ci95" in header and not any(c.endswith(("_lo", "_hi")) for c in header)
    first = dict(zip(header, (c.strip() for c in md[4].strip("|").split("|")), strict=True))
    assert (first["success_rate_ci95"], first["breakage_rate_ci95"], first["recovery_efficacy_ci95"]) == (
        "0.510-1.000", "0.000-0.490", "-")  # Wilson 4 of 4 and 0 of 4, as the csv holds them
    # the transfer table: the per-gripper rates with theirs
    transfer = (tmp_path / "transfer.md").read_text()
    assert "franka_hand_success_rate_ci95" in transfer and "| 1.0 | 0.510-1.000 |" in transfer
    with open(tmp_path / "transfer.csv", newline="") as f:
        (t,) = list(csv.DictReader(f))
    assert float(t["robotiq_2f140_success_rate_ci95_hi"]) == round(wilson_interval(1, 4)[1], 3)


def _cis(rate: str, bounds: tuple[float, float]) -> dict[str, float]:
    return {f"{rate}_ci95_lo": bounds[0], f"{rate}_ci95_hi": bounds[1]}


def test_transfer_pairs_the_grippers():
    rows = [cell_metrics(f"supervisor-none-{g}-abs_gear-none", [_facts(seated=s)])
            for g, s in (("franka_hand", True), ("robotiq_2f140", False))]
    rows.append(cell_metrics("supervisor-none-franka_hand-steel_gear-none", [_facts()]))  # one gripper only
    one, none = (0.207, 1.0), (0.0, 0.793)  # Wilson 95 % of 1 of 1 and 0 of 1
    assert transfer_rows(rows) == [{"cell": "supervisor-none-abs_gear-none", "flow": None, "backend": None,
                                    "model": None, "franka_hand_episodes": 1, "robotiq_2f140_episodes": 1,
                                    "franka_hand_success_rate": 1.0, **_cis("franka_hand_success_rate", one),
                                    "robotiq_2f140_success_rate": 0.0, **_cis("robotiq_2f140_success_rate", none),
                                    "franka_hand_breakage_rate": 0.0, **_cis("franka_hand_breakage_rate", none),
                                    "robotiq_2f140_breakage_rate": 0.0, **_cis("robotiq_2f140_breakage_rate", none),
                                    "success_ratio_2f140_to_franka": 0.0}]
    assert list(transfer_rows(rows)[0]) == list(TRANSFER_COLUMNS)


def _sweep_rows(cells: dict[str, list[bool]], config: dict[str, object]) -> list[dict[str, object]]:
    """A sweep's rows (a cell per name, an episode per success flag), labelled with its config."""
    return with_run([cell_metrics(c, [_facts(seed=i, seated=ok) for i, ok in enumerate(oks)])
                     for c, oks in cells.items()], config)


def test_transfer_keeps_two_backends_of_one_cell_apart():
    """The same cell on two backends (a preset's reasoned group and its local-model group, each a sweep
    per gripper) gives a transfer row per backend, never one backend's gripper paired with the other's."""
    slip = "supervisor-supervisor-{}-abs_gear-slip_tilt"
    reasoned, local = {"backend": "reasoned", "model": None}, {"backend": "openai", "model": "smollm2-135m-local"}
    rows = [*_sweep_rows({slip.format("franka_hand"): [True, True]}, reasoned),
            *_sweep_rows({slip.format("robotiq_2f140"): [True, True]}, reasoned),
            *_sweep_rows({slip.format("franka_hand"): [False]}, local),  # after the reasoned ones, as in a preset
            *_sweep_rows({slip.format("robotiq_2f140"): [False]}, local)]
    got = {(r["backend"], r["model"]): r for r in transfer_rows(rows)}
    assert set(got) == {("reasoned", None), ("openai", "smollm2-135m-local")}
    assert all(r["cell"] == "supervisor-supervisor-abs_gear-slip_tilt" and r["flow"] == "pinned" for r in got.values())
    r, o = got["reasoned", None], got["openai", "smollm2-135m-local"]
    assert (r["franka_hand_success_rate"], r["robotiq_2f140_success_rate"], r["franka_hand_episodes"]) == (1.0, 1.0, 2)
    assert (o["franka_hand_success_rate"], o["robotiq_2f140_success_rate"], o["franka_hand_episodes"]) == (0.0, 0.0, 1)
    # one gripper on each backend: nothing to pair
    assert transfer_rows([rows[0], rows[3]]) == []
    # another flow is another cell too (the pinned and the table-pick gates share their cell names)
    table = {"backend": "reasoned", "flow": "table_pick"}
    assert len(transfer_rows([*rows[:2], *_sweep_rows({slip.format("robotiq_2f140"): [False]}, table)])) == 1


def test_transfer_of_a_cell_that_asks_no_supervisor():
    """A baseline cell (fixed budget, a menu action) runs the same whatever backend its sweep names: its
    backend is ``unused``, so its grippers pair across sweeps of two backends, and both runs pool."""
    cell = "fixed-regrasp-{}-abs_gear-slip_tilt"
    assert not uses_backend(cell.format("franka_hand")) and uses_backend("fixed-supervisor-franka_hand-abs_gear-none")
    rows = [*_sweep_rows({cell.format("franka_hand"): [True, False]}, {"backend": "reasoned"}),
            *_sweep_rows({cell.format("robotiq_2f140"): [True]}, {"backend": "openai", "model": "m"}),
            *_sweep_rows({cell.format("franka_hand"): [True, True]}, {"backend": "openai", "model": "m"})]
    (row,) = transfer_rows(rows)
    assert (row["backend"], row["model"]) == (UNUSED, UNUSED)
    assert (row["franka_hand_episodes"], row["franka_hand_success_rate"]) == (4, 0.75)  # 3 of the 4 pooled
    assert row["success_ratio_2f140_to_franka"] == round(1.0 / 0.75, 3)


def test_replay_recomputes_the_sweeps_table_from_the_bags(tmp_path: Path):
    pytest.importorskip("rclpy")
    from forgeplus_eval import replay, sweep

    out = tmp_path / "sweep"
    # the fixed 60 N ceiling breaks the ABS gear; the tilted slip is recovered by the supervisor
    for budget, recovery, disturbance in (("fixed", "none", "none"), ("supervisor", "supervisor", "slip_tilt")):
        assert sweep.main(["--budget", budget, "--recovery", recovery, "--disturbance", disturbance, "--episodes", "1",
                           "--seed", "1", "--step-cap-s", "25", "--workers", "1", "--out", str(out / budget)]) == 0
    rows = [c for budget in ("fixed", "supervisor") for c in json.loads((out / budget / "sweep.json").read_text())["cells"]]
    assert sum(r["breaks"] for r in rows) >= 1 and sum(r["recovered"] for r in rows) >= 1
    for budget in ("fixed", "supervisor"):  # bags alone: nothing else of the sweep is left
        shutil.rmtree(out / budget / "shards")
        for p in [*(out / budget).glob("*.*"), *(out / budget).glob("*/episodes.jsonl")]:
            p.unlink()
    left = [p for p in out.rglob("*") if p.is_file()]
    assert left and all((p.parent / "metadata.yaml").is_file() for p in left)  # only bags are left
    assert replay.main([str(out), "--out", str(tmp_path / "replayed")]) == 0
    replayed = json.loads((tmp_path / "replayed" / "metrics.json").read_text())["cells"]
    assert replayed == sorted(rows, key=lambda r: r["cell"])


def test_counterfactual_and_report_of_a_recovery(tmp_path: Path):
    """One recovered slip as a preset's recovery group: the counterfactual asks every selector at
    every recorded failure, and the report sets the run beside the paper, with its figures."""
    pytest.importorskip("rclpy")
    from forgeplus_eval import figures, replay, report, sweep

    run = tmp_path / "run"
    out = run / "recovery-franka"
    assert sweep.main(["--recovery", "supervisor", "--disturbance", "slip_tilt", "--episodes", "1", "--seed", "1",
                       "--step-cap-s", "25", "--workers", "1", "--out", str(out)]) == 0
    (run / "preset.json").write_text(json.dumps({"preset": "recovery", "scale": "smoke", "wall_s": 1.0,
                                                 "groups": {"recovery-franka": {}}}))
    record = json.loads((out / "journal.jsonl").read_text().splitlines()[0])
    decisions = record["control"]["decisions"]
    assert completed(record["control"]) and "regrasp" in [d["action"] for d in decisions]
    assert replay.main([str(out), "--out", str(run / "counterfactual"), "--counterfactual", "reasoned", "rules"]) == 0
    rows = json.loads((run / "counterfactual" / "counterfactual.json").read_text())["failures"]
    assert [(r["attempt"], r["failure"], r["chosen"]) for r in rows] == [
        (d["attempt"], d["failure"], d["action"]) for d in decisions]
    assert all(r["rules"] == "wiggle_search" for r in rows if r["failure"] == "hover")  # the rules' hover answer
    # the supervisor ran reasoned: asked again with its recorded first request, it answers the same
    assert rows[0]["reasoned"] == rows[0]["chosen"]
    assert all(r["replayed_signature"].startswith(r["failure"].upper()) for r in rows)

    assert report.main([str(run), "--out", str(tmp_path / "report")]) == 0
    md = (tmp_path / "report" / "report.md").read_text()
    assert "## Recovery sweep: franka_hand (step cap 25 s)" in md
    # ours beside the paper's, with the Wilson 95 % intervals of 1 of 1 and 0 of 1
    assert "| supervisor | 100% (1/1) [0.21-1.00] | 0 [0.00-0.79] | 0 |" in md and "16/25, 3 br, 6 to" in md
    assert "## Counterfactual replay of the recovery failures" in md and "a regrasp recovery (slip, Franka hand)" in md
    for fig in ("fig_recovery.png", "fig_traces.png"):
        assert (tmp_path / "report" / fig).stat().st_size > 10_000 and f"]({fig})" in md
    html = (tmp_path / "report" / "report.html").read_text()
    assert html.count('src="data:image/png;base64,') == len(list((tmp_path / "report").glob("*.png")))  # self-contained
    assert "<table>" in html

    # the recovered episode's force trace, as the figure draws it: its bag's contact and ceiling, the
    # evaluator's F_break, a shaded recovery per decision
    trace = figures.read_force_trace(out / record["bag"], record, "a recovery")
    assert float(trace.contact_n.max()) == record["verdict"]["peak_contact_n"]
    assert float(trace.f_max_n.max()) == pytest.approx(record["f_max_n"]) and trace.f_break_n == record["verdict"]["f_break_n"]
    assert [a for _, a in trace.decisions] == [d["action"] for d in decisions] and len(trace.recoveries) == len(decisions)
    assert trace.handoff_s is not None and 0 < trace.handoff_s < trace.recoveries[0][0] < trace.time_s[-1]

    # the same sweep, not a preset (a folder no group is named after): its figures are drawn all the same
    plain = tmp_path / "plain"
    shutil.copytree(out, plain)
    assert report.main([str(plain), "--out", str(tmp_path / "plain_report")]) == 0
    md = (tmp_path / "plain_report" / "report.md").read_text()
    pngs = sorted(p.name for p in (tmp_path / "plain_report").glob("*.png"))
    assert pngs == ["fig_outcomes.png", "fig_peaks.png", "fig_traces.png"]
    for fig in pngs:
        assert (tmp_path / "plain_report" / fig).stat().st_size > 10_000 and f"]({fig})" in md
    assert "| 1 | 1/1 (0.21-1.00) | 0/1 (0.00-0.79) | 0/1 (0.00-0.79) |" in md  # outcomes, Wilson 95 %
    assert "- a recovery in supervisor-supervisor-franka_hand-abs_gear-slip_tilt:" in md  # the episode traced
