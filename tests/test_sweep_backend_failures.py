"""A sweep whose supervisor asks a model server on 127.0.0.1 that never answers: every decision
is answered by the supervisor's safe default before the control node's decision timeout, the
server sees one request per decision (none after the deadline its retry would have run into),
the failures are counted per cell with the failed budget, the sweep ends on a warning line, and
``--strict-backend`` makes it exit 1."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from chat_server import ChatServer, Scripted

pytestmark = pytest.mark.xdist_group("ros_graph")

DECISION_TIMEOUT_S = 2.0
LLM_TIMEOUT_S = 1.9  # x 2 attempts + 0.25 s backoff: 4.05 s, twice the decision timeout
LATE_S = 0.3  # what a loaded machine may add [s]


def test_a_sweep_against_a_server_that_never_answers(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    pytest.importorskip("rclpy")
    from forgeplus_eval import sweep
    from forgeplus_llm.recovery import REPLY_MARGIN_S

    out = tmp_path / "sweep"
    with ChatServer() as server:
        server.script[:] = [Scripted("{}", delay_s=600.0)]
        argv = ["--budget", "supervisor", "--recovery", "supervisor", "--disturbance", "slip_tilt", "--episodes", "1",
                "--seed", "1", "--backend", "openai", "--base-url", server.base_url, "--llm-timeout-s", str(LLM_TIMEOUT_S),
                "--decision-timeout-s", str(DECISION_TIMEOUT_S), "--step-cap-s", "10", "--workers", "1", "--out", str(out)]
        assert sweep.main([*argv, "--strict-backend"]) == 1
        requests = list(server.requests)
    err = capsys.readouterr().err
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["failed_shards"] == []  # the exit code is the backend's
    (record,) = [json.loads(line) for line in (out / "journal.jsonl").read_text().splitlines()]
    decisions = record["control"]["decisions"]
    assert decisions
    for d in decisions:  # the supervisor's safe default, in time: the control node did not give up on it
        assert d["source"] == "openai" and d["action"] == "retract_and_reapproach"
        assert d["slow_layer"]["latency_s"] <= DECISION_TIMEOUT_S - REPLY_MARGIN_S + LATE_S
        assert "(of 2, the deadline cut the rest)" in d["slow_layer"]["backend_failure"]
    asked = [json.loads(r["body"]["messages"][1]["content"])["attempt"] for r in requests
             if r["body"]["response_format"]["json_schema"]["name"] == "recovery"]
    assert asked == [d["attempt"] for d in decisions]  # one request per decision: no retry past its deadline
    budget = doc["budgets"]["abs_gear"]
    assert budget["backend_failure"] and budget["backend_failure_counted_in"] == [record["cell"]]
    (row,) = doc["cells"]
    assert row["backend_failures"] == len(decisions) + 1  # and the budget it ran on
    with open(out / "sweep.csv", newline="") as f:
        assert [r["backend_failures"] for r in csv.DictReader(f)] == [str(len(decisions) + 1)]  # the table's column
    warning = [line for line in err.splitlines() if "WARNING" in line]
    assert warning == [f"sweep: WARNING: {len(decisions) + 1} backend failure(s), each replaced by the slow layer's "
                       f"safe default or fallback budget: {record['cell']} {len(decisions) + 1} (backend_failures in "
                       "sweep.json)"]
    # the same results without --strict-backend: the warning, and exit 0
    assert sweep.main([*argv, "--resume"]) == 0
    assert "sweep: WARNING: " in capsys.readouterr().err
