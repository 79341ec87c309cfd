"""The fast nodes composed in one process: sim, control and evaluator (the LLM apart), the
sweep's bulk runner (here, above the nodes it composes: docs/ARCHITECTURE.md).

The three are the same node classes as in the split graph, on one executor. The control
and sim nodes share one world (:class:`~forgeplus_sim.transport.lockstep.SharedWorldLink`), as
composed C++ nodes share memory: the control node's ticks integrate it here, no lockstep
round trip. Their topics travel as intra-process communication would carry them
(:class:`~forgeplus_sim.transport.intra.IntraProcessBus`): straight to the co-located evaluator,
and out on DDS whenever a subscriber outside the process is matched. The supervisor stays in
its own process and is reached over its services.
Parameters are the union of the three nodes' (``task``, ``gripper``, ... ``out_dir``).

    .venv/bin/python -m forgeplus_eval.composed --ros-args -p task:=gear -p out_dir:=results/run1
"""
from __future__ import annotations

import sys

from rclpy.node import Node

from forgeplus_control.control_node import ControlNode, close_control
from forgeplus_sim.errors import ForgeplusError
from forgeplus_sim.sim_node import SimNode
from forgeplus_sim.transport.intra import IntraProcessBus
from forgeplus_sim.transport.lockstep import SharedWorldLink
from forgeplus_sim.transport.node_main import Composes, run_node

from .evaluator_node import EvaluatorNode, close_open_episode

__all__ = ["FastNodes", "main"]


class FastNodes(Node, Composes):
    """The composed process's nodes. It is a node itself (``fast``, with nothing of its
    own) so that the shared life cycle of :func:`~forgeplus_sim.transport.node_main.run_node` runs
    it with its ``members`` on the same executor."""

    def __init__(self) -> None:
        super().__init__("fast")
        bus = IntraProcessBus()
        self.sim = SimNode(bus)
        self.evaluator = EvaluatorNode(bus)
        self.control = ControlNode(link=lambda io: SharedWorldLink(io, self.sim), bus=bus)
        self.members: list[Node] = [self.sim, self.evaluator, self.control]

    def close(self) -> None:
        close_control(self.control)
        close_open_episode(self.evaluator)


def main(argv: list[str] | None = None) -> int:
    return run_node(FastNodes, argv, refused=(ForgeplusError,), on_exit=FastNodes.close)  # type: ignore[arg-type]


if __name__ == "__main__":
    sys.exit(main())
