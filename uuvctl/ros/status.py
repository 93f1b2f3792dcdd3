"""``uuvctl status``: what a running controller is doing, from its
``controller/status`` topic, for installs without ``ros2 topic echo``.

    uuvctl status [--follow] [--json] [--timeout S] [--ros-args -r __ns:=/rov1]

One line per status message: armed or not, the mode, whether the loop is
closed, the freshness of odometry and joystick, the sticks that override,
and the setpoint held. With ``--follow`` a line is printed when the status
changes, and an unchanged one at most once a second. Exit codes: 0, 3 when
no status arrives in time.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

HEARTBEAT_PERIOD = 1.0  # s: an unchanged status is printed again at most this often


def describe(status: dict) -> str:
    """One line for a pilot."""
    parts = ["ARMED" if status.get("armed") else "disarmed", status.get("mode", "?")]
    parts.append("closed loop" if status.get("closed_loop") else "open loop")
    parts.append("odometry " + ("fresh" if status.get("state_fresh") else "STALE"))
    parts.append("joy " + ("fresh" if status.get("joy_fresh") else "silent"))
    if "gain" in status:
        parts.append(f"stick gain {status['gain']:.0%}")
    if status.get("override"):
        parts.append("stick: " + ", ".join(status["override"]))
    sp = status.get("setpoint")
    if sp:
        parts.append("setpoint x " + ", ".join(f"{v:.2f}" for v in sp["position"])
                     + " q " + ", ".join(f"{v:.3f}" for v in sp["orientation_wxyz"]))
    if status.get("clock", "ros") not in ("ros", "sim"):
        parts.append(status["clock"].upper())  # use_sim_time with no /clock, or /clock stopped
    if status.get("wrench_publishers", 1) > 1:
        parts.append(f"{status['wrench_publishers']} WRENCH PUBLISHERS")
    if status.get("logging_interval"):
        parts.append("logging interval")
    if status.get("events"):
        parts.append("events: " + ", ".join(status["events"]))
    return " | ".join(parts)


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String

    from uuvctl.ros import runtime

    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = runtime.split_ros_args(argv)
    ap = argparse.ArgumentParser(prog="uuvctl status", description=__doc__.split("\n\n")[0],
                                 epilog=runtime.NAMESPACE_EPILOG)
    ap.add_argument("--follow", action="store_true", help="keep printing until Ctrl-C")
    ap.add_argument("--json", action="store_true", help="print the status JSON as it is published")
    ap.add_argument("--timeout", type=float, default=10.0, metavar="S",
                    help="how long to wait for the first status [%(default)s]")
    args = ap.parse_args(own)
    if not args.timeout > 0:
        ap.error("--timeout must be > 0")
    got = []
    last = {"line": None, "at": -math.inf}

    def on_status(msg):
        """Print a status that differs from the last one printed; an
        unchanged one at most every HEARTBEAT_PERIOD seconds, as a heartbeat."""
        try:
            status = json.loads(msg.data)
        except ValueError:
            return
        got.append(status)
        line = describe(status)
        now = time.monotonic()
        if line == last["line"] and now - last["at"] < HEARTBEAT_PERIOD:
            return
        last["line"], last["at"] = line, now
        print(msg.data if args.json else line, flush=True)

    with runtime.tool_node(["uuvctl status", *ros_args], "uuvctl_status") as node:
        node.create_subscription(String, "controller/status", on_status, QoSProfile(depth=10))
        end = time.monotonic() + args.timeout
        while not got and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        if not got:
            print(f"uuvctl status: no status on {node.resolve_topic_name('controller/status')} "
                  f"within {args.timeout:g} s", file=sys.stderr)
            return 3
        if args.follow:
            runtime.spin(node)
        return 0


if __name__ == "__main__":
    sys.exit(main())
