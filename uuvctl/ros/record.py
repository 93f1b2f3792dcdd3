"""``uuvctl record [topics...]``: a rosbag2 bag in MCAP format of the
controller's inputs and outputs, written with the rosbags library (pure
Python, no ROS install needed). ``ros2 bag play``, Foxglove and PlotJuggler
open it.

Messages are stored as the serialized CDR that arrived (no decode and
re-encode), stamped with the node's receive time (simulated time with
``use_sim_time``). Topic names are relative, so ``--ros-args -r
__ns:=/rov1`` records ``/rov1/...``. SIGINT or SIGTERM closes the bag.
A topic without a publisher is warned about; a recording of nothing
removes its empty bag and exits with code 3.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

SILENT_AFTER = 2.0  # s of discovery before a topic without publisher is warned about
DEFAULT_TOPICS = (
    "odometry", "joy", "setpoint", "desired_wrench",
    "controller/setpoint", "controller/error", "controller/status",
    "thrusters/thrust", "thrusters/pwm",
)
KNOWN_TYPES = {
    "odometry": "nav_msgs/msg/Odometry",
    "joy": "sensor_msgs/msg/Joy",
    "setpoint": "geometry_msgs/msg/Pose",
    "desired_wrench": "geometry_msgs/msg/Wrench",
    "controller/setpoint": "geometry_msgs/msg/PoseStamped",
    "controller/error": "std_msgs/msg/Float64MultiArray",
    "controller/status": "std_msgs/msg/String",
    "thrusters/thrust": "std_msgs/msg/Float64MultiArray",
    "thrusters/pwm": "std_msgs/msg/Float64MultiArray",
    "simulator/thrust": "std_msgs/msg/Float64MultiArray",
    "reference": "nav_msgs/msg/Odometry",
    "guidance/path": "nav_msgs/msg/Path",
    "guidance/status": "std_msgs/msg/String",
    "simulator/wrench": "geometry_msgs/msg/WrenchStamped",
    "/clock": "rosgraph_msgs/msg/Clock",
}


def known_type(topic: str) -> str | None:
    """The type of a uuvctl topic, also under a namespace ("/rov2/odometry");
    the longest name wins ("controller/setpoint" over "setpoint")."""
    for name in sorted(KNOWN_TYPES, key=len, reverse=True):
        if topic == name or (not name.startswith("/") and topic.endswith("/" + name)):
            return KNOWN_TYPES[name]
    return None


def message_class(type_name: str):
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class BagRecorder:
    def __init__(self, node, out: Path, topics, discover_s: float = 2.0):
        from rclpy.qos import QoSProfile
        from rosbags.rosbag2 import StoragePlugin, Writer

        from uuvctl.log.ros_types import typestore

        self.node = node
        self.typestore = typestore()
        self.writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.counts: dict[str, int] = {}
        qos = QoSProfile(depth=200)
        resolved = {t: node.resolve_topic_name(t) for t in topics}
        end = time.monotonic() + discover_s
        types = {}
        while True:
            graph = dict(node.get_topic_names_and_types())
            for short, full in resolved.items():
                if full in graph and graph[full]:
                    types[short] = graph[full][0]
                elif known_type(full):
                    types.setdefault(short, known_type(full))
            if len(types) == len(resolved) or time.monotonic() > end:
                break
            import rclpy

            rclpy.spin_once(node, timeout_sec=0.1)
        missing = sorted(set(resolved) - set(types))
        if missing:
            raise ValueError(f"unknown type for topic(s) {', '.join(missing)}: not published and not a "
                             f"uuvctl topic; start the publisher first")
        for short, type_name in types.items():
            full = resolved[short]
            conn = self.writer.add_connection(full, type_name, typestore=self.typestore)
            self.counts[full] = 0
            node.create_subscription(message_class(type_name), full,
                                     lambda data, conn=conn, full=full: self._write(conn, full, data),
                                     self._qos_for(full, qos), raw=True)

    def warn_silent(self) -> None:
        for topic in self.counts:
            if self.node.count_publishers(topic) == 0:
                print(f"uuvctl record: warning: {topic} has no publisher; is the namespace right?",
                      file=sys.stderr, flush=True)

    def _qos_for(self, topic: str, reliable):
        """Best effort where a publisher offers only that (as `joy` does), so
        that no publisher is incompatible; reliable otherwise. Transient
        local where every publisher latches (``guidance/path``), so that
        what was sent before the recording began is in the bag too."""
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        infos = self.node.get_publishers_info_by_topic(topic)
        if topic.endswith("/joy") or any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
            return QoSProfile(depth=reliable.depth, reliability=ReliabilityPolicy.BEST_EFFORT)
        if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos):
            return QoSProfile(depth=reliable.depth, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        return reliable

    def _write(self, conn, topic: str, data: bytes) -> None:
        self.writer.write(conn, self.node.get_clock().now().nanoseconds, data)
        self.counts[topic] += 1

    def close(self) -> None:
        self.writer.close()


def main(argv: list[str] | None = None) -> int:
    import threading

    from uuvctl.ros import runtime
    from uuvctl.ros.runtime import spin, split_ros_args, tool_node

    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    ap = argparse.ArgumentParser(prog="uuvctl record", description=__doc__.split("\n\n")[0],
                                 epilog=runtime.NAMESPACE_EPILOG)
    ap.add_argument("topics", nargs="*", help=f"topics to record [{' '.join(DEFAULT_TOPICS)}]")
    ap.add_argument("--out", type=Path, help="bag directory to create [bags/<timestamp>]")
    ap.add_argument("--duration", type=float, help="stop after this many seconds (wall clock)")
    args = ap.parse_args(own)
    out = args.out or Path("bags") / time.strftime("%Y%m%d-%H%M%S")
    if out.exists():
        ap.error(f"--out: {out} exists; a bag needs a new directory")
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = None
    try:
        # The node goes before the writer closes: no callbacks into a closed bag.
        with tool_node(["uuvctl record"] + ros_args, "recorder") as node:
            try:
                rec = BagRecorder(node, out, args.topics or list(DEFAULT_TOPICS))
            except ValueError as exc:
                print(f"uuvctl record: {exc}", file=sys.stderr)
                return 2
            print(f"recording {', '.join(rec.counts)} to {out}", flush=True)
            # After a discovery period (while recording): warn of topics nobody publishes.
            warn_timer = node.create_timer(SILENT_AFTER, lambda: (warn_timer.cancel(), rec.warn_silent()))
            stop = threading.Event()
            if args.duration:
                node.create_timer(args.duration, stop.set)
            spin(node, stop=stop)
    finally:
        if rec is not None:
            rec.close()
            print("recorded " + ", ".join(f"{t}: {n}" for t, n in rec.counts.items()), flush=True)
    if rec is not None and not any(rec.counts.values()):
        import shutil

        shutil.rmtree(out, ignore_errors=True)  # an empty bag is no recording: leave nothing behind
        print(f"uuvctl record: recorded nothing: no message arrived on {', '.join(rec.counts)}; "
              f"no bag was left at {out}", file=sys.stderr)
        return 3
    return 0
