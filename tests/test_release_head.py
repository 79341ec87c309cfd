"""The input-skip release head: it extends a checkpoint without touching its trunk, it
alone decides the release, the standardization is folded into it and the threshold is
set on the folded numbers; its training data stops where the gripper opens; and every
episode scores its release (when, at what force, whether it was bad)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from forgeplus_control.checkpoint import load_checkpoint, save_checkpoint
from forgeplus_control.checkpoints import checkpoint_for, regression_inputs
from forgeplus_control.episode import EpisodeSettings, run_episode
from forgeplus_control.model import HEAD_DIM, HEAD_INPUTS, HEAD_WINDOW_TICKS, ReleaseHead
from forgeplus_control.policy import LearnedSkill
from forgeplus_train.release_head import (ORACLE_HOLD_TICKS, HeadData, choose_threshold, collect_head_data,
                                            fit_logistic, fold, train_head)
from forgeplus_train.errors import TrainError
from forgeplus_train.plan import TrainingPlan
from forgeplus_sim import World, default_config


def _head(bias: float, threshold: float = 0.0, window_ticks: int = HEAD_WINDOW_TICKS) -> ReleaseHead:
    return ReleaseHead(np.zeros(len(HEAD_INPUTS)), bias, threshold, window_ticks=window_ticks)


def test_the_head_leaves_the_trunk_bit_identical(tmp_path: Path):
    base = load_checkpoint(checkpoint_for("gear", "franka_hand"))
    rng = np.random.default_rng(3)
    head = ReleaseHead(rng.normal(size=4), 0.3, 1.7, {"fit": {"note": "a test"}}, inputs=(0, 9, 23, 33),
                       window_ticks=5)
    path = save_checkpoint(replace(base, release_head=head), tmp_path / "with_head.pt")
    loaded = load_checkpoint(path)
    assert loaded.sha256 != base.sha256 and loaded.release_head is not None
    for a, b in zip([*loaded.weights, *loaded.biases], [*base.weights, *base.biases]):
        assert np.array_equal(a, b)
    for name in ("obs_mean", "obs_std", "act_mean", "act_std"):
        assert np.array_equal(getattr(loaded, name), getattr(base, name))
    x = np.vstack([regression_inputs(base, 16), rng.normal(size=(16, base.obs_dim)) * base.obs_std + base.obs_mean])
    for v in x:  # every output of the trunk, the arm's and its own release logit, bit for bit
        assert np.array_equal(loaded(v), base(v))
    # the head comes back as it was saved: the threshold was set on exactly these numbers
    assert np.array_equal(loaded.release_head.weight, head.weight)
    assert (loaded.release_head.bias, loaded.release_head.threshold) == (head.bias, head.threshold)
    assert (loaded.release_head.inputs, loaded.release_head.window_ticks) == (head.inputs, 5)
    assert loaded.release_head.logit(x[0]) == head.logit(x[0])


def test_the_head_alone_decides_the_release():
    policy = load_checkpoint(checkpoint_for("gear", "franka_hand"))
    world = World(default_config("gear", "franka_hand"))
    x, trunk_says_release = np.zeros(policy.obs_dim), np.r_[np.zeros(7), 5.0]

    def skill(head: ReleaseHead) -> LearnedSkill:
        return LearnedSkill(replace(policy, release_head=head), world, None, 10.0)  # type: ignore[arg-type]

    quiet = skill(_head(-1.0, window_ticks=1))
    assert not quiet.wants_release(x, trunk_says_release)  # the trunk's logit is not read
    assert skill(_head(2.0, threshold=1.5, window_ticks=1)).wants_release(x, -trunk_says_release)
    assert not skill(_head(2.0, threshold=2.5, window_ticks=1)).wants_release(x, trunk_says_release)
    # the window: the mean of the last 3 logits, never before 3 have come
    windowed = skill(ReleaseHead(np.r_[1.0, np.zeros(len(HEAD_INPUTS) - 1)], 0.0, 1.0, window_ticks=3))
    part_x = HEAD_INPUTS[0]
    said = []
    for value in (5.0, 5.0, 5.0, -4.0, 0.0, 0.0):
        x[part_x] = value
        said.append(windowed.wants_release(x, trunk_says_release))
    assert said == [False, False, True, True, False, False]  # means 5, 2, 1/3, -4/3
    assert windowed.confirm_ticks == 1 and quiet.confirm_ticks == 1
    trunk_only = replace(policy, release_head=None)
    assert LearnedSkill(trunk_only, world, None, 10.0).confirm_ticks == LearnedSkill.RELEASE_CONFIRM_TICKS  # type: ignore[arg-type]


def test_folding_the_standardization_keeps_every_logit():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 5)) * [1.0, 100.0, 0.01, 3.0, 0.5] + [0.0, 50.0, -1.0, 2.0, 7.0]
    y = (x[:, 1] - 50.0) / 100.0 + x[:, 2] / 0.01 + rng.normal(0, 0.5, 400) > 0
    mean, std = x.mean(0), x.std(0)
    w_z = fit_logistic((x - mean) / std, y)
    w, b = fold(w_z, mean, std)
    assert np.allclose(x @ w + b, np.c_[(x - mean) / std, np.ones(400)] @ w_z, atol=1e-9)
    assert ((x @ w + b > 0) == y).mean() > 0.8  # and the fit learned something


def test_the_threshold_sits_above_every_window_before_the_seat():
    # two episodes; the logit rises at the seat; episode 0 has a 3-tick bump to 4 before it, and
    # episode 1 a 1-tick spike to 9 (in a mean over 3 ticks it counts for 3)
    logit = np.r_[[0, 4, 4, 4, 0, 0, 6, 6, 6, 6], [0, 9, 0, 0, 0, 0, 8, 8, 8, 8]].astype(float)
    seated = np.r_[[False] * 5 + [True] * 5, [False] * 5 + [True] * 5]
    y = np.r_[[False] * 6 + [True] * 4, [False] * 6 + [True] * 4]
    episode = np.repeat([0, 1], 10)
    t = choose_threshold(logit, y, seated, episode, window=3)
    assert t["floor"] == 4.0 and t["ceiling"] == 6.0 and t["separable"]
    assert t["threshold"] == 5.0 and t["would_not_fire"] == 0
    # no gap: just above the floor, and the episodes that would then not fire are counted
    t = choose_threshold(np.where(logit == 6.0, 3.0, logit), y, seated, episode, window=3)
    assert not t["separable"] and t["threshold"] > 4.0 and t["would_not_fire"] == 1
    # a margin lifts the threshold above the middle of the gap, and past the ceiling the
    # episodes that would not fire are counted
    t = choose_threshold(logit, y, seated, episode, window=3, margin=1.5)
    assert t["threshold"] == 5.5 and t["would_not_fire"] == 0 and t["margin"] == 1.5
    t = choose_threshold(logit, y, seated, episode, window=3, margin=2.5)
    assert t["threshold"] == 6.5 and t["would_not_fire"] == 1  # episode 0 tops out at 6; episode 1 at 8
    assert choose_threshold(logit, y, seated, episode, window=3, margin=0.5)["threshold"] == 5.0


def test_a_height_margin_is_the_height_weights_share_of_logit():
    # the logit falls 1000 per metre of height and rises with F_cmd: a 0.2 mm margin of height is
    # 0.2 of logit above the floor, whatever F_cmd weighs
    rng = np.random.default_rng(3)
    n = 600
    height_m = np.r_[rng.uniform(0.0008, 0.004, n // 2), rng.uniform(-0.0002, 0.0004, n // 2)]
    x = np.zeros((n, HEAD_DIM))
    x[:, 32], x[:, 33] = height_m + rng.normal(0, 2e-4, n), rng.uniform(5, 120, n)
    seated = height_m < 0.0006
    y, episode = seated.copy(), np.repeat(np.arange(n // 20), 20)
    plain, _ = train_head(x, y, seated, episode)
    lifted, fit = train_head(x, y, seated, episode, margin_m=0.0002)
    assert np.array_equal(plain.weight, lifted.weight) and plain.bias == lifted.bias
    assert fit["margin"] == pytest.approx(0.0002 * abs(lifted.weight[0]))
    assert lifted.threshold == pytest.approx(max(plain.threshold, fit["floor"] + fit["margin"]))
    with pytest.raises(TrainError, match="feature 32"):
        train_head(x, y, seated, episode, inputs=(33,), margin_m=0.0002)


def test_head_data_stop_where_the_gripper_opens():
    policy = load_checkpoint(checkpoint_for("gear", "franka_hand"))
    plan = TrainingPlan(task="gear", gripper="franka_hand", episodes=2, slip_share=0.0, seed=500_000)
    data = HeadData()
    records = collect_head_data(policy, plan, 0, data)
    x, y, seated, episode = data.arrays()
    assert x.shape == (len(y), HEAD_DIM) and set(episode) == {0, 1}
    for e, record in enumerate(records):
        assert record["seated"] and record["opened_by"] == "label" and not record["bad_release"]
        labels = y[episode == e]
        # the label opens on the tick after ORACLE_HOLD_TICKS positive ones; the last
        # recorded tick is the one that opened: nothing after it
        held = ORACLE_HOLD_TICKS + 1
        assert labels.sum() == held and labels[-held:].all()
        assert seated[episode == e][-held:].all()
    head, fit = train_head(x, y, seated, episode)
    assert np.all(np.isfinite(head.weight)) and head.threshold == fit["threshold"]
    # the deployed rule (LearnedSkill's own window) replayed on these very ticks: the threshold
    # keeps every window that ends before the seat shut
    world = World(default_config("gear", "franka_hand"))
    for e in (0, 1):
        skill = LearnedSkill(replace(policy, release_head=head), world, None, 10.0)  # type: ignore[arg-type]
        full = np.zeros((int((episode == e).sum()), policy.obs_dim))
        full[:, :HEAD_DIM] = x[episode == e]
        fired = [skill.wants_release(v, np.zeros(8)) for v in full]
        assert not any(f and not s for f, s in zip(fired, seated[episode == e]))


def test_every_episode_scores_its_release():
    policy = load_checkpoint(checkpoint_for("gear", "franka_hand"))
    world = World(default_config("gear", "franka_hand", "abs_gear"))
    settings = EpisodeSettings(k_max=0, step_cap_s=6.0)
    eager = replace(policy, release_head=_head(1.0))  # opens once its window is full, far above the shaft
    r = run_episode(world, 7200, 10.0, None, settings,
                    skill=lambda w, c, f: LearnedSkill(eager, w, c, f))
    # the first tick sees nothing yet; the window fills on the next ones, and the last opens
    assert r.release_tick == HEAD_WINDOW_TICKS + 1 and r.seated_at_release is False and r.bad_release
    assert r.release_contact_n == pytest.approx(0.0, abs=1e-9) and not r.seated
    r = run_episode(world, 7200, 10.0, None, settings.model_copy(update={"step_cap_s": 15.0}),
                    skill=lambda w, c, f: LearnedSkill(policy, w, c, f))
    assert r.seated and r.release_tick is not None and r.seated_at_release and not r.bad_release
    assert r.release_height_m is not None and r.release_height_m <= 0.0006  # at or below the seat tolerance
    assert r.release_contact_n is not None and r.release_contact_n >= 0.0


def test_gate_totals_count_each_kind_of_bad_release():
    from forgeplus_eval.gate import release_totals

    records = [
        {"release_tick": 300, "release_contact_n": 2.0, "seated_at_release": True, "seated": True, "bad_release": False},
        {"release_tick": 250, "release_contact_n": 0.0, "seated_at_release": False, "seated": True, "bad_release": True},
        {"release_tick": 280, "release_contact_n": 6.0, "seated_at_release": True, "seated": False, "bad_release": True},
        {"release_tick": None, "release_contact_n": None, "seated_at_release": None, "seated": True,
         "bad_release": False},  # never released: not a bad release
    ]
    t = release_totals(records)
    assert (t["releases"], t["bad_releases"], t["early_releases"], t["releases_not_seated_after"]) == (3, 2, 1, 1)
    assert t["release_contact_n"]["mean"] == pytest.approx(8.0 / 3) and t["release_contact_n"]["max"] == 6.0
    assert release_totals(records[3:])["release_contact_n"] is None


def test_only_the_saved_head_carries_the_threshold_margin(tmp_path: Path):
    # the rounds open the gripper at the threshold without the margin, so a run with the margin
    # records the same ticks and fits the same weights as one without; only the saved threshold
    # is lifted, to at least the margin above the floor. 30 standard deviations (some 3 mm):
    # a round that opened at the lifted threshold would wait for the label's fallback and
    # record other ticks (with 3, two episodes a round happened to record the same)
    from forgeplus_train.release_head import main

    heads = {}
    for sigmas in ("0", "30"):
        out = tmp_path / f"m{sigmas}.pt"
        assert main(["--task", "gear", "--gripper", "franka_hand", "--rounds", "2", "--episodes", "2",
                     "--threshold-margin-sigmas", sigmas, "--out", str(out)]) == 0
        heads[sigmas] = load_checkpoint(out).release_head
    plain, lifted = heads["0"], heads["30"]
    assert plain is not None and lifted is not None
    assert np.array_equal(plain.weight, lifted.weight) and plain.bias == lifted.bias
    fit = lifted.meta["fit"]
    assert fit["margin"] > 0 and fit["threshold_without_margin"] == plain.threshold
    assert lifted.threshold == max(plain.threshold, fit["floor"] + fit["margin"]) > plain.threshold
