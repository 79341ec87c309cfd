"""``sweep``: bad cells refused naming the valid choices; a small sweep on the graph
writes its table, its files and the bags of each cell, says which policy ran, and takes
its budget from the budget setter, once per class."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from forgeplus_eval import sweep  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")


@pytest.mark.parametrize(("args", "message"), [
    (["--budget", "generous"], "unknown budget 'generous'; valid: supervisor, class_table, oracle"),
    (["--recovery", "pray"], "unknown recovery 'pray'; valid: supervisor, none"),
    (["--gripper", "suction"], "suction"),
    (["--policy", "missing.pt"], "no policy checkpoint at missing.pt; valid policies: learned"),
    (["--preset", "all", "--gripper", "franka_hand"], "--preset all sets the cells itself; drop --gripper"),
])
def test_bad_cells_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str):
    assert sweep.main([*args, "--out", str(tmp_path / "out")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing started


def test_a_small_sweep_writes_its_table_and_bags(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "sweep"
    code = sweep.main(["--disturbance", "none", "slip_tilt", "--recovery", "none", "--episodes", "1", "--seed", "3",
                       "--step-cap-s", "6", "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr()
    assert "supervisor-none-franka_hand-abs_gear-none" in printed.out
    assert "[supervisor-none-franka_hand-abs_gear-none 1/1] seed 3: success" in printed.err  # progress, per cell
    result = json.loads((out / "sweep.json").read_text())
    assert [c["cell"] for c in result["cells"]] == ["supervisor-none-franka_hand-abs_gear-none",
                                                    "supervisor-none-franka_hand-abs_gear-slip_tilt"]
    assert result["config"]["policy_note"].startswith("franka_hand: registered learned policy")  # the default
    # the budget: the budget setter's, from the identity, asked once for the class
    budget = result["budgets"]["abs_gear"]
    assert budget["backend"] == "reasoned" and budget["valid"] is True and budget["f_max_n"] > 0
    assert [e["f_max_n"] for e in result["episodes"]] == [budget["f_max_n"]] * 2
    clean, slip = result["cells"]
    assert clean["success"] == 1 and clean["breaks"] == 0 and slip["success"] == 0  # a 7.5-9.5 deg tilt cannot thread
    with open(out / "sweep.csv") as f:
        assert [row["cell"] for row in csv.DictReader(f)] == [clean["cell"], slip["cell"]]
    assert (out / "sweep.md").read_text().startswith("Policy: franka_hand: registered learned policy")
    for cell in result["cells"]:
        index = [json.loads(x) for x in (out / cell["cell"] / "episodes.jsonl").read_text().splitlines()]
        assert [i["seed"] for i in index] == [3] and (out / cell["cell"] / index[0]["bag"] / "metadata.yaml").exists()
