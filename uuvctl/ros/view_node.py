"""``uuvctl view``: a live view of a vehicle in the Foxglove app, without a
ROS install: a Foxglove WebSocket server (foxglove-sdk, ``ws://HOST:8765``)
that bridges the vehicle's topics and draws a 3D scene (the channels are
described in :mod:`uuvctl.station.view`). Open it in Foxglove with "Open
connection" -> Foxglove WebSocket, and import the layout
``config/foxglove_layout.json``.

    uuvctl view [--port 8765] [--host 127.0.0.1] [--ros-args -r __ns:=/rov1]
    uuvctl view BAG [--speed 1.0]     # a recorded bag, with playback controls

Live, the topics are the node's (relative names: use ``-r __ns:=/rov1``).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

from uuvctl.station import view as fv


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="uuvctl view", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", nargs="?", type=Path, help="a rosbag2 bag (directory or .mcap) to play instead of live")
    ap.add_argument("--port", type=int, default=8765, help="WebSocket port [%(default)s]; 0 picks a free one")
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on [%(default)s]; 0.0.0.0 for any")
    ap.add_argument("--vehicle", default="bluerov2_heavy", help="profile whose dimensions are drawn [%(default)s]")
    ap.add_argument("--frames", choices=("ned", "enu"), default="ned", help="frame convention of the topics [ned]")
    ap.add_argument("--speed", type=float, default=1.0, help="bag playback speed [%(default)s]")
    ap.add_argument("--layout", type=Path, metavar="FILE",
                    help="write the Foxglove layout for the namespace (-r __ns:=...) to FILE and exit")
    args = ap.parse_args(argv)
    if not 0 <= args.port <= 65535:
        ap.error("--port must be in 0..65535")
    if not args.speed > 0:
        ap.error("--speed must be > 0")
    from uuvctl.model.vehicle import ProfileError, load_vehicle

    try:
        v = load_vehicle(args.vehicle)
    except ProfileError as exc:
        ap.error(f"--vehicle: {exc}")
    if v.dimensions is None:
        ap.error(f"--vehicle: profile {v.name} has no 'dimensions' to draw")
    args.dimensions = v.dimensions
    if args.bag is not None and not args.bag.exists():
        ap.error(f"no such bag: {args.bag}")
    return ap, args


class SdkLogThrottle:
    """A logging filter for the Foxglove SDK's messages: one line per kind
    (the message with its numbers blanked) per ``period`` seconds, then a
    count of those left out. One 14 MB subscribe message of unknown
    channels wrote a line per channel: 400,000 lines."""

    def __init__(self, period: float = 2.0):
        import re

        self.period, self._digits = period, re.compile(r"\d+")
        self._last: dict[str, float] = {}
        self._dropped: dict[str, int] = {}

    def filter(self, record) -> bool:
        kind = self._digits.sub("#", str(record.msg))[:120]
        now = time.monotonic()
        if now - self._last.get(kind, -1e9) < self.period:
            self._dropped[kind] = self._dropped.get(kind, 0) + 1
            return False
        self._last[kind] = now
        dropped = self._dropped.pop(kind, 0)
        if dropped:
            record.msg = f"{record.msg} (and {dropped} like it in the last {self.period:g} s)"
        return True


def _quiet_sdk_logging() -> None:
    """The SDK logs through Python's logging; give it a handler that
    throttles, before it would make its own."""
    import logging

    handler = logging.StreamHandler(sys.stderr)
    handler.addFilter(SdkLogThrottle())
    logging.basicConfig(level=logging.WARNING, format="%(message)s", handlers=[handler])


def _start_server(args, **kw):
    import foxglove

    _quiet_sdk_logging()
    try:
        server = foxglove.start_server(name="uuvctl", host=args.host, port=args.port, **kw)
    except Exception as exc:  # noqa: BLE001 - the SDK raises its own error type for a busy port
        print(f"uuvctl view: cannot listen on {args.host}:{args.port}: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    print(f"uuvctl view: Foxglove WebSocket on ws://{args.host}:{server.port} "
          f"(Foxglove: Open connection -> Foxglove WebSocket; layout config/foxglove_layout.json)", flush=True)
    return server


def _wait_for_signal(stop: threading.Event) -> None:
    import signal

    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while not stop.wait(0.2):
            pass
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def play(args) -> int:
    from foxglove import Capability

    try:
        found = fv.bag_namespaces(args.bag)
    except Exception as exc:  # noqa: BLE001 - rosbags raises several kinds for a bad bag
        print(f"uuvctl view: cannot read {args.bag}: {exc}", file=sys.stderr)
        return 1
    if not found:
        print(f"uuvctl view: {args.bag} has none of the topics {', '.join(fv.TOPICS)}", file=sys.stderr)
        return 1
    bridges = {ns: (fv.VehicleChannels(ns, args.dimensions, args.frames), topics) for ns, topics in found.items()}
    playback = fv.Playback(args.bag, bridges, args.speed)
    server = _start_server(args, capabilities=[Capability.PlaybackControl, Capability.Time],
                           server_listener=playback, playback_time_range=(playback.start, playback.end))
    playback.server = server
    print(f"playing {args.bag}: {', '.join(ns or '/' for ns in found)}, "
          f"{(playback.end - playback.start) * 1e-9:.1f} s", flush=True)
    thread = threading.Thread(target=playback.run, daemon=True)
    thread.start()
    _wait_for_signal(playback.stop)
    playback.stop.set()
    with playback.cond:
        playback.cond.notify_all()
    thread.join(timeout=2)
    server.stop()
    return 0


def live(args, ros_args) -> int:
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    from uuvctl.ros import runtime
    from uuvctl.ros.record import message_class

    runtime.init(["uuvctl view", *ros_args])
    try:
        node = Node("view")
        bridge = fv.VehicleChannels(node.get_namespace(), args.dimensions, args.frames)
        server = _start_server(args)
        # Best effort matches reliable and best-effort publishers alike; a
        # latched topic needs reliable, transient-local to get what was sent
        # before the view started.
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for rel, type_name in fv.TOPICS.items():
            node.create_subscription(message_class(type_name), rel,
                                     lambda data, rel=rel: bridge.log(rel, data, time.time_ns()),
                                     latched if rel in fv.LATCHED else qos_profile_sensor_data, raw=True)
        runtime.spin(node)
        server.stop()
        node.destroy_node()
    finally:
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def write_layout(path: Path, ros_args) -> int:
    from uuvctl.station.layout import pilot_layout

    ns = next((a.split(":=", 1)[1] for a in ros_args if a.startswith("__ns:=")), "/rov1")
    try:
        path.write_text(pilot_layout(ns) + "\n")
    except OSError as exc:
        print(f"uuvctl view: cannot write {path}: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {path} (the layout for {ns})")
    return 0


def main(argv: list[str] | None = None) -> int:
    from uuvctl.ros import runtime

    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = runtime.split_ros_args(argv)
    _, args = parse_args(own)
    if args.layout is not None:
        return write_layout(args.layout, ros_args)
    return play(args) if args.bag is not None else live(args, ros_args)


if __name__ == "__main__":
    sys.exit(main())
