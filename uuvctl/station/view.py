"""The live view's Foxglove side (foxglove-sdk), without ROS: channels that
carry a vehicle's ROS 2 messages as they are (CDR with their ``ros2msg``
schemas, which the Foxglove app decodes and plots), a pilot status table,
and a 3D scene (foxglove.SceneUpdate) drawn from the odometry and the held
setpoint:

- ``<ns>/scene``: the vehicle as a box of its profile's ``dimensions`` with
  a heading arrow along body x, the setpoint as a translucent ghost of the
  same box, the path flown as a line trail, and the guidance node's planned
  path (``guidance/path``) as a line of its own;
- ``/tf`` (foxglove.FrameTransforms): ``map`` (z up, the 3D panel's display
  frame) to the odometry's world frame (NED: a half turn about the
  north-east diagonal; ENU: identity), and the world frame to the body, named
  as the odometry's ``child_frame_id`` names it (the nodes' ``rov1/base_link``:
  :func:`uuvctl.core.frames.body_frame_id`), so the odometry and ``/tf`` join
  into one body;
- ``<ns>/pilot``: the controller's status as a JSON table (armed, mode,
  freshness, overrides).

:class:`VehicleChannels` takes serialized messages (live from rclpy, or from a bag) and
logs them; :func:`play_bag` plays a rosbag2 bag through it under the Foxglove
app's playback controls.
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import numpy as np

from uuvctl.core import frames
from uuvctl.log.ros_types import typestore

#: Relative topic -> ROS 2 type, bridged when present.
TOPICS = {
    "odometry": "nav_msgs/msg/Odometry",
    "setpoint": "geometry_msgs/msg/Pose",
    "joy": "sensor_msgs/msg/Joy",
    "desired_wrench": "geometry_msgs/msg/Wrench",
    "controller/setpoint": "geometry_msgs/msg/PoseStamped",
    "controller/error": "std_msgs/msg/Float64MultiArray",
    "controller/status": "std_msgs/msg/String",
    "reference": "nav_msgs/msg/Odometry",
    "guidance/path": "nav_msgs/msg/Path",
    "guidance/status": "std_msgs/msg/String",
}
#: Topics published latched (transient local): a late subscriber gets the last one.
LATCHED = frozenset({"guidance/path"})
TRAIL_SPACING = 0.02  # m between trail points
TRAIL_POINTS = 5000  # the trail keeps the last this many points (100 m at the spacing)
SCENE_PERIOD = 0.05  # s: the scene is redrawn at most at 20 Hz
# The NED world seen from a z-up frame: x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned.
NED_IN_MAP = (0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0)  # (w, x, y, z)
STATUS_SCHEMA = {
    "type": "object",
    "properties": {k: {"type": t} for k, t in (
        ("armed", "boolean"), ("mode", "string"), ("closed_loop", "boolean"), ("state_fresh", "boolean"),
        ("joy_fresh", "boolean"), ("override", "string"), ("gain", "number"), ("logging_interval", "boolean"),
        ("events", "string"))},
}


def _quat(q_wxyz):
    import foxglove.messages as fm

    w, x, y, z = (float(v) for v in q_wxyz)
    return fm.Quaternion(x=x, y=y, z=z, w=w)


def _pose(position, q_wxyz):
    import foxglove.messages as fm

    return fm.Pose(position=fm.Vector3(x=float(position[0]), y=float(position[1]), z=float(position[2])),
                   orientation=_quat(q_wxyz))


def _stamp(t_ns: int):
    import foxglove.messages as fm

    return fm.Timestamp(sec=int(t_ns // 1_000_000_000), nsec=int(t_ns % 1_000_000_000))


class Trail:
    """The path: points at least TRAIL_SPACING apart, the last TRAIL_POINTS kept."""

    def __init__(self):
        self.points: list[tuple[float, float, float]] = []

    def add(self, p) -> None:
        p = tuple(float(v) for v in p)
        if not self.points or math.dist(p, self.points[-1]) >= TRAIL_SPACING:
            self.points.append(p)
            del self.points[:-TRAIL_POINTS]

    def clear(self) -> None:
        self.points.clear()


class VehicleChannels:
    """Foxglove channels for one vehicle namespace, fed with serialized ROS 2
    messages (:meth:`log`)."""

    def __init__(self, ns: str, dimensions, frame_convention: str = "ned", context=None):
        import foxglove
        from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

        self.ns = "/" + ns.strip("/") if ns.strip("/") else ""
        self.dims = [float(v) for v in dimensions]
        self.frames = frame_convention
        self.store = typestore()
        self.context = context
        kw = {"context": context} if context is not None else {}
        self.channels = {}
        for rel, type_name in TOPICS.items():
            schema = foxglove.Schema(name=type_name, encoding="ros2msg",
                                     data=self.store.generate_msgdef(type_name)[0].encode())
            self.channels[rel] = foxglove.Channel(f"{self.ns}/{rel}", schema=schema, message_encoding="cdr", **kw)
        self.scene_channel = SceneUpdateChannel(f"{self.ns}/scene", **kw)
        self.tf_channel = FrameTransformsChannel("/tf", **kw)
        self.status_channel = foxglove.Channel(f"{self.ns}/pilot", schema=STATUS_SCHEMA, message_encoding="json", **kw)
        self.trail = Trail()
        self.world = "world"
        self.body = frames.body_frame_id(frames.BODY_FRAME, ns)  # until an odometry names it
        self.vehicle = None  # (position, q) from the last odometry
        self.setpoint = None  # (position, q) held by the controller
        self.planned = None  # (frame, [positions]) of the guidance node's path
        self._last_scene = -math.inf
        self.lock = threading.Lock()

    def reset(self) -> None:
        """Forget the path and the poses (a seek in a bag)."""
        with self.lock:
            self.trail.clear()
            self.vehicle = self.setpoint = self.planned = None
            self._last_scene = -math.inf

    def log(self, rel: str, data: bytes, t_ns: int) -> None:
        """One serialized (CDR) message of topic ``rel`` at ``t_ns``."""
        channel = self.channels.get(rel)
        if channel is None:
            return
        channel.log(bytes(data), log_time=t_ns)
        try:
            if rel == "odometry":
                m = self.store.deserialize_cdr(bytes(data), TOPICS[rel])
                p, o = m.pose.pose.position, m.pose.pose.orientation
                x, q = (p.x, p.y, p.z), (o.w, o.x, o.y, o.z)
                norm = math.sqrt(sum(v * v for v in q)) if all(map(math.isfinite, (*x, *q))) else math.nan
                if 0.5 <= norm <= 2.0:  # the controller's own bounds on a quaternion; normalised
                    q = tuple(v / norm for v in q)
                    with self.lock:
                        self.world = m.header.frame_id or "world"
                        self.body = m.child_frame_id or self.body
                        self.vehicle = (x, q)
                        self.trail.add(x)
                    self.scene(t_ns)
            elif rel == "controller/setpoint":
                m = self.store.deserialize_cdr(bytes(data), TOPICS[rel])
                p, o = m.pose.position, m.pose.orientation
                x, q = (p.x, p.y, p.z), (o.w, o.x, o.y, o.z)
                norm = math.sqrt(sum(v * v for v in q)) if all(map(math.isfinite, (*x, *q))) else math.nan
                if 0.5 <= norm <= 2.0:
                    with self.lock:
                        self.setpoint = (x, tuple(v / norm for v in q))
            elif rel == "guidance/path":
                m = self.store.deserialize_cdr(bytes(data), TOPICS[rel])
                points = [(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in m.poses]
                if all(math.isfinite(v) for p in points for v in p):  # a path with a NaN is not drawn
                    with self.lock:
                        self.planned = (m.header.frame_id or "world", points)
                    self.scene(t_ns, force=True)
            elif rel == "controller/status":
                status = json.loads(self.store.deserialize_cdr(bytes(data), TOPICS[rel]).data)
                if isinstance(status, dict):
                    row = {k: status[k] for k in STATUS_SCHEMA["properties"] if k in status}
                    for k in ("override", "events"):
                        if isinstance(row.get(k), list):
                            row[k] = ", ".join(map(str, row[k]))
                    self.status_channel.log(row, log_time=t_ns)
        except Exception:  # noqa: BLE001 - a malformed message is bridged as it is, never drawn
            pass

    def _body(self, x, q, box_rgba, arrow_rgba) -> dict:
        """The vehicle's box at pose (x, q), and its heading arrow along body x from the bow."""
        import foxglove.messages as fm

        L, W, H = self.dims
        bow = np.asarray(x, dtype=float) + _rotate(q, (L / 2, 0.0, 0.0))
        return {"cubes": [fm.CubePrimitive(pose=_pose(x, q), size=fm.Vector3(x=L, y=W, z=H),
                                           color=fm.Color(r=box_rgba[0], g=box_rgba[1], b=box_rgba[2],
                                                          a=box_rgba[3]))],
                "arrows": [fm.ArrowPrimitive(pose=_pose(bow, q), shaft_length=0.6 * L, shaft_diameter=0.04,
                                             head_length=0.15, head_diameter=0.1,
                                             color=fm.Color(r=arrow_rgba[0], g=arrow_rgba[1], b=arrow_rgba[2],
                                                            a=arrow_rgba[3]))]}

    def scene(self, t_ns: int, force: bool = False) -> None:
        """Redraw the scene and the transforms (at most every SCENE_PERIOD)."""
        import foxglove.messages as fm

        with self.lock:
            if self.vehicle is None or (not force and t_ns * 1e-9 - self._last_scene < SCENE_PERIOD):
                return
            self._last_scene = t_ns * 1e-9
            (x, q), setpoint, trail = self.vehicle, self.setpoint, list(self.trail.points)
            planned, body = self.planned, self.body
        stamp, world = _stamp(t_ns), self.world
        vehicle = self._body(x, q, (0.1, 0.35, 0.9, 0.9), (1.0, 0.6, 0.0, 1.0))
        entities = [fm.SceneEntity(timestamp=stamp, frame_id=world, id="vehicle", **vehicle)]
        if setpoint is not None:  # the ghost: the same box where the controller wants it
            ghost = self._body(*setpoint, (0.2, 0.9, 0.4, 0.3), (0.2, 0.9, 0.4, 0.5))
            entities.append(fm.SceneEntity(timestamp=stamp, frame_id=world, id="setpoint", **ghost))
        if len(trail) >= 2:
            line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.02,
                                    points=[fm.Point3(x=a, y=b, z=c) for a, b, c in trail],
                                    color=fm.Color(r=1.0, g=1.0, b=1.0, a=0.8), pose=_pose((0, 0, 0), (1, 0, 0, 0)))
            entities.append(fm.SceneEntity(timestamp=stamp, frame_id=world, id="trail", lines=[line]))
        if planned is not None and len(planned[1]) >= 2:
            line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.03,
                                    points=[fm.Point3(x=a, y=b, z=c) for a, b, c in planned[1]],
                                    color=fm.Color(r=1.0, g=0.85, b=0.1, a=0.9), pose=_pose((0, 0, 0), (1, 0, 0, 0)))
            entities.append(fm.SceneEntity(timestamp=stamp, frame_id=planned[0], id="planned", lines=[line]))
        self.scene_channel.log(fm.SceneUpdate(entities=entities), log_time=t_ns)
        ned = self.frames == "ned"
        self.tf_channel.log(fm.FrameTransforms(transforms=[
            fm.FrameTransform(timestamp=stamp, parent_frame_id="map", child_frame_id=world,
                              translation=fm.Vector3(), rotation=_quat(NED_IN_MAP if ned else (1, 0, 0, 0))),
            fm.FrameTransform(timestamp=stamp, parent_frame_id=world,
                              child_frame_id=body,
                              translation=fm.Vector3(x=float(x[0]), y=float(x[1]), z=float(x[2])),
                              rotation=_quat(q)),
        ]), log_time=t_ns)


def _rotate(q_wxyz, v) -> np.ndarray:
    from uuvctl.base import quaternion as quat

    return quat.R(np.asarray(q_wxyz, dtype=float)) @ np.asarray(v, dtype=float)


def bag_namespaces(bag: Path) -> dict[str, dict[str, object]]:
    """ns -> {relative topic: connection} for the bridged topics in a bag."""
    from rosbags.rosbag2 import Reader

    found: dict[str, dict[str, object]] = {}
    with Reader(bag) as reader:
        for c in reader.connections:
            for rel in sorted(TOPICS, key=len, reverse=True):
                if c.topic == f"/{rel}" or c.topic.endswith(f"/{rel}"):
                    ns = c.topic[: -len(rel) - 1]
                    found.setdefault(ns, {}).setdefault(rel, c)
                    break
    return found


class Playback:
    """Plays a bag's messages through bridges, on the bag's time, under the
    Foxglove app's play / pause / speed / seek (a ServerListener). Playing
    starts with the first subscription, once the client's subscriptions have
    settled: a client subscribes channel by channel as they are advertised,
    and a loaded machine spreads those over more than a message period."""

    #: s without a new subscription before the bag's first message goes out
    SETTLE = 0.5

    def __init__(self, bag: Path, bridges: dict, speed: float = 1.0):
        from rosbags.rosbag2 import Reader

        self.bag, self.bridges = bag, bridges
        with Reader(bag) as r:
            self.start, self.end = r.start_time, r.end_time
        self.speed = speed
        self.playing = False  # until the first subscription: a viewer sees the bag from its start
        self.started = False
        self.last_subscribe = 0.0  # monotonic time of the latest subscription
        self.sent_any = False
        self.seek_to: int | None = None
        self.current = self.start
        self.cond = threading.Condition()
        self.server = None
        self.stop = threading.Event()

    # ServerListener ----------------------------------------------------------------
    def on_subscribe(self, client, channel):
        with self.cond:
            self.last_subscribe = time.monotonic()
            if not self.started:
                self.started = self.playing = True
                self.cond.notify_all()
                self._broadcast_state()

    def on_playback_control_request(self, request):
        from foxglove.websocket import PlaybackCommand, PlaybackState

        with self.cond:
            self.playing = request.playback_command == PlaybackCommand.Play
            if request.playback_speed and request.playback_speed > 0:
                self.speed = float(request.playback_speed)
            did_seek = request.seek_time is not None
            if did_seek:
                self.seek_to = int(min(max(request.seek_time, self.start), self.end))
                self.current = self.seek_to
            self.cond.notify_all()
            return PlaybackState(status=self._status(), current_time=int(self.current),
                                 playback_speed=self.speed, did_seek=did_seek, request_id=request.request_id)

    def _settling(self) -> bool:
        return not self.sent_any and time.monotonic() - self.last_subscribe < self.SETTLE

    def _status(self):
        from foxglove.websocket import PlaybackStatus

        if self.current >= self.end:
            return PlaybackStatus.Ended
        return PlaybackStatus.Playing if self.playing else PlaybackStatus.Paused

    def _broadcast_state(self):
        from foxglove.websocket import PlaybackState

        if self.server is not None:
            self.server.broadcast_playback_state(PlaybackState(
                status=self._status(), current_time=int(self.current), playback_speed=self.speed,
                did_seek=False, request_id=None))

    def run(self) -> None:
        """Play until the end of the bag (then wait for a seek) or ``stop``."""
        from rosbags.rosbag2 import Reader

        conns = {c.id: (ns, rel) for ns, topics in self.bridges.items() for rel, c in topics[1].items()}
        with Reader(self.bag) as reader:
            wanted = [c for c in reader.connections if c.id in conns]
            while not self.stop.is_set():
                with self.cond:
                    start, self.seek_to = (self.seek_to if self.seek_to is not None else self.current), None
                for bridge, _ in self.bridges.values():
                    bridge.reset()
                wall0, bag0 = time.monotonic(), start
                interrupted = False
                for conn, t_ns, data in reader.messages(wanted, start=start):
                    with self.cond:
                        while not self.stop.is_set() and self.seek_to is None and (not self.playing
                                                                                    or self._settling()):
                            self.cond.wait(0.1)
                            wall0, bag0 = time.monotonic(), self.current
                        if self.stop.is_set() or self.seek_to is not None:
                            interrupted = True
                            break
                        speed = self.speed
                    delay = (t_ns - bag0) / speed * 1e-9 - (time.monotonic() - wall0)
                    if delay > 0:
                        with self.cond:
                            self.cond.wait(delay)
                            if self.seek_to is not None or self.stop.is_set():
                                interrupted = True
                                break
                    ns, rel = conns[conn.id]
                    self.bridges[ns][0].log(rel, data, t_ns)
                    self.current, self.sent_any = t_ns, True
                    if self.server is not None:
                        self.server.broadcast_time(int(t_ns))
                if not interrupted:
                    self.current = self.end
                    self._broadcast_state()
                    with self.cond:  # at the end: wait for a seek (or stop)
                        while not self.stop.is_set() and self.seek_to is None:
                            self.cond.wait(0.2)
