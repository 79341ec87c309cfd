"""The registry of committed learned-skill checkpoints: integrity, outputs, the learned default."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from forgeplus_control.checkpoint import load_checkpoint, save_checkpoint
from forgeplus_control.checkpoints import checkpoint_for, manifest, register, registered, regression_inputs
from forgeplus_control.clamp import GLOBAL_CAP_N
from forgeplus_control.errors import PolicyError
from forgeplus_control.policy import load_skill
from forgeplus_train.plan import TrainingPlan
from forgeplus_train.train_bc import Dataset, collect, fit
from forgeplus_sim import GRIPPERS, classes_for_task

CELLS = registered()


def test_every_gripper_of_the_gear_has_a_registered_checkpoint():
    assert {("gear", g) for g in GRIPPERS} <= set(CELLS)


@pytest.mark.parametrize("cell", sorted(CELLS))
def test_a_registered_checkpoint_is_what_its_manifest_says(cell):
    path = CELLS[cell]
    meta = manifest(path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == meta["sha256"]
    lo, hi = meta["plan"]["f_cmd_range_n"]
    assert lo <= 8.8 and hi >= 100.0 and hi <= GLOBAL_CAP_N  # every budget the benchmark asks of it
    assert set(meta["plan"]["object_classes"]) == set(classes_for_task(cell[0]))  # one checkpoint, every class
    policy = load_checkpoint(path)
    assert policy.meta["gripper"] == cell[1]
    out = np.array([policy(v) for v in regression_inputs(policy)])
    assert np.allclose(out, np.array(meta["regression"]["outputs"]), rtol=1e-6, atol=1e-6)  # the same network
    # the learned release: a head whose logits on the same inputs are the manifest's, and the
    # manifest's record of how it was fitted (the rounds, the threshold on the folded weights)
    head = policy.release_head
    assert head is not None and "release_head" in meta
    logits = [head.logit(v) for v in regression_inputs(policy)]
    assert np.allclose(logits, meta["regression"]["release_logits"], rtol=1e-9, atol=1e-9)
    assert head.threshold == meta["release_head"]["rounds"][-1]["fit"]["threshold"]


def test_learned_is_the_cells_checkpoint_and_a_missing_cell_names_the_ones_there_are(tmp_path: Path):
    import shutil

    for suffix in (".pt", ".json"):  # a registry of one cell
        shutil.copy(CELLS[("gear", "franka_hand")].with_suffix(suffix), tmp_path)
    _, note = load_skill("learned", "gear", "robotiq_2f140")
    assert note.startswith("registered learned policy") and str(CELLS[("gear", "robotiq_2f140")].resolve()) in note
    for task in ("gear", "bottle"):
        assert load_skill("learned", task, "franka_hand")[1].startswith("registered learned policy")
    with pytest.raises(PolicyError, match=r"no learned checkpoint registered for bottle x franka_hand "
                                          r"\(cells with one: gear x franka_hand\)"):
        checkpoint_for("bottle", "franka_hand", tmp_path)


def test_register_round_trips_a_trained_checkpoint(tmp_path: Path):
    plan = TrainingPlan(object_classes=("abs_gear",), flows=("pinned",), slip_share=0.0, episodes=1, seed=1000)
    data = Dataset()
    collect(plan, 0, data)
    x, y = data.arrays()
    policy, _ = fit(x, y, hidden=(8, 8), epochs=1, meta={"gripper": "franka_hand"})
    trained = save_checkpoint(policy, tmp_path / "trained" / "gear_franka_hand.pt")
    trained.with_suffix(".json").write_text(json.dumps({"plan": {"task": "gear", "gripper": "franka_hand"},
                                                         "rounds": []}))
    target = register(trained, tmp_path / "registry")
    assert checkpoint_for("gear", "franka_hand", tmp_path / "registry") == target
    assert manifest(target)["sha256"] == hashlib.sha256(target.read_bytes()).hexdigest()


@pytest.mark.parametrize("cell", sorted(CELLS))
def test_the_numpy_forward_pass_is_the_torch_network(cell):
    """The loop runs the weights in numpy (2-3x cheaper per call than torch here,
    benchmarks/bench_control.py); it must compute what the trained torch network does."""
    import torch

    policy = load_checkpoint(CELLS[cell])
    raw = torch.load(CELLS[cell], map_location="cpu", weights_only=True)
    x = regression_inputs(policy, 16)
    h = (torch.tensor(x, dtype=torch.float32) - raw["obs_mean"]) / raw["obs_std"]
    for i, (w, b) in enumerate(zip(raw["weights"], raw["biases"])):
        h = h @ w.T + b
        if i < len(raw["weights"]) - 1:
            h = torch.nn.functional.elu(h)
    expected = h.detach().numpy().astype(float)
    expected[:, :7] = expected[:, :7] * raw["act_std"].numpy() + raw["act_mean"].numpy()
    assert np.allclose(np.array([policy(v) for v in x]), expected, rtol=1e-4, atol=1e-4)
