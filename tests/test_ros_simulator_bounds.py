"""The simulator node against absurd input over real ROS 2: a wrench beyond
any vehicle's thrusters is refused, and the odometry is never NaN (a gain
of 1e308 once drove a 3e284 N wrench into RK4, and the simulator published
NaN from then on)."""

import math
import time

from ros_harness import NodeProcess, unique_ns


def test_an_absurd_wrench_is_refused_and_the_odometry_stays_finite(ros_node, tmp_path):
    import sitl
    from geometry_msgs.msg import Wrench
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile

    ns = unique_ns("simb")
    odometry = []
    qos = QoSProfile(depth=50)
    sub = ros_node.create_subscription(Odometry, f"{ns}/odometry", odometry.append, qos)
    pub = ros_node.create_publisher(Wrench, f"{ns}/desired_wrench", qos)
    sim = NodeProcess("simulator", tmp_path, ns, {"real_time_factor": 2.0})
    try:
        assert sitl.spin_until(ros_node, lambda: len(odometry) > 5, 30), sim.log()

        def send(force_z: float, seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                w = Wrench()
                w.force.z, w.torque.z = force_z, force_z
                pub.publish(w)
                sitl.spin_until(ros_node, lambda: False, 0.02)

        send(3.4e284, 1.0)
        assert "refused a wrench of 3.4e+284 (beyond 100000 N or N m)" in sim.log(), sim.log()
        n = len(odometry)
        send(20.0, 1.0)  # a real wrench still flies
        assert len(odometry) > n + 10
        for m in odometry:
            p, o, t = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
            values = [p.x, p.y, p.z, o.w, o.x, o.y, o.z, t.linear.x, t.linear.z, t.angular.z]
            assert all(math.isfinite(v) for v in values), values
        assert odometry[-1].twist.twist.linear.z > 0.01  # +Z, down in NED: it moves
    finally:
        sim.stop()
        ros_node.destroy_subscription(sub)
        ros_node.destroy_publisher(pub)


def _response_stats(ros_node, tmp_path, windows: dict) -> dict:
    """Simulators timing their controller's answers (stats_delay 0.5 s,
    stats_seconds ``windows[ns]``), all answered by this node for 3 s, then
    silent for 2 s (a controller stopped first), then stopped."""
    import json

    import sitl
    from geometry_msgs.msg import Wrench
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile

    answering, heard, qos = [True], {ns: [] for ns in windows}, QoSProfile(depth=50)
    endpoints, sims = [], {}

    def answerer(ns, pub):
        def answer(msg) -> None:
            heard[ns].append(msg)
            if answering[0]:
                pub.publish(Wrench())
        return answer

    try:
        for ns, window in windows.items():
            pub = ros_node.create_publisher(Wrench, f"{ns}/desired_wrench", qos)
            endpoints += [pub, ros_node.create_subscription(Odometry, f"{ns}/odometry", answerer(ns, pub), qos)]
            sims[ns] = NodeProcess("simulator", tmp_path, ns, {
                "stats_file": str(tmp_path / f"stats{ns.replace('/', '_')}.json"), "stats_delay": 0.5,
                "stats_seconds": window})
        # the first answer starts each one's clock of stats_delay
        assert sitl.spin_until(ros_node, lambda: all(heard.values()), 30), [s.log() for s in sims.values()]
        sitl.spin_until(ros_node, lambda: False, 3.0)
        answering[0] = False
        sitl.spin_until(ros_node, lambda: False, 2.0)
    finally:
        for sim in sims.values():
            sim.stop()
        for e in endpoints:
            (ros_node.destroy_publisher if hasattr(e, "publish") else ros_node.destroy_subscription)(e)
    return {ns: json.loads((tmp_path / f"stats{ns.replace('/', '_')}.json").read_text()) for ns in windows}


def test_response_times_cover_their_window_and_a_silence_in_it_counts(ros_node, tmp_path):
    """The fleet bench's figure: with stats_seconds 2, the 2 s of silence
    after the window (the controller stopped before the simulator) is not
    counted as unanswered, and what was timed is 2 s of 50 Hz odometry; with
    0 (until exit) the same silence counts, about 100 odometries."""
    w, x = unique_ns("simw"), unique_ns("simx")
    stats = _response_stats(ros_node, tmp_path, {w: 2.0, x: 0.0})
    windowed, to_exit = stats[w], stats[x]
    assert 80 <= windowed["odometry_sent"] <= 110, windowed  # 2 s at 50 Hz, the wall's pacing
    # This test's Python answers within the 20 ms period but on a loaded machine not always (12 of 100
    # were late in one CI run); the silence after the window would add some 100 more.
    late = windowed["odometry_sent"] - windowed["answered"]
    assert windowed["unanswered"] <= 40 and late <= 40, windowed
    assert to_exit["unanswered"] >= 80, to_exit  # 2 s of silence at 50 Hz
