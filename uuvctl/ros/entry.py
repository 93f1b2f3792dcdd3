"""The node executables of a ROS 2 install (``ros2 run uuvctl controller``,
the launch files' nodes; ``setup.py`` installs them to ``lib/uuvctl``).

This module imports nothing heavy, so that a SIGINT that arrives while a node
is still importing or starting (a launch ending because another node failed,
Ctrl-C during start-up) ends it quietly with exit code 130, not with a
traceback that hides the reason the launch ended."""

import importlib

SIGINT_EXIT = 130  # 128 + SIGINT, as a shell reports it


def _node(module: str):
    def main() -> int:
        try:
            return importlib.import_module(module).main()
        except KeyboardInterrupt:
            return SIGINT_EXIT

    main.__doc__ = f"``{module}.main`` without a traceback on an early SIGINT."
    return main


controller = _node("uuvctl.ros.controller_node")
simulator = _node("uuvctl.ros.simulator_node")
ardusub = _node("uuvctl.ros.ardusub_node")
guidance = _node("uuvctl.ros.guidance_node")
