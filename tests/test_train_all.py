"""One command retrains every registered cell with its recipe; the teacher's parameters are options."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from forgeplus_train import train_all
from forgeplus_control.checkpoints import registered
from forgeplus_control.expert import ExpertParams
from forgeplus_train.train_bc import expert_params


def test_every_registered_cell_has_a_recipe():
    assert set(registered()) <= set(train_all.RECIPES) == set(train_all.CELLS)


def test_expert_params_take_names_and_values_and_name_the_valid_ones():
    p = expert_params(["wedge_lateral_m=inf", "stall_ticks=40", "align_tol_fraction=0.25"])
    assert math.isinf(p.wedge_lateral_m) and p.stall_ticks == 40 and p.align_tol_fraction == 0.25
    assert expert_params([]) == ExpertParams()
    with pytest.raises(ValueError, match="NAME one of align_gain, .*wedge_lateral_m.*; got 'wedge=1'"):
        expert_params(["wedge=1"])
    with pytest.raises(ValueError, match="stall_ticks takes a int, got 'many'"):
        expert_params(["stall_ticks=many"])


def test_train_all_trains_every_cell_in_parallel_with_its_recipe(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    # the smallest run: one expert episode per cell, no DAgger round, no validation
    # (the bc and soup stages; a head needs a trunk that seats: tests/test_release_head.py)
    code = train_all.main(["--out", str(tmp_path), "--episodes", "1", "--dagger-rounds", "0", "--status-s", "1",
                           "--stages", "bc", "soup", "--soup-alphas", "0", "1", "--soup-episodes", "1", "--",
                           "--epochs", "1", "--validate", "0", "--flows", "pinned",
                           "--expert-param", "stall_ticks=31"])
    out = capsys.readouterr().out
    assert code == 0, out
    n = len(train_all.CELLS)
    assert f"trained {n}/{n} cells" in out and out.count("] done in ") == n
    for task, gripper in train_all.CELLS:
        meta = json.loads((tmp_path / f"{task}_{gripper}.json").read_text())
        # the soup of round 0 (the last trained) with the selected one, swept over both alphas
        assert [row["alpha"] for row in meta["soup"]["sweep"]] == [0.0, 1.0]
        assert (tmp_path / f"{task}_{gripper}.soup.log").is_file()
        assert (tmp_path / f"{task}_{gripper}.pt").is_file() and meta["plan"]["gripper"] == gripper
        assert meta["plan"]["episodes"] == 1 and len(meta["rounds"]) == 1  # the overrides won over the recipe
        assert meta["expert_params"]["stall_ticks"] == 31  # options after -- reach every cell
        recipe = train_all.RECIPES[(task, gripper)]
        assert meta["args"]["dagger_epochs"] == int(recipe[recipe.index("--dagger-epochs") + 1])  # the recipe's own
        assert meta["code"]  # the commit it was trained at
        # and the machine: its bits depend on the CPU's vector width (findings-skill section 16)
        for manifest in (meta, meta["soup"]):
            assert manifest["machine"]["cpu"] and manifest["machine"]["torch_cpu_capability"]
            assert manifest["code"] == meta["code"] and manifest["machine"]["torch"] == torch.__version__
