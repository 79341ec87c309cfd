"""The episode state machine and the gate: slip and aim-error scenarios, determinism."""
from __future__ import annotations

import json
from pathlib import Path

from forgeplus_control.episode import EpisodeSettings, fixed_decision, run_episode
from forgeplus_eval.gate import main as gate_main
from forgeplus_eval import draw_f_break
from forgeplus_sim import World, default_config

SHORT = EpisodeSettings(step_cap_s=12.0)


def test_clean_episode_seats_without_detections() -> None:
    world = World(default_config("gear", "franka_hand"))
    result = run_episode(world, 3, 10.0, fixed_decision("regrasp"), SHORT)
    assert result.seated and result.attempts == 0 and not result.detections
    assert result.peak_command_n <= 10.0 + 1e-9
    labels = {label for _, label, _ in result.phase_log}
    assert {"staging", "expert"} <= labels


def test_slip_without_recovery_hovers_and_fails() -> None:
    world = World(default_config("gear", "franka_hand", disturbance="slip", slip_mode="hand_set_tilt"))
    result = run_episode(world, 0, 10.0, None, SHORT)
    assert not result.seated and result.timed_out
    assert result.detections and result.detections[0]["failure"] in ("hover", "jam")
    assert result.final_tilt_deg > 7.0


def test_slip_with_regrasp_restores_the_grip_and_seats() -> None:
    world = World(default_config("gear", "robotiq_2f140", disturbance="slip", slip_mode="hand_set_tilt"))
    result = run_episode(world, 1, 10.0, fixed_decision("regrasp"), EpisodeSettings(step_cap_s=25.0))
    assert [d["action"] for d in result.decisions][:1] == ["regrasp"]
    assert result.seated and result.final_tilt_deg < 1.0
    assert any(label == "scripted" for _, label, _ in result.phase_log)


def test_rim_wedge_is_flagged_before_80_percent_of_f_break() -> None:
    world = World(default_config("bottle", "franka_hand", "glass_bottle", disturbance="aim_error"))
    peaks: list[float] = []
    world.tick_observers.append(lambda w: peaks.append(w.last_contact.peak_env_normal_n))
    result = run_episode(world, 2, 8.8, fixed_decision("abort"), SHORT)
    assert result.decisions and result.decisions[0]["failure"] == "jam"
    tick = int(result.detections[0]["tick"])
    staging_ticks = result.phase_log[1][0] - 1  # ticks before the skill started
    assert max(peaks[: staging_ticks + tick]) < 0.8 * draw_f_break("glass_bottle", 2)


def test_gate_is_deterministic(tmp_path: Path) -> None:
    args = ["--task", "gear", "--episodes", "1", "--seed", "4", "--disturbance", "slip_tilt", "--recovery", "wiggle_search",
            "--step-cap-s", "6"]
    reports = []
    for name in ("a.json", "b.json"):
        assert gate_main([*args, "--json", str(tmp_path / name)]) == 0
        reports.append(json.loads((tmp_path / name).read_text()))
    assert reports[0]["episodes"] == reports[1]["episodes"]
    rec = reports[0]["episodes"][0]
    for key in ("seed", "seated", "broken", "timed_out", "attempts", "peak_contact_n", "peak_command_n",
                "overshoot_n", "final_tilt_deg", "decisions"):
        assert key in rec
    totals = reports[0]["totals"]
    for key in ("episodes", "success", "seated", "breaks", "timeouts", "over_budget", "peak_contact_n", "wall_s", "ticks_per_s"):
        assert key in totals
    assert set(totals["peak_contact_n"]) == {"mean", "p95", "max"}
    assert reports[0]["config"]["policy_note"].startswith("registered learned policy")  # the default
    assert reports[0]["config"]["machine"]["torch_cpu_capability"]  # episodes differ by CPU (findings-skill 16)
    assert gate_main([*args, "--policy", "expert", "--json", str(tmp_path / "expert.json")]) == 0
    assert "training-only" in json.loads((tmp_path / "expert.json").read_text())["config"]["policy_note"]


def test_gate_rejects_bad_options(capsys: object) -> None:
    assert gate_main(["--recovery", "press_harder_please"]) == 2
    assert gate_main(["--task", "gear", "--disturbance", "rim_wedge"]) == 2
    assert gate_main(["--policy", "ckpt.pt"]) == 2


def test_kill_switch_is_off_by_default_and_backs_off_when_on() -> None:
    world = World(default_config("bottle", "franka_hand", "glass_bottle", disturbance="aim_error"))
    off = run_episode(world, 5, 8.8, fixed_decision("abort"), SHORT)
    on = run_episode(world, 5, 8.8, fixed_decision("abort"), EpisodeSettings(step_cap_s=12.0, kill_switch_fraction=0.5))
    assert off.kill_switch_ticks == 0
    assert on.kill_switch_ticks > 0


class _Slow:
    """A pending decision that arrives after ``polls`` polls (or never)."""

    def __init__(self, action: str | None, polls: int) -> None:
        self.action, self.left = action, polls

    def poll(self):
        from forgeplus_control.episode import RecoveryDecision

        self.left -= 1
        return RecoveryDecision(self.action, {}, source="slow") if self.action and self.left <= 0 else None


def test_a_pending_decision_in_lockstep_stops_the_clock() -> None:
    cfg = default_config("gear", "franka_hand", disturbance="slip", slip_mode="hand_set_tilt")
    settings = EpisodeSettings(step_cap_s=6.0, k_max=1)
    now = run_episode(World(cfg), 0, 10.0, fixed_decision("wiggle_search"), settings)
    later = run_episode(World(cfg), 0, 10.0, lambda req: _Slow("wiggle_search", 200), settings)
    assert later.ticks == now.ticks and later.peak_contact_n == now.peak_contact_n  # same episode
    held = [later.phase_log[i + 1][0] - later.phase_log[i][0] for i in range(len(later.phase_log) - 1)
            if later.phase_log[i][1] == "await_decision"]
    assert held == [1]  # one hold tick, as with an immediate answer
    assert [d["action"] for d in later.decisions] == ["wiggle_search"]


def test_a_decision_that_never_comes_becomes_the_safe_default() -> None:
    cfg = default_config("gear", "franka_hand", disturbance="slip", slip_mode="hand_set_tilt")
    waiting: list[int] = []
    world = World(cfg)
    world.tick_observers.append(lambda w: waiting.append(1))
    settings = EpisodeSettings(step_cap_s=6.0, k_max=1, decision_timeout_s=0.3, clock="realtime")
    result = run_episode(world, 0, 10.0, lambda req: _Slow(None, 0), settings)
    decision = result.decisions[0]
    assert decision["action"] == "retract_and_reapproach" and decision["source"] == "timeout"
    assert decision["f_max_n"] == 10.0 and result.peak_command_n <= 10.0 + 1e-9
    log = result.phase_log
    held = [log[i + 1][0] - log[i][0] for i in range(len(log) - 1) if log[i][1] == "await_decision"]
    assert held and held[0] > 5  # the arm held under the clamp, tick after tick, while it waited
