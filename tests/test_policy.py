"""The learned skill: its observation, checkpoints, the clamp bounding whatever it asks,
behaviour cloning from the expert, and the policy as a parameter of the gate and of the
control node on the graph."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from forgeplus_eval import gate
from forgeplus_control.checkpoint import load_checkpoint, save_checkpoint
from forgeplus_control.episode import EpisodeSettings, TickCommand, run_episode
from forgeplus_control.errors import PolicyError
from forgeplus_control.features import ACT_DIM, LEGACY_OBS_DIM, OBS_DIM, TargetBelief, observation_features
from forgeplus_control.model import MlpPolicy
from forgeplus_control.policy import LearnedSkill, load_policy, policy_note, skill_factory
from forgeplus_train.plan import TrainingPlan
from forgeplus_train.train_bc import Dataset, collect, fit
from forgeplus_sim import World, default_config
from forgeplus_sim.staging import stage

F_MAX = 10.0


def _random_policy(seed: int = 0, hidden: int = 16) -> MlpPolicy:
    rng = np.random.default_rng(seed)
    layers = [(rng.normal(0, 0.3, (hidden, OBS_DIM)), rng.normal(0, 0.1, hidden)),
              (rng.normal(0, 0.3, (ACT_DIM, hidden)), np.r_[np.zeros(ACT_DIM - 1), -50.0])]  # no release
    return MlpPolicy.from_layers(layers, np.zeros(OBS_DIM), np.ones(OBS_DIM), np.zeros(7), np.full(7, 1e-4),
                                 {"trained": "random weights (a test)"})


def _constant_policy(action: np.ndarray) -> MlpPolicy:
    """A network that emits ``action`` whatever it sees (zero weights, the action as bias)."""
    layers = [(np.zeros((4, OBS_DIM)), np.zeros(4)), (np.zeros((ACT_DIM, 4)), np.r_[np.zeros(7), action[7]])]
    return MlpPolicy.from_layers(layers, np.zeros(OBS_DIM), np.ones(OBS_DIM), action[:7], np.ones(7))


def test_the_observation_is_what_the_fast_loop_sees():
    world = World(default_config("gear", "franka_hand"))
    stage(world, 0)
    obs = world.observe()
    x = observation_features(obs, F_MAX)
    assert x.shape == (OBS_DIM,) and np.all(np.isfinite(x))
    assert np.allclose(x[0:7], obs.q_rad) and np.allclose(x[21:24], obs.ft_force_n)
    assert np.allclose(x[14:17], obs.ee_pos_m - obs.target_pos_m)
    assert np.allclose(x[30:33], obs.part_pos_m - obs.target_pos_m)
    assert x[33] == pytest.approx(F_MAX / 120.0)
    shifted = observation_features(obs, F_MAX, np.array([0.001, 0.0, 0.0]))
    assert shifted[14] == pytest.approx(x[14] - 0.001)  # a rotate_align correction moves the believed target
    assert np.allclose(x[34:37], 0.0)  # no impedance target given: no stretch
    target = obs.ee_pos_m + (0.004, 0.0, -0.002)
    believed = obs.target_pos_m + (0.0, 0.0005, 0.0)
    y = observation_features(obs, F_MAX, target_pos_m=target, believed_target_m=believed)
    assert np.allclose(y[34:37], (0.004, 0.0, -0.002)) and np.allclose(y[31], x[31] - 0.0005)
    assert np.allclose(y[37:40], np.clip(y[30:33], -0.002, 0.002)) and abs(y[39]) == pytest.approx(0.002)
    legacy = observation_features(obs, F_MAX, target_pos_m=target, dim=LEGACY_OBS_DIM)
    assert legacy.shape == (LEGACY_OBS_DIM,) and np.array_equal(legacy, x[:LEGACY_OBS_DIM])
    with pytest.raises(PolicyError, match="one of .34, 37, 40. features"):
        observation_features(obs, F_MAX, dim=35)


def test_the_believed_target_is_the_mean_of_every_observation_so_far():
    world = World(default_config("gear", "franka_hand"))
    stage(world, 0)
    belief = TargetBelief()
    seen = [world.observe().target_pos_m for _ in range(400)]
    for k, v in enumerate(seen, 1):
        assert np.allclose(belief.update(v), np.mean(seen[:k], axis=0))
    truth = world.truth().target_pos_m
    # 1 mm of noise per tick: one observation is about 1 mm off, the mean of 400 about 0.05 mm
    assert np.linalg.norm(belief.mean_m - truth) < 0.0002 < np.median([np.linalg.norm(v - truth) for v in seen])


def test_training_records_the_features_the_deployed_skill_computes():
    # the same episode driven by the learner (beta 0): each recorded state is what LearnedSkill saw
    policy = _random_policy(5)
    seen: list[np.ndarray] = []

    class Recording(LearnedSkill):
        def features(self, obs):  # what the deployed skill computes, each tick
            out = super().features(obs).copy()
            seen.append(out)
            return out

    world = World(default_config("gear", "franka_hand"))
    run_episode(world, 3, F_MAX, None, EpisodeSettings(k_max=0, step_cap_s=0.5),
                skill=lambda w, c, f: Recording(policy, w, c, f))
    data = Dataset()
    from forgeplus_train.train_bc import _Labelled

    rng = np.random.default_rng(0)
    run_episode(world, 3, F_MAX, None, EpisodeSettings(k_max=0, step_cap_s=0.5),
                skill=lambda w, c, f: _Labelled(w, c, f, data, policy, 0.0, rng))
    x, _ = data.arrays()
    assert len(x) > 30 and len(seen) >= len(x)
    # the expert labels its align/insert ticks; every one is the learner's own feature vector
    assert np.allclose(x, np.array(seen[:len(x)]))


def test_a_release_needs_a_positive_logit_on_consecutive_ticks():
    world = World(default_config("gear", "franka_hand"))
    stage(world, 0)
    from forgeplus_control.clamp import ForceClamp
    from forgeplus_control.impedance import ImpedanceController

    obs = world.observe()
    ctrl = ImpedanceController(world, ForceClamp(F_MAX))
    flicker = LearnedSkill(_constant_policy(np.r_[np.zeros(7), 1.0]), world, ctrl, F_MAX)
    hold = LearnedSkill(_constant_policy(np.r_[np.zeros(7), -1.0]), world, ctrl, F_MAX)
    for _ in range(LearnedSkill.RELEASE_CONFIRM_TICKS - 1):  # positive, but not yet long enough
        assert not flicker.act(obs).release
    assert not hold.act(obs).release
    flicker.policy = hold.policy  # one negative tick starts the count over
    assert not flicker.act(obs).release
    flicker.policy = _constant_policy(np.r_[np.zeros(7), 1.0])
    assert [flicker.act(obs).release for _ in range(LearnedSkill.RELEASE_CONFIRM_TICKS)] == [False, False, True]
    assert flicker.phase == "retract" and flicker.act(obs).release  # latched


def test_a_checkpoint_round_trips_and_bad_ones_are_refused(tmp_path: Path):
    import torch

    policy = _random_policy()
    path = save_checkpoint(policy, tmp_path / "p.pt")
    loaded = load_checkpoint(path)
    x = np.random.default_rng(1).normal(size=OBS_DIM)
    assert np.allclose(loaded(x), policy(x), atol=1e-5)  # float32 storage
    assert loaded.hidden == [16] and len(loaded.sha256) == 64 and loaded.meta["trained"].startswith("random")
    assert "learned policy" in policy_note(str(path)) and loaded.sha256[:12] in policy_note(str(path))
    with pytest.raises(PolicyError, match="no policy checkpoint at .*missing.pt"):
        load_checkpoint(tmp_path / "missing.pt")
    with pytest.raises(PolicyError, match="no policy checkpoint.*valid policies: learned"):
        load_policy(str(tmp_path / "missing.pt"))
    torch.save({"format": "something-else/3"}, tmp_path / "other.pt")
    with pytest.raises(PolicyError, match="not a forgeplus-policy/1 checkpoint.*something-else/3"):
        load_checkpoint(tmp_path / "other.pt")
    (tmp_path / "text.pt").write_text("not a checkpoint")
    with pytest.raises(PolicyError, match="not a forgeplus-policy/1 checkpoint"):
        load_checkpoint(tmp_path / "text.pt")
    with pytest.raises(PolicyError, match="unknown policy 'bc7'; valid policies: learned .*, expert"):
        skill_factory("bc7")
    with pytest.raises(PolicyError, match="weights and biases are finite"):
        MlpPolicy.from_layers([(np.full((ACT_DIM, OBS_DIM), np.nan), np.zeros(ACT_DIM))], np.zeros(OBS_DIM),
                              np.ones(OBS_DIM), np.zeros(7), np.ones(7))
    with pytest.raises(PolicyError, match="40 observation dims .or an earlier set.s: .34, 37, 40.. to 8 action dims"):
        MlpPolicy.from_layers([(np.zeros((8, 30)), np.zeros(8))], np.zeros(OBS_DIM), np.ones(OBS_DIM),
                              np.zeros(7), np.ones(7))


def test_the_clamp_bounds_a_policy_that_asks_for_everything():
    # 1 m down per tick, 50 x F_max of downward force, a wild twist, never a release
    greedy = _constant_policy(np.array([0.0, 0.0, -1.0, 0.5, -0.5, 0.5, 50.0, -10.0]))
    world = World(default_config("gear", "franka_hand"))
    ticks: list[TickCommand] = []
    result = run_episode(world, 0, F_MAX, None, EpisodeSettings(step_cap_s=2.0), on_tick=ticks.append,
                         skill=lambda w, c, f: LearnedSkill(greedy, w, c, f))
    learned = [t for t in ticks if t.phase == "learned"]
    assert len(learned) == result.ticks == 240  # it never released: the step cap ended it
    assert result.saturations > 0  # it asked for more than F_max ...
    # the force fraction saturates at 1 and the spring's stretch at 6 mm (9 N): about 4 x F_max asked
    assert max(math.hypot(*t.force_asked_n) for t in learned) > 3 * F_MAX
    assert result.peak_command_n <= F_MAX + 1e-9  # ... and was given at most F_max, every tick
    assert all(math.hypot(*t.force_applied_n) <= F_MAX + 1e-9 for t in learned)


def test_a_policy_that_emits_nan_holds_the_arm():
    # finite weights whose products overflow: two hidden units at +inf, the output their
    # difference (inf - inf = nan)
    w1, b1 = np.zeros((2, OBS_DIM)), np.full(2, 1.7e308)
    w1[:, 33] = 1.7e308  # times F_max / 120 > 0
    w2 = np.zeros((ACT_DIM, 2))
    w2[:, 0], w2[:, 1] = 1.0, -1.0
    broken = MlpPolicy.from_layers([(w1, b1), (w2, np.zeros(ACT_DIM))], np.zeros(OBS_DIM), np.ones(OBS_DIM),
                                   np.zeros(7), np.ones(7))
    world = World(default_config("gear", "franka_hand"))
    skills: list[LearnedSkill] = []

    def make(w: World, c: object, f: float) -> LearnedSkill:
        skills.append(LearnedSkill(broken, w, c, f))  # type: ignore[arg-type]
        return skills[-1]

    result = run_episode(world, 0, F_MAX, None, EpisodeSettings(step_cap_s=0.5), skill=make)
    assert skills[0].nonfinite_ticks == result.ticks - 1  # all but the first (nothing seen yet) held
    assert result.peak_command_n <= F_MAX and not result.seated


def test_behaviour_cloning_fits_the_expert_and_the_gate_runs_the_checkpoint(tmp_path: Path):
    data = Dataset()
    plan = TrainingPlan(object_classes=("abs_gear",), flows=("pinned",), f_cmd_range_n=(F_MAX, F_MAX),
                        slip_share=0.0, episodes=2, seed=1000)
    records = collect(plan, 0, data)
    assert [r["seated"] for r in records] == [True, True] and [r["seed"] for r in records] == [1000, 1001]
    x, y = data.arrays()
    assert x.shape[1] == OBS_DIM and y.shape[1] == ACT_DIM and len(x) > 500
    assert 0 < y[:, 7].sum() <= 2 * 5  # release labelled on the first ticks of each release only
    policy, losses = fit(x, y, hidden=(64, 64), epochs=60, meta={"trained": "a test fit"})
    assert losses[-1] < 0.5 * losses[0]
    out = np.array([policy(v) for v in x])
    residual = ((out[:, :7] - y[:, :7]) ** 2).sum(0)
    spread = ((y[:, :7] - y[:, :7].mean(0)) ** 2).sum(0)
    # most of the expert's descent and press is explained (its lateral search, driven by
    # the expert's own stall counter and spiral, is fitted less well from one observation)
    assert residual[2] < 0.5 * spread[2] and residual[6] < 0.5 * spread[6]
    assert np.allclose(out[:, 3:6], 0.0, atol=1e-5)  # drot is zero in every expert action
    assert out[y[:, 7] == 1, 7].mean() > 0 > out[y[:, 7] == 0, 7].mean()  # and when it lets go

    ckpt = save_checkpoint(policy, tmp_path / "bc.pt")
    report_path = tmp_path / "gate.json"
    code = gate.main(["--policy", str(ckpt), "--episodes", "1", "--step-cap-s", "3", "--json", str(report_path)])
    assert code == 0
    report = json.loads(report_path.read_text())
    assert report["config"]["policy_note"].startswith(f"learned policy {ckpt.resolve()}")
    episode = report["episodes"][0]
    assert episode["peak_command_n"] <= F_MAX + 1e-9
    assert {p[1] for p in episode["phases"]} >= {"staging", "learned"}
    assert gate.main(["--policy", str(tmp_path / "none.pt"), "--episodes", "1"]) == 2


def test_the_control_node_runs_a_checkpoint_on_the_graph(tmp_path: Path):
    pytest.importorskip("rclpy")
    from forgeplus_bringup.config import GraphConfig
    from forgeplus_bringup.graph import Graph

    ckpt = save_checkpoint(_random_policy(3), tmp_path / "random.pt")
    config = GraphConfig(policy=str(ckpt), compose=True, step_cap_s=2.0, out_dir=str(tmp_path / "run"))
    with Graph(config) as graph:
        result = graph.run_episode(seed=0)
    control = result["control"]
    assert control["policy"] == str(ckpt) and control["policy_note"].startswith("learned policy")
    # it never releases: the 2 s cap ends it (a detected jam's recovery may add a few ticks)
    assert 240 <= control["ticks"] <= 240 + 5 * len(control["decisions"])
    assert control["peak_command_n"] <= control["f_max_n"] + 1e-9
    assert result["verdict"]["seed"] == 0
    with pytest.raises(RuntimeError, match="died during startup"):
        Graph(GraphConfig(policy=str(tmp_path / "missing.pt"), compose=True, out_dir=str(tmp_path / "bad"))).start()
    assert "no policy checkpoint" in (tmp_path / "bad" / "logs" / "fast.log").read_text()


def test_the_training_plan_is_seeded_and_covers_classes_flows_ceilings_and_the_slip():
    plan = TrainingPlan(episodes=48)
    specs = plan.specs(1)
    assert specs == plan.specs(1) != plan.specs(2)
    assert [s.seed for s in specs] == list(range(100_048, 100_096))
    assert {s.object_class for s in specs} == {"abs_gear", "steel_gear"} and {s.flow for s in specs} == {"pinned", "table_pick"}
    assert sum(s.disturbance == "slip_tilt" for s in specs) == 12
    f = np.array([s.f_cmd_n for s in specs])
    assert 5.0 <= f.min() and f.max() <= 120.0 and f.min() < 10.0 and f.max() > 60.0  # log-uniform and uniform
    assert (f > 85.0).sum() >= 5  # the top of the range is not starved
    with pytest.raises(ValueError, match="f_cmd_range_n"):
        TrainingPlan(f_cmd_range_n=(5.0, 500.0))


def test_a_warm_start_computes_the_same_function_under_new_standardization():
    rng = np.random.default_rng(0)
    xa, ya = rng.normal(size=(300, OBS_DIM)), rng.normal(size=(300, ACT_DIM))
    ya[:, 7] = rng.random(300) < 0.1
    first, _ = fit(xa, ya, hidden=(16, 16), epochs=2)
    xb, yb = rng.normal(3.0, 2.0, size=(300, OBS_DIM)), rng.normal(-1.0, 5.0, size=(300, ACT_DIM))
    yb[:, 7] = ya[:, 7]
    again, losses = fit(xb, yb, hidden=(16, 16), epochs=0, init=first)
    assert losses == [] and not np.allclose(again.obs_mean, first.obs_mean)
    probe = rng.normal(size=(20, OBS_DIM))
    assert np.allclose([again(v) for v in probe], [first(v) for v in probe], atol=1e-4)


def test_training_keeps_every_round_and_writes_the_best_validated_one(tmp_path: Path):
    from forgeplus_train import train_bc

    out = tmp_path / "g.pt"
    code = train_bc.main(["--episodes", "1", "--slip-share", "0", "--flows", "pinned", "--dagger-rounds", "1",
                          "--epochs", "2", "--dagger-epochs", "1", "--hidden", "16", "--validate", "1",
                          "--out", str(out)])
    assert code == 0
    manifest = json.loads(out.with_suffix(".json").read_text())
    rounds = manifest["rounds"]
    assert [sorted(r["validation"]) for r in rounds] == [["abs_gear", "steel_gear"]] * 2
    best = manifest["selected_round"]
    scores = [sum(v["seated"] - 3 * v["broken"] for v in r["validation"].values()) for r in rounds]
    assert scores[best] == max(scores) and (best == 1 or scores[0] > scores[1])  # ties go to the later round
    assert out.read_bytes() == (tmp_path / f"g.round{best}.pt").read_bytes()
