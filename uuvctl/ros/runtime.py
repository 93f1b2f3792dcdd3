"""Process plumbing shared by the uuvctl nodes."""

from __future__ import annotations

import sys
from typing import Callable

import rclpy
import rclpy.executors


def spin(*nodes) -> None:
    """Spin on one thread, so that ticks and parameter changes never interleave."""
    executor = rclpy.executors.SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        executor.shutdown()


def run(make_node: Callable[[], object], args: list[str] | None, name: str) -> int:
    """Init rclpy, build the node, spin until SIGINT/SIGTERM. A node that
    refuses its parameters (ValueError) exits with code 2 and the reason."""
    rclpy.init(args=args if args is not None else sys.argv)
    try:
        try:
            node = make_node()
        except (ValueError, TypeError) as exc:
            print(f"{name}: invalid parameter {exc}", file=sys.stderr)
            return 2
        spin(node)
        node.destroy_node()
    finally:
        if rclpy.ok():
            rclpy.shutdown()
    return 0
