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
from forgeplus_eval.sweep_request import SweepRequest


class _Calls:
    def __init__(self, failing: str = "") -> None:
        self.requests: list[SweepRequest] = []
        self.identities: list[tuple[Path, str | None]] = []
        self.failing = failing

    def sweep(self, request: SweepRequest) -> int:
        self.requests.append(request)
        request.out.mkdir(parents=True, exist_ok=True)
        (request.out / "sweep.json").write_text("{}")
        return 1 if request.out.name == self.failing else 0

    def identity(self, out: Path, base_url: str | None) -> dict[str, object]:
        self.identities.append((out, base_url))
        return {}


@pytest.fixture
def no_server(monkeypatch: pytest.MonkeyPatch) -> None:
    @contextlib.contextmanager
    def fake(needed: bool) -> Iterator[str | None]:
        yield "http://127.0.0.1:9/v1" if needed else None

    monkeypatch.setattr(presets, "_local_model", fake)


def test_every_group_runs_its_cells_with_the_shared_options(tmp_path: Path, no_server: None):
    calls = _Calls()
    assert presets.run_preset("all", "standard", tmp_path, {"workers": 2, "seed": 7200}, False,
                              calls.sweep, calls.identity) == 0
    by_group = {r.out.name: r for r in calls.requests}
    assert list(by_group) == [g.name for g in presets.PRESETS["all"] if g.kind == "sweep"]
    for g in presets.PRESETS["all"]:
        if g.kind != "sweep":
            continue
        request = by_group[g.name]
        assert request.out == tmp_path / g.name
        assert request.episodes == g.count("standard") and request.workers == 2 and request.seed == 7200
        assert list(request.budget) == g.options["budget"]  # the budget setter unless the group measures baselines
        if g.local_model:
            assert request.backend == "openai" and request.base_url == "http://127.0.0.1:9/v1"
            assert request.decision_timeout_s > 10.0  # the local model takes longer than 10 s
        else:
            assert request.backend == "reasoned" and request.base_url is None
    recovery = by_group["recovery-franka"]
    assert recovery.recovery == ("supervisor", "vision_proxy", "rules", "press_harder", "none")
    assert recovery.step_cap_s == 50.0 and recovery.disturbance == ("slip_tilt",)
    assert "--step-cap-s 50" in recovery.shell() and "--episodes 25" in recovery.shell()  # the command it stands for
    assert by_group["budget"].budget == ("supervisor", "oracle", "fixed", "no_ceiling")
    assert calls.identities == [(tmp_path / "identity", "http://127.0.0.1:9/v1")]
    state = json.loads((tmp_path / "preset.json").read_text())
    assert state["preset"] == "all" and state["scale"] == "standard"
    assert all(entry["rc"] == 0 and len(entry["runs"]) == 1 for entry in state["groups"].values())
    assert state["groups"]["recovery-franka"]["cells"] == 5 and state["groups"]["recovery-franka"]["notes"]


def test_a_failed_group_is_reported_and_the_rest_run(tmp_path: Path, no_server: None):
    calls = _Calls(failing="clean-gear-table")
    assert presets.run_preset("clean", "smoke", tmp_path, {}, False, calls.sweep, calls.identity) == 1
    assert len(calls.requests) == 3  # the bottle gates still ran
    groups = json.loads((tmp_path / "preset.json").read_text())["groups"]
    assert [g["rc"] for g in groups.values()] == [0, 1, 0]


def test_resume_continues_the_groups_that_have_results(tmp_path: Path, no_server: None):
    calls = _Calls()
    (tmp_path / "clean-gear-pinned").mkdir()
    (tmp_path / "clean-gear-pinned" / "sweep.json").write_text("{}")
    assert presets.run_preset("clean", "smoke", tmp_path, {}, True, calls.sweep, calls.identity) == 0
    assert [r.resume for r in calls.requests] == [True, False, False]
    with pytest.raises(EvalError, match="another preset"):  # preset.json holds clean at smoke now
        presets.run_preset("budget", "smoke", tmp_path, {}, True, calls.sweep, calls.identity)
    assert len(json.loads((tmp_path / "preset.json").read_text())["groups"]["clean-gear-pinned"]["runs"]) == 1


def test_unknown_presets_and_scales_name_the_valid_ones(tmp_path: Path):
    calls = _Calls()
    with pytest.raises(EvalError, match="unknown preset 'gates'; valid: clean, budget, recovery"):
        presets.run_preset("gates", "standard", tmp_path, {}, False, calls.sweep, calls.identity)
    with pytest.raises(EvalError, match="unknown scale 'huge'; valid: smoke, standard, full"):
        presets.run_preset("clean", "huge", tmp_path, {}, False, calls.sweep, calls.identity)


def test_the_full_scale_is_the_papers_counts():
    counts = {g.name: g.count("full") for g in presets.PRESETS["all"] if g.kind == "sweep"}
    assert counts["clean-gear-pinned"] == 256 and counts["budget"] == 200 and counts["recovery-franka"] == 25
    assert "clean-gear-pinned (2/24/256)" in presets.describe()
