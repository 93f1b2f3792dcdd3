"""The node executables of a ROS 2 install (``ros2 run uuvctl controller``,
the launch files' nodes; ``setup.py`` installs them to ``lib/uuvctl``).

This module imports nothing heavy, so that a SIGINT that arrives while a node
is still importing or starting (a launch ending because another node failed,
Ctrl-C during start-up) ends it quietly with exit code 130, not with a
traceback that hides the reason the launch ended."""

import importlib
import os
import signal

SIGINT_EXIT = 130  # 128 + SIGINT, as a shell reports it


def _exit_quietly(signum, frame):
    # A KeyboardInterrupt raised in the middle of an import or a compile can
    # land in a weakref or finalizer callback, where Python prints it as
    # "Exception ignored" and goes on starting. Until the node spins (and
    # installs its own handlers) nothing has been recorded: leave at once.
    os._exit(SIGINT_EXIT)


_exit_quietly.startup_only = True  # runtime.spin does not restore it after spinning


def _node(module: str):
    def main() -> int:
        signal.signal(signal.SIGINT, _exit_quietly)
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
