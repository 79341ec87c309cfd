"""The recovery baselines on the graph, served by the supervisor node and labelled: the
seeded vision proxy decides as it does in the in-process gate, and press_harder raises
F_max only in the cell that allows it (and is refused anywhere else)."""
from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from forgeplus_bringup.config import GraphConfig  # noqa: E402
from forgeplus_bringup.graph import Graph  # noqa: E402
from forgeplus_control.episode import EpisodeSettings, run_episode  # noqa: E402
from forgeplus_llm.baselines import PRESS_HARDER_FACTOR, make_baseline  # noqa: E402
from forgeplus_llm.hook import selector_hook  # noqa: E402
from forgeplus_sim import World, default_config  # noqa: E402

pytestmark = pytest.mark.xdist_group("ros_graph")


def test_vision_proxy_on_the_graph_draws_as_in_process(tmp_path: Path):
    settings = EpisodeSettings(k_max=3, step_cap_s=20.0)
    config = GraphConfig(policy="expert", disturbance="slip_tilt", recovery="supervisor", backend="vision_proxy", k_max=3,
                         step_cap_s=20.0,
                         out_dir=str(tmp_path / "run"))
    with Graph(config) as graph:
        results = [graph.run_episode(seed)["control"] for seed in (0, 1)]
    for seed, remote in zip((0, 1), results):
        hook = selector_hook(make_baseline("vision_proxy", seed), "gear", settings.k_max)
        local = run_episode(World(default_config("gear", "franka_hand", disturbance="slip_tilt")), seed, 10.0, hook, settings)
        assert [d["action"] for d in remote["decisions"]] == [d["action"] for d in local.decisions]
        assert all(d["slow_layer"]["baseline"] and d["source"] == "baseline:vision_proxy" for d in remote["decisions"])
        assert remote["seated"] == local.seated and remote["peak_contact_n"] == local.peak_contact_n


@pytest.mark.parametrize("allowed", [True, False])
def test_press_harder_escalates_only_where_allowed(tmp_path: Path, allowed: bool):
    config = GraphConfig(policy="expert", disturbance="slip_tilt", recovery="supervisor", backend="press_harder", k_max=3,
                         step_cap_s=15.0, allow_force_escalation=allowed, out_dir=str(tmp_path / "run"))
    with Graph(config) as graph:
        control = graph.run_episode(seed=0)["control"]
    ceilings = [d["f_max_n"] for d in control["decisions"]]
    assert len(ceilings) == 3 and all(d["slow_layer"]["baseline"] for d in control["decisions"])
    if allowed:
        assert ceilings == pytest.approx([10.0 * PRESS_HARDER_FACTOR ** k for k in (1, 2, 3)])
        assert control["peak_command_n"] <= ceilings[-1] + 1e-9
    else:
        assert ceilings == [10.0, 10.0, 10.0]
        assert all(str(d["escalation"]).startswith("refused") for d in control["decisions"])
        assert control["peak_command_n"] <= 10.0 + 1e-9
