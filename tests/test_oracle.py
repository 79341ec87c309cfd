"""The oracle: an episode copied at a decision point runs on exactly as the episode did, and on a
recorded sweep with a tilted part it finds which actions seat."""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pytest

from forgeplus_control.episode import DecisionPoint, EpisodeSettings, RecoveryDecision, fixed_decision, run_episode
from forgeplus_control.errors import ControlError
from forgeplus_control.policy import load_skill
from forgeplus_eval import oracle, sweep
from forgeplus_sim import World, default_config

SEED = 930000  # slip_tilt on the Franka hand: the skill hovers, a regrasp seats (no training used it)


def test_a_branch_with_the_action_taken_is_the_episode_bit_for_bit() -> None:
    skill, _ = load_skill("learned", "gear", "franka_hand")
    world = World(default_config("gear", "franka_hand", disturbance="slip_tilt"))
    settings = EpisodeSettings(step_cap_s=16.0)
    hook = fixed_decision("retract_and_reapproach")  # the hover recurs: several decision points
    branched: dict[int, list[object]] = {}

    def at_decision(point: DecisionPoint) -> None:
        if point.request.attempt != 2:
            return
        taken = RecoveryDecision("retract_and_reapproach", {}, source="fixed:retract_and_reapproach")
        branch = point.branch()
        branched[2] = [branch.finish(taken, hook), point.branch().finish(taken, hook)]
        with pytest.raises(ControlError, match="runs once"):
            branch.finish(taken, hook)

    result = run_episode(world, SEED, 10.0, hook, settings, skill=skill, at_decision=at_decision)
    plain = run_episode(world, SEED, 10.0, hook, settings, skill=skill)
    assert result.attempts >= 2 and 2 in branched
    assert asdict(result) == asdict(plain)  # looking at a decision point left the episode as it was
    for copy in branched[2]:  # every field: peaks to the last bit, ticks, the phase log, the decisions
        assert asdict(copy) == asdict(result)


def test_the_oracle_finds_that_a_regrasp_seats_a_tilted_part_and_a_reapproach_does_not(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = tmp_path / "sweep"
    assert sweep.main(["--disturbance", "slip_tilt", "--recovery", "regrasp", "--episodes", "1", "--seed", str(SEED),
                       "--workers", "1", "--out", str(results), "--oracle"]) == 0
    out = results / "oracle"  # sweep --oracle: every menu action branched
    episodes = [json.loads(line) for line in (out / "oracle_episodes.jsonl").read_text().splitlines()]
    assert [e["reproduced"] for e in episodes] == [True], episodes  # the graph's episode, replayed in process
    points = [json.loads(line) for line in (out / "oracle.jsonl").read_text().splitlines()]
    first = next(p for p in points if p["attempt"] == 1)
    assert first["seed"] == SEED and first["failure"] == "hover" and first["fault"]["family"] == "slip_tilt"
    assert first["actions"]["regrasp"]["seated"] and first["actions"]["regrasp"]["success"]
    assert not first["actions"]["retract_and_reapproach"]["seated"]
    assert first["works"] == ["regrasp"] and first["chosen"] == "regrasp" and first["chosen_works"]
    table = (out / "oracle.md").read_text()
    assert "| regrasp | 1 | 1 | 1 | 0 | 1 | 0.000 |" in table  # the fixed regrasp: no regret
    # the branch that took the recorded action is the recorded episode
    recorded = json.loads((results / "journal.jsonl").read_text().splitlines()[0])["control"]
    assert first["actions"]["regrasp"]["peak_contact_n"] == recorded["peak_contact_n"]
    assert first["actions"]["regrasp"]["ticks"] == recorded["ticks"]


def test_the_oracle_refuses_an_unknown_action_and_a_folder_without_a_sweep(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert oracle.main([str(tmp_path), "--actions", "press_on"]) == 2
    assert "unknown action(s) press_on; the menu is: retract_and_reapproach" in capsys.readouterr().err
    assert oracle.main([str(tmp_path)]) == 2
    assert "holds no sweep" in capsys.readouterr().err


def test_a_signature_is_classed_by_what_a_selector_can_tell_apart() -> None:
    from forgeplus_eval.oracle_tables import signature_class

    hover = "HOVER peak_axial=0.0N net_insert=-5.3mm axial=flat lateral=none contact_persist=0ms slip_events=0"
    wedge = "JAM peak_axial=9.6N net_insert=0.1mm axial=rising lateral=+x_steady contact_persist=500ms slip_events=2"
    assert signature_class({"signature": hover}) == "HOVER axial=flat lateral=none no-force"
    assert signature_class({"signature": wedge}) == "JAM axial=rising lateral=biased force slip"
    assert signature_class({"signature": ""}) == "(not recorded)"


def _point(selector: str, seed: int, chosen: str, works: list[str], ticks: int = 900) -> dict[str, object]:
    """A decision point as the oracle writes it: each menu action's branch, and what worked."""
    actions = {a: {"ticks": ticks + i, "peak_contact_n": 3.0, "success": a in works}
               for i, a in enumerate(("retract_and_reapproach", "regrasp"))}
    return {"cell": f"supervisor-{selector}-franka_hand-abs_gear-tilt", "seed": seed, "attempt": 1,
            "selector": selector, "signature": "HOVER peak_axial=0.0N axial=flat lateral=none", "actions": actions,
            "chosen": chosen, "chosen_works": chosen in works, "works": works,
            "fault": {"family": "tilt"}, "gripper": "franka_hand"}


def test_a_decision_point_two_selectors_met_is_one_state_and_their_choices_are_compared_as_pairs() -> None:
    from forgeplus_eval.oracle_tables import distinct_points, regret_pairs

    points = [_point("rules", 1, "retract_and_reapproach", ["regrasp"]),
              _point("supervisor:reasoned", 1, "regrasp", ["regrasp"]),  # the same state: seed 1's first point
              _point("rules", 2, "regrasp", ["regrasp"]),
              _point("supervisor:reasoned", 2, "regrasp", ["regrasp"]),
              _point("rules", 3, "regrasp", ["regrasp"]),
              _point("supervisor:reasoned", 3, "regrasp", ["regrasp"], ticks=700)]  # branches end elsewhere: another state
    assert len(distinct_points(points)) == 4
    [pair] = regret_pairs(points)
    # only seeds 1 and 2 are common states; on seed 1 only the supervisor's choice worked
    assert (pair["a"], pair["b"], pair["points"], pair["only_a"], pair["only_b"]) == ("rules", "supervisor:reasoned",
                                                                                      2, 0, 1)
    assert pair["p_value"] == 1.0
