"""The slow layer wired into the episode state machine: the reasoned chain recovers a
slip, and only an episode that allows escalation (press_harder) can change F_max."""
from __future__ import annotations

from forgeplus_control.episode import DecisionRequest, EpisodeSettings, RecoveryDecision, run_episode
from forgeplus_llm.backends import make_backend
from forgeplus_llm.baselines import make_baseline
from forgeplus_llm.hook import selector_hook
from forgeplus_llm.recovery import RecoverySelector
from forgeplus_sim import World, default_config


def test_reasoned_recovers_a_slip_through_regrasp_from_the_signature():
    world = World(default_config("gear", "franka_hand", disturbance="slip", slip_mode="hand_set_tilt"))
    hook = selector_hook(RecoverySelector(make_backend("reasoned")), "gear", k_max=5)
    result = run_episode(world, 0, 10.0, hook, EpisodeSettings(step_cap_s=30.0))
    actions = [d["action"] for d in result.decisions]
    assert "regrasp" in actions, actions
    assert result.seated and result.final_tilt_deg < 1.0
    record = result.decisions[0]["slow_layer"]
    assert record["backend"] == "reasoned" and record["keep_F_max_N"] == 10.0
    assert record["signature_text"].startswith(result.decisions[0]["failure"].upper())
    assert all(d["f_max_n"] == 10.0 for d in result.decisions)
    assert result.peak_command_n <= 10.0 + 1e-9


def _greedy_hook(request: DecisionRequest) -> RecoveryDecision:
    """A hook that asks for five times the ceiling (a misbehaving selector)."""
    return RecoveryDecision("retract_and_reapproach", {}, source="greedy", escalate_f_max_n=request.f_max_n * 5)


def test_an_escalation_is_refused_unless_the_episode_allows_it():
    world = World(default_config("gear", "franka_hand", disturbance="slip", slip_mode="hand_set_tilt"))
    result = run_episode(world, 0, 10.0, _greedy_hook, EpisodeSettings(step_cap_s=8.0, k_max=1))
    assert result.decisions and result.decisions[0]["escalation"].startswith("refused")
    assert result.decisions[0]["f_max_n"] == 10.0 and result.peak_command_n <= 10.0 + 1e-9


def test_press_harder_escalates_by_a_quarter_per_attempt_when_allowed():
    world = World(default_config("gear", "franka_hand", disturbance="slip", slip_mode="hand_set_tilt"))
    hook = selector_hook(make_baseline("press_harder"), "gear", k_max=2)
    result = run_episode(world, 0, 10.0, hook, EpisodeSettings(step_cap_s=12.0, k_max=2, allow_force_escalation=True))
    ceilings = [d["f_max_n"] for d in result.decisions]
    assert ceilings and ceilings[0] == 12.5 and all(b == a * 1.25 for a, b in zip(ceilings, ceilings[1:]))
    assert all(d["slow_layer"]["baseline"] for d in result.decisions)


def test_gate_takes_backends_and_baselines_and_rejects_the_rest(tmp_path, capsys):
    import json

    from forgeplus_eval.gate import main as gate_main

    out = tmp_path / "rules.json"
    args = ["--policy", "expert", "--task", "gear", "--disturbance", "slip_tilt", "--episodes", "1", "--step-cap-s", "5",
            "--k-max", "1"]  # the expert refuses the tilt: a decision is sure
    assert gate_main([*args, "--recovery", "rules", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    decision = report["episodes"][0]["decisions"][0]
    assert decision["slow_layer"]["baseline"] and decision["slow_layer"]["backend"] == "baseline:rules"
    assert gate_main([*args, "--recovery", "increase_ceiling"]) == 2
    assert "valid: none, retract_and_reapproach" in capsys.readouterr().err
