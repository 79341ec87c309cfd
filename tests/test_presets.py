"""``sweep --preset``: each group a sweep of its own cells into ``--out/<group>/``, the local
model's groups pointed at its server, ``preset.json`` kept as the groups finish, ``--resume``
passed to the groups that have results, a failed group reported while the rest run."""
from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from forgeplus_eval import presets
from forgeplus_eval.errors import EvalError


class _Calls:
    def __init__(self, failing: str = "") -> None:
        self.argv: list[list[str]] = []
        self.failing = failing

    def sweep(self, argv: list[str]) -> int:
        self.argv.append(argv)
        out = Path(argv[argv.index("--out") + 1])
        out.mkdir(parents=True, exist_ok=True)
        (out / "sweep.json").write_text("{}")
        return 1 if out.name == self.failing else 0

    def identity(self, out: Path, base_url: str | None) -> dict[str, object]:
        self.argv.append(["identity", str(out), str(base_url)])
        return {}


@pytest.fixture
def no_server(monkeypatch: pytest.MonkeyPatch) -> None:
    @contextlib.contextmanager
    def fake(needed: bool) -> Iterator[str | None]:
        yield "http://127.0.0.1:9/v1" if needed else None

    monkeypatch.setattr(presets, "_local_model", fake)


def _opt(argv: list[str], flag: str) -> list[str]:
    i = argv.index(flag)
    out = []
    for a in argv[i + 1:]:
        if a.startswith("--"):
            break
        out.append(a)
    return out


def test_every_group_runs_its_cells_with_the_shared_options(tmp_path: Path, no_server: None):
    calls = _Calls()
    assert presets.run_preset("all", "standard", tmp_path, ["--workers", "2", "--seed", "7200"], False,
                              calls.sweep, calls.identity) == 0
    by_group = {Path(a[a.index("--out") + 1]).name: a for a in calls.argv if a[0] != "identity"}
    assert list(by_group) == [g.name for g in presets.PRESETS["all"] if g.kind == "sweep"]
    for g in presets.PRESETS["all"]:
        if g.kind != "sweep":
            continue
        argv = by_group[g.name]
        assert _opt(argv, "--episodes") == [str(g.count("standard"))] and _opt(argv, "--workers") == ["2"]
        assert _opt(argv, "--budget") == g.options["budget"]  # the budget setter unless the group measures baselines
        if g.local_model:
            assert _opt(argv, "--backend") == ["openai"] and _opt(argv, "--base-url") == ["http://127.0.0.1:9/v1"]
            assert float(_opt(argv, "--decision-timeout-s")[0]) > 10.0  # the local model takes longer than 10 s
        else:
            assert "--backend" not in argv
    recovery = by_group["recovery-franka"]
    assert _opt(recovery, "--recovery") == ["supervisor", "vision_proxy", "rules", "press_harder", "none"]
    assert _opt(recovery, "--step-cap-s") == ["50"] and _opt(recovery, "--disturbance") == ["slip_tilt"]
    assert _opt(by_group["budget"], "--budget") == ["supervisor", "oracle", "fixed", "no_ceiling"]
    assert calls.argv[-1] == ["identity", str(tmp_path / "identity"), "http://127.0.0.1:9/v1"]
    state = json.loads((tmp_path / "preset.json").read_text())
    assert state["preset"] == "all" and state["scale"] == "standard"
    assert all(entry["rc"] == 0 and len(entry["runs"]) == 1 for entry in state["groups"].values())
    assert state["groups"]["recovery-franka"]["cells"] == 5 and state["groups"]["recovery-franka"]["notes"]


def test_a_failed_group_is_reported_and_the_rest_run(tmp_path: Path, no_server: None):
    calls = _Calls(failing="clean-gear-table")
    assert presets.run_preset("clean", "smoke", tmp_path, [], False, calls.sweep, calls.identity) == 1
    assert len(calls.argv) == 3  # the bottle gates still ran
    groups = json.loads((tmp_path / "preset.json").read_text())["groups"]
    assert [g["rc"] for g in groups.values()] == [0, 1, 0]


def test_resume_continues_the_groups_that_have_results(tmp_path: Path, no_server: None):
    calls = _Calls()
    (tmp_path / "clean-gear-pinned").mkdir()
    (tmp_path / "clean-gear-pinned" / "sweep.json").write_text("{}")
    assert presets.run_preset("clean", "smoke", tmp_path, [], True, calls.sweep, calls.identity) == 0
    assert ["--resume" in a for a in calls.argv] == [True, False, False]
    with pytest.raises(EvalError, match="another preset"):  # preset.json holds clean at smoke now
        presets.run_preset("budget", "smoke", tmp_path, [], True, calls.sweep, calls.identity)
    assert len(json.loads((tmp_path / "preset.json").read_text())["groups"]["clean-gear-pinned"]["runs"]) == 1


def test_unknown_presets_and_scales_name_the_valid_ones(tmp_path: Path):
    calls = _Calls()
    with pytest.raises(EvalError, match="unknown preset 'gates'; valid: clean, budget, recovery"):
        presets.run_preset("gates", "standard", tmp_path, [], False, calls.sweep, calls.identity)
    with pytest.raises(EvalError, match="unknown scale 'huge'; valid: smoke, standard, full"):
        presets.run_preset("clean", "huge", tmp_path, [], False, calls.sweep, calls.identity)


def test_the_full_scale_is_the_papers_counts():
    counts = {g.name: g.count("full") for g in presets.PRESETS["all"] if g.kind == "sweep"}
    assert counts["clean-gear-pinned"] == 256 and counts["budget"] == 200 and counts["recovery-franka"] == 25
    assert "clean-gear-pinned (2/24/256)" in presets.describe()
