"""A sweep is one typed request: the command line and the presets make the same value, it
stands for a command line that asks for it again, and counts, seeds and times are refused
where they are given, naming the option."""
from __future__ import annotations

from pathlib import Path

import pytest

from forgeplus_eval import presets
from forgeplus_eval.gate import main as gate_main
from forgeplus_eval.gate import parse_request
from forgeplus_eval.sweep import _parser, main, request_of
from forgeplus_eval.sweep_request import SweepRequest


def _request(argv: list[str]) -> SweepRequest:
    return request_of(_parser().parse_args(argv))


def test_a_request_and_its_command_line_ask_for_the_same_sweep(tmp_path: Path):
    asked = _request(["--gripper", "franka_hand", "robotiq_2f140", "--disturbance", "tilt", "stall",
                      "--recovery", "supervisor", "rules", "--step-cap-s", "29.6", "--episodes", "6", "--seed", "7200",
                      "--graph", "split", "--workers", "1", "--strict-backend", "--out", str(tmp_path / "s")])
    assert asked.gripper == ("franka_hand", "robotiq_2f140") and asked.step_cap_s == 29.6 and asked.strict_backend
    assert _request(asked.command()) == asked
    assert _request([]) == SweepRequest()  # the defaults are the command line's


def test_every_preset_group_is_a_request_its_command_line_asks_for_again():
    for preset in presets.PRESETS.values():
        for g in preset:
            if g.kind != "sweep":
                continue
            request = g.request("full", {"workers": 2, "seed": 7200}, Path("out") / g.name, "http://127.0.0.1:9/v1")
            assert request.episodes == g.count("full")
            assert _request(request.command()) == request, g.name


def test_quick_is_the_small_sweep():
    quick = _request(["--quick"])
    assert quick.quick and quick.episodes == 2 and quick.disturbance == ("none", "slip_tilt")


@pytest.mark.parametrize(("argv", "message"), [
    (["--episodes", "-3"], "argument --episodes: must be at least 1, got -3"),
    (["--seed", "-1"], "argument --seed: must be at least 0, got -1"),
    (["--workers", "0"], "argument --workers: must be at least 1, got 0"),
    (["--step-cap-s", "0"], "argument --step-cap-s: must be above 0, got 0"),
])
def test_the_sweep_refuses_a_count_seed_or_time_naming_the_option(argv: list[str], message: str,
                                                                  capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2 and message in capsys.readouterr().err


def test_the_gate_refuses_a_count_or_budget_naming_the_option(capsys: pytest.CaptureFixture[str]):
    assert gate_main(["--episodes", "0"]) == 2
    assert "--episodes: Input should be greater than or equal to 1" in capsys.readouterr().err
    assert gate_main(["--f-max", "500"]) == 2
    assert "--f-max: Input should be less than or equal to 120" in capsys.readouterr().err
    assert parse_request(["--episodes", "3", "--json", "r.json"]).record()["json"] == "r.json"
