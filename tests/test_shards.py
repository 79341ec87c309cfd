"""The sweep's shards, merged results and progress, without a graph: shards cover every seed
once; a finished shard's episodes are merged once each, into the serial layout, whatever
order shards finish in; --resume continues from the journal and refuses another sweep; a
retried shard's progress counts from its new run."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from forgeplus_eval.cells import Cell
from forgeplus_eval.errors import EvalError
from forgeplus_eval.progress import SweepProgress
from forgeplus_eval.shards import Shard, plan_shards
from forgeplus_eval.sweep_results import SweepResults

CELL_A = Cell("default", "none", "franka_hand", "abs_gear", "none")
CELL_B = Cell("default", "none", "franka_hand", "abs_gear", "slip_tilt")
CONFIG = {"seed": 100, "task": "gear", "policy": "learned", "workers": 2, "out": "x", "episodes": 3}


def test_shards_cover_each_seed_once_in_order():
    done = {CELL_A: {101}}
    shards = plan_shards([CELL_A, CELL_B], lambda c: [s for s in (100, 101, 102, 103, 104) if s not in done.get(c, ())],
                         shard_size=2)
    assert [(s.cell, s.seeds) for s in shards] == [(CELL_A, (100, 102)), (CELL_A, (103, 104)),
                                                   (CELL_B, (100, 101)), (CELL_B, (102, 103)), (CELL_B, (104,))]
    assert shards[0].shard_id == "default-none-franka_hand-abs_gear-none.seeds100-102"
    whole = plan_shards([CELL_A], lambda c: [100, 101, 102], shard_size=0)
    assert [s.seeds for s in whole] == [(100, 101, 102)]
    assert plan_shards([CELL_A], lambda c: [], shard_size=4) == []


def _shard_result(work: Path, cell: tuple[str, ...], seeds: list[int]) -> dict[str, Any]:
    """What run_shard returns, with a bag folder per episode under ``work``."""
    records = []
    for i, seed in enumerate(seeds):
        bag = work / "graph0" / f"ep_{i + 1:04d}_seed{seed}"
        bag.mkdir(parents=True)
        (bag / "metadata.yaml").write_text(f"seed {seed}\n")
        name = "-".join(cell)
        records.append({"cell": name, "seed": seed, "f_max_n": 10.0, "bag": f"graph0/{bag.name}",
                        "control": {"success": True, "attempts": 0, "decisions": []},
                        "verdict": {"seed": seed, "bag": bag.name, "episode": bag.name, "broken": False}})
    return {"records": records, "lost": [], "wall_s": 1.0}


def _results(out: Path, config: dict[str, Any] | None = None) -> SweepResults:
    return SweepResults(out, config or CONFIG, [CELL_A, CELL_B], lambda name, recs: {"cell": name, "n": len(recs)},
                        lambda out, rows: (out / "sweep.md").write_text(json.dumps(rows)))


def test_shards_merge_into_the_serial_layout_in_any_order(tmp_path: Path):
    out = tmp_path / "out"
    results = _results(out)
    assert results.open(resume=False) == 0
    # the second shard of cell A finishes first
    results.commit(_shard_result(tmp_path / "w2", CELL_A, [102]), tmp_path / "w2")
    results.commit(_shard_result(tmp_path / "w1", CELL_A, [100, 101]), tmp_path / "w1")
    results.commit(_shard_result(tmp_path / "w3", CELL_B, [100]), tmp_path / "w3")
    results.commit(_shard_result(tmp_path / "w1b", CELL_A, [101]), tmp_path / "w1b")  # a retry racing its first try
    results.write()
    body = json.loads((out / "sweep.json").read_text())
    assert [(e["cell"][-4:], e["seed"]) for e in body["episodes"]] == [("none", 100), ("none", 101), ("none", 102),
                                                                         ("tilt", 100)]
    assert body["cells"] == [{"cell": "-".join(CELL_A), "n": 3}, {"cell": "-".join(CELL_B), "n": 1}]
    cell_a = out / "-".join(CELL_A)
    assert sorted(p.name for p in cell_a.iterdir()) == ["ep_0001_seed100", "ep_0002_seed101", "ep_0003_seed102",
                                                         "episodes.jsonl"]
    index = [json.loads(x) for x in (cell_a / "episodes.jsonl").read_text().splitlines()]
    assert [(i["seed"], i["bag"]) for i in index] == [(100, "ep_0001_seed100"), (101, "ep_0002_seed101"),
                                                      (102, "ep_0003_seed102")]
    assert (cell_a / "ep_0003_seed102" / "metadata.yaml").read_text() == "seed 102\n"  # the bag itself moved
    assert len((out / "journal.jsonl").read_text().splitlines()) == 4


def test_resume_continues_from_the_journal_and_refuses_another_sweep(tmp_path: Path):
    out = tmp_path / "out"
    results = _results(out)
    results.open(resume=False)
    results.commit(_shard_result(tmp_path / "w1", CELL_A, [100, 101]), tmp_path / "w1")
    results.write()
    with open(out / "journal.jsonl", "a") as journal:
        journal.write('{"cell": "default-none-fr')  # a driver killed while writing its line
    # a bag moved into place by a driver killed before its journal line: rerun, replaced
    (out / "-".join(CELL_B) / "ep_0001_seed100").mkdir(parents=True)

    with pytest.raises(EvalError, match="holds a sweep already; --resume continues it, --overwrite replaces it"):
        _results(out).open(resume=False)
    with pytest.raises(EvalError, match="not both"):
        _results(out).open(resume=True, overwrite=True)
    with pytest.raises(EvalError, match="policy was 'learned', now 'expert'"):
        _results(out, {**CONFIG, "policy": "expert"}).open(resume=True)
    again = _results(out, {**CONFIG, "workers": 1, "episodes": 4})  # how it runs may change
    assert again.open(resume=True) == 2
    assert again.done_seeds(CELL_A) == {100, 101} and again.done_seeds(CELL_B) == set()
    again.commit(_shard_result(tmp_path / "w4", CELL_B, [100]), tmp_path / "w4")
    assert (out / "-".join(CELL_B) / "ep_0001_seed100" / "metadata.yaml").exists()
    with pytest.raises(EvalError, match="nothing to resume"):
        _results(tmp_path / "empty").open(resume=True)
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "keep.txt").write_text("not a sweep")
    assert _results(tmp_path / "elsewhere").open(resume=False, overwrite=True) == 0  # nothing of a sweep: kept
    assert (tmp_path / "elsewhere" / "keep.txt").exists()
    assert _results(out).open(resume=False, overwrite=True) == 0  # a sweep's folder: replaced
    assert not (out / "journal.jsonl").exists() and not (out / "-".join(CELL_A)).exists()


def test_progress_counts_per_cell_and_a_retried_shard_from_its_new_run():
    totals = {"a": 4, "b": 2}
    progress = SweepProgress(totals, {"a": 1}, live=False)
    ep = {"seed": 1, "success": True, "decisions": [], "verdict": {"broken": False, "peak_contact_n": 9.0}}
    progress.event({"shard": "a.s1", "cell": "a", "run": "r1", "episode": ep})
    progress.event({"shard": "a.s1", "cell": "a", "run": "r1", "episode": ep})
    assert progress.done("a") == 3 and progress.done() == 3
    progress.event({"shard": "a.s1", "cell": "a", "run": "r2", "episode": ep})  # the worker died; run again
    assert progress.done("a") == 2
    progress.event({"shard": "b.s0", "cell": "b", "run": "r3", "episode": ep})
    assert progress.done("b") == 1 and progress.done() == 3
    assert progress.rate_per_min() > 0 and progress.eta_s() is not None
    assert "3/6 episodes" in progress.status()


def test_a_shard_names_its_cell_and_seeds():
    shard = Shard(cell=CELL_A, seeds=(7, 8, 9))
    assert shard.name == "default-none-franka_hand-abs_gear-none" and shard.shard_id.endswith(".seeds7-9")


def test_an_episode_of_another_cell_or_seed_is_never_taken():
    """What the graph answered must be the cell's configuration and the seed asked for: a
    clean episode answered by a slip graph (issue 24's cross-talk) is an EpisodeMismatch."""
    pytest.importorskip("pydantic")
    from forgeplus_bringup.errors import EpisodeMismatch
    from forgeplus_eval.shards import SweepSpec, _check_cell

    spec = SweepSpec(task="gear", flow="pinned", policy="learned", backend="reasoned", step_cap_s=30.0, seed=7500)
    cell = Cell("supervisor", "supervisor", "franka_hand", "abs_gear", "none")
    started = {"task": "gear", "gripper": "franka_hand", "object_class": "abs_gear", "flow": "pinned",
               "disturbance": "none", "recovery": "supervisor"}
    control = {"seed": 7500, "policy": "learned"}
    _check_cell(spec, cell, 7500, control, {"seed": 7500, "config": started})  # the episode asked for
    with pytest.raises(EpisodeMismatch, match="disturbance 'slip_tilt' where 'none' was asked"):
        _check_cell(spec, cell, 7500, control, {"seed": 7500, "config": {**started, "disturbance": "slip_tilt"}})
    with pytest.raises(EpisodeMismatch, match="seed"):
        _check_cell(spec, cell, 7500, {**control, "seed": 3}, {"seed": 3, "config": started})
    with pytest.raises(EpisodeMismatch, match="policy 'expert'"):
        _check_cell(spec, cell, 7500, {**control, "policy": "expert"}, {"seed": 7500, "config": started})


def test_a_moved_bag_keeps_its_folder_and_file_names_in_step(tmp_path: Path):
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from forgeplus_eval.bag_files import move_bag

    store = get_typestore(Stores.ROS2_JAZZY)
    src = tmp_path / "graph0" / "ep_0003_seed3"
    src.parent.mkdir()
    with Writer(src, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/x", "std_msgs/msg/String", typestore=store)
        writer.write(conn, 1, store.serialize_cdr(store.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))
    dest = move_bag(src, tmp_path / "ep_0001_seed7500")
    assert sorted(f.name for f in dest.iterdir()) == ["ep_0001_seed7500.mcap", "metadata.yaml"]
    with Reader(dest) as reader:
        assert [c.topic for c in reader.connections] == ["/x"] and reader.message_count == 1
