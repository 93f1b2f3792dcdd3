"""``uuvctl view``: the live Foxglove view, checked with a client speaking
the Foxglove WebSocket protocol: the channels are advertised, the odometry
that arrives is what the simulator published, and the 3D scene's vehicle
follows it; a bag is played back with its own poses and times."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets")
pytest.importorskip("google.protobuf")

from foxglove_client import Client  # noqa: E402


class ViewProcess:
    def __init__(self, tmp_path, args):
        self.log_path = tmp_path / "view.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen([sys.executable, "-m", "uuvctl.cli", "view", "--port", "0", *args],
                                     stdout=self._log, stderr=subprocess.STDOUT)

    def url(self, timeout=20.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = re.search(r"ws://[\d.]+:(\d+)", self.log_path.read_text())
            if m:
                return f"ws://127.0.0.1:{m.group(1)}"
            assert self.proc.poll() is None, self.log_path.read_text()
            time.sleep(0.1)
        raise AssertionError(f"the view did not start:\n{self.log_path.read_text()}")

    def stop(self):
        from ros_harness import stop_process

        stop_process(self.proc)
        self._log.close()
        return self.proc.returncode


def _yaw(q_wxyz) -> float:
    w, x, y, z = q_wxyz
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def test_live_view_bridges_the_simulator(ros_node, tmp_path):
    """The simulator's odometry through the view, unchanged; the scene's
    vehicle follows it; and the odometry's child frame, ``/tf``'s body and
    the layout's followed frame are one name, the vehicle's in its namespace."""
    import json

    from geometry_msgs.msg import PoseStamped, Wrench
    from nav_msgs.msg import Odometry
    from ros_harness import NodeProcess, unique_ns

    ns = unique_ns("view")
    sim = NodeProcess("simulator", tmp_path, ns, {"wait_for_controller": False, "rate": 50.0})
    view = ViewProcess(tmp_path, ["--ros-args", "-r", f"__ns:={ns}"])
    client = None
    try:
        published: dict[tuple[int, int], tuple] = {}
        heard_from: list[int] = []  # wall time (ns) of the first odometry heard here

        def on_odom(m):
            heard_from[:] = heard_from or [time.time_ns()]
            p, o = m.pose.pose.position, m.pose.pose.orientation
            published[(m.header.stamp.sec, m.header.stamp.nanosec)] = ((p.x, p.y, p.z), (o.w, o.x, o.y, o.z))

        sub = ros_node.create_subscription(Odometry, f"{ns}/odometry", on_odom, 50)
        wrench_pub = ros_node.create_publisher(Wrench, f"{ns}/desired_wrench", 10)
        setpoint_pub = ros_node.create_publisher(PoseStamped, f"{ns}/controller/setpoint", 10)
        client = Client(view.url(), (f"{ns}/odometry", f"{ns}/scene", "/tf"))

        def spin(seconds):
            import rclpy

            end = time.monotonic() + seconds
            while time.monotonic() < end:
                rclpy.spin_once(ros_node, timeout_sec=0.01)

        wanted = {f"{ns}/{t}" for t in ("odometry", "desired_wrench", "controller/setpoint", "controller/status",
                                        "joy", "scene", "pilot")} | {"/tf"}
        assert client.wait(lambda: wanted <= set(client.channels), 20, spin), sorted(client.channels)
        assert client.subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
        assert client.channels[f"{ns}/odometry"]["schemaName"] == "nav_msgs/msg/Odometry"
        assert client.channels[f"{ns}/scene"]["schemaName"] == "foxglove.SceneUpdate"

        # The setpoint ghost, and a yaw torque that turns the simulated vehicle.
        sp = PoseStamped()
        sp.header.frame_id = "world"
        sp.pose.position.x, sp.pose.position.z = 1.0, 0.5
        sp.pose.orientation.w, sp.pose.orientation.z = math.cos(0.4), math.sin(0.4)
        w = Wrench()
        w.torque.z = 3.0
        got_odom = client.received[f"{ns}/odometry"]
        got_scene = client.received[f"{ns}/scene"]

        def drawn_yaws():
            """The heading of each scene drawn after the first odometry, once both flow."""
            if not (published and heard_from and len(got_odom) > 50):
                return []
            yaws = []
            for t, update in list(got_scene):
                cube = next((e.cubes[0] for e in update.entities if e.id == "vehicle" and e.cubes), None)
                if t > heard_from[0] + 200_000_000 and cube is not None:
                    o = cube.pose.orientation
                    yaws.append(_yaw((o.w, o.x, o.y, o.z)))
            return yaws

        # Until the view has drawn the turn (the simulator may take a while
        # to start, and turns slower than real time on a loaded machine).
        end = time.monotonic() + 60.0
        while time.monotonic() < end:
            wrench_pub.publish(w)
            setpoint_pub.publish(sp)
            spin(0.05)
            yaws = drawn_yaws()
            heard_both = sum((m.header.stamp.sec, m.header.stamp.nanosec) in published for _, m in list(got_odom))
            drawn_ids = {e.id for e in got_scene[-1][1].entities} if got_scene else set()
            # The ghost too (the view's setpoint subscription may match late on a loaded machine), and
            # the trail, drawn once the vehicle has moved two trail spacings.
            if (len(yaws) > 10 and max(yaws) - min(yaws) > math.radians(10) and heard_both > 50
                    and {"setpoint", "trail"} <= drawn_ids):
                break
        assert len(got_odom) > 50 and len(got_scene) > 10, (len(got_odom), len(got_scene))

        # Every odometry the view sent while the test listened too is one
        # the simulator published, unchanged.
        first, last_key = min(published), max(published)
        matched, unheard = 0, []
        for _, m in got_odom:
            key = (m.header.stamp.sec, m.header.stamp.nanosec)
            if first <= key <= last_key:
                if key not in published:  # this test's own subscription missed it (a loaded machine)
                    unheard.append(key)
                    continue
                p, o = m.pose.pose.position, m.pose.pose.orientation
                assert ((p.x, p.y, p.z), (o.w, o.x, o.y, o.z)) == published[key]
                matched += 1
        assert matched > 50
        assert len(unheard) <= max(2, 0.05 * matched), unheard  # a stray drop, not a stream of its own

        # The scene's vehicle box sits at a published pose and follows the turn.
        poses = list(published.values())
        yaws = []
        drawn = [(t, u) for t, u in got_scene if t > heard_from[0] + 200_000_000]
        assert len(drawn) > 10
        for _, update in drawn:
            ents = {e.id: e for e in update.entities}
            cube = ents["vehicle"].cubes[0]
            x = (cube.pose.position.x, cube.pose.position.y, cube.pose.position.z)
            q = (cube.pose.orientation.w, cube.pose.orientation.x, cube.pose.orientation.y, cube.pose.orientation.z)
            assert min(np.linalg.norm(np.subtract(x, px)) + np.linalg.norm(np.subtract(q, pq))
                       for px, pq in poses) < 1e-9
            assert (cube.size.x, cube.size.y, cube.size.z) == pytest.approx((0.457, 0.575, 0.254))
            yaws.append(_yaw(q))
        assert max(yaws) - min(yaws) > math.radians(10), np.degrees(yaws)
        assert np.all(np.diff(np.unwrap(yaws)) >= -1e-6), "the drawn heading goes back and forth"
        last = {e.id: e for e in got_scene[-1][1].entities}
        ghost = last["setpoint"].cubes[0].pose
        assert (ghost.position.x, ghost.position.z) == pytest.approx((1.0, 0.5))
        assert _yaw((ghost.orientation.w, 0, 0, ghost.orientation.z)) == pytest.approx(0.8)
        assert len(last["trail"].lines[0].points) >= 2

        # One body: what the odometry calls it is what /tf moves and what the layout follows.
        from uuvctl.station.layout import pilot_layout

        body = f"{ns.strip('/')}/base_link"  # base_link resolved in the namespace, as a relative topic is
        assert {m.child_frame_id for _, m in got_odom} == {body}
        tf = [t for _, m in client.received["/tf"] for t in m.transforms if t.parent_frame_id != "map"]
        assert tf and {(t.parent_frame_id, t.child_frame_id) for t in tf} == {("world", body)}
        assert re.findall(r'"followTf": "([^"]+)"', json.dumps(json.loads(pilot_layout(ns)))) == [body]
        ros_node.destroy_subscription(sub)
    finally:
        if client is not None:
            client.close()
        view.stop()
        sim.stop()


def test_live_view_draws_the_guidance_nodes_planned_path(ros_node, tmp_path):
    """The path is latched: published once, before the view starts, it is
    still drawn, point for point, in the path's own frame."""
    from nav_msgs.msg import Path
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from ros_harness import NodeProcess, unique_ns

    ns = unique_ns("viewpath")
    nodes = [NodeProcess("simulator", tmp_path, ns, {"wait_for_controller": False, "rate": 50.0}),
             NodeProcess("guidance", tmp_path, ns, {"mission": "lawnmower", "autostart": True})]
    view = client = None
    try:
        paths = []
        ros_node.create_subscription(Path, f"{ns}/guidance/path", paths.append,
                                     QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))

        def spin(seconds):
            import rclpy

            end = time.monotonic() + seconds
            while time.monotonic() < end:
                rclpy.spin_once(ros_node, timeout_sec=0.01)

        end = time.monotonic() + 60.0
        while not paths and time.monotonic() < end:
            spin(0.1)
        assert paths, "the guidance node published no path"
        sent = [(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in paths[-1].poses]
        assert len(sent) > 10  # the 20 x 10 m lawnmower's lanes

        view = ViewProcess(tmp_path, ["--ros-args", "-r", f"__ns:={ns}"])
        client = Client(view.url(), (f"{ns}/scene",))
        scenes = client.received[f"{ns}/scene"]

        def planned():
            for _, update in reversed(list(scenes)):
                ent = next((e for e in update.entities if e.id == "planned"), None)
                if ent is not None:
                    return ent
            return None

        assert client.wait(lambda: planned() is not None, 30, spin), "no planned path drawn"
        ent = planned()
        assert ent.frame_id == paths[-1].header.frame_id
        drawn = [(p.x, p.y, p.z) for p in ent.lines[0].points]
        np.testing.assert_allclose(drawn, sent, rtol=0, atol=1e-12)
    finally:
        if client is not None:
            client.close()
        if view is not None:
            view.stop()
        for node in reversed(nodes):
            node.stop()


def _odometry_bag(tmp_path):
    """A bag of known poses on /rov1/odometry, 10 Hz for 2 s; its path and
    the (time [ns], x [m]) of each message."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Odometry, Header, Time = (ts.types[n] for n in ("nav_msgs/msg/Odometry", "std_msgs/msg/Header",
                                                     "builtin_interfaces/msg/Time"))
    P, Q = ts.types["geometry_msgs/msg/Point"], ts.types["geometry_msgs/msg/Quaternion"]
    Pose, PwC = ts.types["geometry_msgs/msg/Pose"], ts.types["geometry_msgs/msg/PoseWithCovariance"]
    Tw, TwC, V3 = (ts.types[n] for n in ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistWithCovariance",
                                         "geometry_msgs/msg/Vector3"))
    bag = tmp_path / "bag"
    t0 = 1_700_000_000_000_000_000
    sent = []
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/rov1/odometry", "nav_msgs/msg/Odometry", typestore=ts)
        for k in range(20):
            t = t0 + k * 100_000_000
            yaw = 0.05 * k
            msg = Odometry(header=Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id="world"),
                           child_frame_id="rov1/hull",  # not the nodes' default: the bag's own name
                           pose=PwC(pose=Pose(position=P(x=0.1 * k, y=0.0, z=0.2),
                                              orientation=Q(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
                                    covariance=np.zeros(36)),
                           twist=TwC(twist=Tw(linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0)),
                                     covariance=np.zeros(36)))
            w.write(conn, t, ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
            sent.append((t, 0.1 * k))
    return bag, sent


def test_bag_is_played_back(tmp_path):
    """A bag written here (known poses, 10 Hz for 2 s) comes out of the view
    with the same poses, in order, at the bag's times."""
    bag, sent = _odometry_bag(tmp_path)
    view = ViewProcess(tmp_path, [str(bag), "--speed", "4"])
    client = None
    try:
        client = Client(view.url(), ("/rov1/odometry", "/rov1/scene", "/tf"))
        assert client.wait(lambda: len(client.received["/rov1/odometry"]) >= len(sent), 30)
        assert "playbackControl" in client.server_info.get("capabilities", []), client.server_info
        got = client.received["/rov1/odometry"]
        # Playing starts with the first subscription: the whole bag, in order, at its times.
        assert [t for t, _ in got] == [t for t, _ in sent]
        assert [m.pose.pose.position.x for _, m in got] == pytest.approx([x for _, x in sent])
        scene = client.received["/rov1/scene"]
        assert scene and {e.id for e in scene[-1][1].entities} >= {"vehicle", "trail"}
        # /tf moves the body the odometry names, whatever its name.
        tf = [t for _, m in client.received["/tf"] for t in m.transforms if t.parent_frame_id != "map"]
        assert tf and {t.child_frame_id for t in tf} == {"rov1/hull"}
    finally:
        if client is not None:
            client.close()
        view.stop()


def test_playback_waits_for_a_client_subscribing_channel_by_channel(tmp_path):
    """A client subscribes to each channel as it is advertised; on a loaded
    machine those come apart by more than a message period. The bag's first
    message goes out only once the subscriptions have settled, so the
    channel subscribed last still gets the whole bag, in order."""
    import threading

    from uuvctl.station.view import Playback, bag_namespaces

    bag, sent = _odometry_bag(tmp_path)

    class Bridge:
        def __init__(self):
            self.logged = []

        def reset(self):
            pass

        def log(self, rel, data, t_ns):
            self.logged.append((time.monotonic(), rel, t_ns))

    bridge = Bridge()
    play = Playback(bag, {"/rov1": (bridge, bag_namespaces(bag)["/rov1"])}, speed=4)
    runner = threading.Thread(target=play.run, daemon=True)
    runner.start()
    try:
        play.on_subscribe(None, None)  # the first channel: /tf, say
        time.sleep(0.3)
        last = time.monotonic()
        play.on_subscribe(None, None)  # the odometry, 0.3 s later
        end = time.monotonic() + 10
        while len(bridge.logged) < len(sent) and time.monotonic() < end:
            time.sleep(0.05)
    finally:
        play.stop.set()
        runner.join(5)
    assert [t for _, _, t in bridge.logged] == [t for t, _ in sent]
    assert bridge.logged[0][0] >= last + play.SETTLE, "the bag started before the subscriptions settled"


def test_the_view_speaks_foxglove_sdk_v1_and_refuses_a_client_offering_only_the_old_name(tmp_path):
    """docs/pilot-station.md's table of clients: the view's server (foxglove-sdk)
    picks ``foxglove.sdk.v1`` from a client that offers both names, and
    answers one that offers only ``foxglove.websocket.v1`` with HTTP 400."""
    import asyncio
    import json

    import websockets
    from ros_harness import unique_ns

    view = ViewProcess(tmp_path, ["--ros-args", "-r", f"__ns:={unique_ns('viewproto')}"])
    try:
        url = view.url()

        async def handshake(offered):
            try:
                async with websockets.connect(url, subprotocols=offered) as ws:
                    return ws.subprotocol, json.loads(await asyncio.wait_for(ws.recv(), 10))
            except websockets.InvalidStatus as exc:
                return exc.response.status_code, exc.response.body.decode()

        chosen, info = asyncio.run(handshake(["foxglove.websocket.v1", "foxglove.sdk.v1"]))
        assert chosen == "foxglove.sdk.v1" and info["op"] == "serverInfo" and info["name"] == "uuvctl", info
        status, body = asyncio.run(handshake(["foxglove.websocket.v1"]))
        assert (status, body) == (400, "Missing expected sec-websocket-protocol header")
    finally:
        view.stop()


def test_shipped_layout_shows_what_the_view_serves():
    """config/foxglove_layout.json is the layout for /rov1, and every message
    path in it names a channel the view advertises and a field of its type."""
    import json
    from pathlib import Path

    from uuvctl.station import view as fv
    from uuvctl.station.layout import pilot_layout

    shipped = (Path(__file__).resolve().parents[1] / "config" / "foxglove_layout.json").read_text()
    assert json.loads(shipped) == json.loads(pilot_layout("/rov1"))
    store = fv.typestore()
    paths = re.findall(r'"(?:value|topicPath)": "([^"]+)"', shipped)
    assert len(paths) >= 4 + 4 + 2 + 6 + 1
    served = {f"/rov1/{t}" for t in fv.TOPICS} | {"/rov1/pilot"}
    for path in paths:
        topic, _, fields = path.partition(".")
        assert topic in served, path
        if topic == "/rov1/pilot":
            continue
        msg_type = fv.TOPICS[topic[len("/rov1/"):]]
        for name in fields.split("."):  # walk the ROS 2 message definition
            fieldnames = {f[0]: f[1] for f in store.fielddefs[msg_type][1]}
            assert name in fieldnames, (path, name)
            kind = fieldnames[name]
            msg_type = kind[1] if kind[0] == 2 else None  # a nested message (NAME), else a base type
    assert '"/rov1/scene"' in shipped and '"fixedFrame": "map"' in shipped


def test_bad_messages_are_bridged_but_never_drawn():
    """NaN, a zero quaternion or bytes that are no CDR at all: logged on the
    channel as they are, the scene keeps the last good pose."""
    import foxglove

    from uuvctl.station import view as fv

    ctx = foxglove.Context()
    bridge = fv.VehicleChannels("/rov1", (0.457, 0.575, 0.254), context=ctx)
    store = fv.typestore()
    Odometry = store.types["nav_msgs/msg/Odometry"]

    def odom(x, q):
        T = store.types
        m = Odometry(
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="world"),
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x[0], y=x[1], z=x[2]),
                orientation=T["geometry_msgs/msg/Quaternion"](x=q[1], y=q[2], z=q[3], w=q[0])),
                covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](
                linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)), covariance=np.zeros(36)))
        return store.serialize_cdr(m, "nav_msgs/msg/Odometry")

    bridge.log("odometry", odom((1.0, 2.0, 3.0), (2.0, 0.0, 0.0, 0.0)), 1)  # norm 2: normalised
    assert bridge.vehicle == ((1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0))
    for bad in (odom((math.nan, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), odom((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)),
                b"\x00\x01garbage"):
        bridge.log("odometry", bad, 2)
        assert bridge.vehicle == ((1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0))
    bridge.log("controller/status", b"\x00\x01\x00\x00\x05\x00\x00\x00[1,2", 3)  # not a JSON object: no row
    # A planned path with a NaN point is not drawn; a good one replaces nothing else.
    T = store.types

    def path(points):
        header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="world")
        poses = [T["geometry_msgs/msg/PoseStamped"](header=header, pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))) for p in points]
        return store.serialize_cdr(T["nav_msgs/msg/Path"](header=header, poses=poses), "nav_msgs/msg/Path")

    bridge.log("guidance/path", path([(0.0, 0.0, 1.0), (math.nan, 0.0, 1.0)]), 4)
    assert bridge.planned is None
    bridge.log("guidance/path", path([(0.0, 0.0, 1.0), (5.0, 0.0, 1.0)]), 5)
    assert bridge.planned == ("world", [(0.0, 0.0, 1.0), (5.0, 0.0, 1.0)])
    assert bridge.vehicle == ((1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0))


def test_a_flood_of_sdk_warnings_is_throttled_to_a_line_per_kind_and_a_count():
    """One 14 MB subscribe message of unknown channels wrote 400,000 log
    lines (one per channel). The SDK's records pass a throttle: one line per
    kind per period (numbers do not make a new kind), then the count."""
    import io
    import logging

    from uuvctl.ros.view_node import SdkLogThrottle

    out = io.StringIO()
    handler = logging.StreamHandler(out)
    throttle = SdkLogThrottle(period=60.0)
    handler.addFilter(throttle)
    log = logging.getLogger("foxglove.test_flood")
    log.addHandler(handler)
    log.propagate = False
    try:
        for i in range(100_000):
            log.warning("Client 127.0.0.1:5 attempted to subscribe to unknown channel: %d", 10_000_000 + i)
        log.warning("Dropping client 127.0.0.1:5: handshake failed")
        throttle.period = 0.0  # the period is over: the next line says how many were left out
        log.warning("Client 127.0.0.1:5 attempted to subscribe to unknown channel: %d", 1)
    finally:
        log.removeHandler(handler)
    lines = out.getvalue().splitlines()
    assert len(lines) == 3, lines[:5]
    assert lines[0].endswith("unknown channel: 10000000") and "handshake failed" in lines[1]
    assert lines[2].endswith("(and 99999 like it in the last 0 s)"), lines[2]
