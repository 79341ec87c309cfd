"""The life cycle every forgeplus node shares: init, build, spin until SIGINT/SIGTERM, shut down."""
from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

__all__ = ["run_node"]


def run_node(build: Callable[[], Node], argv: list[str] | None = None, *, refused: tuple[type[Exception], ...] = (),
             executor: Callable[[], Executor] = SingleThreadedExecutor,
             on_exit: Callable[[Node], None] | None = None) -> int:
    """Run the node ``build`` makes; 2 (with the reason on stderr) if it raises one of ``refused``."""
    rclpy.init(args=argv if argv is not None else sys.argv)
    try:
        node = build()
    except refused as err:
        print(f"error: {err}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    ex = executor()
    ex.add_node(node)
    try:
        ex.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if on_exit is not None:
            on_exit(node)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
