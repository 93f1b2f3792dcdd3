"""Garbage in, never garbage out: arbitrary Odometry, Joy and Pose contents go
through the controller node's real message handlers, and every wrench it
publishes is finite."""

import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

anything = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-2.0, 2.0),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324, 1.0, -1.0]),
)


@pytest.fixture(scope="module")
def node(ros_node):
    from rclpy.parameter import Parameter

    from uuvctl.ros.controller_node import ControllerNode

    n = ControllerNode(parameter_overrides=[
        Parameter("enable_controller", value=True), Parameter("linear_control_z", value=True),
        Parameter("linear_control_xy", value=True), Parameter("gains.position", value=10.0),
        Parameter("odometry_timeout", value=5.0), Parameter("joy_timeout", value=5.0),  # their bounds
        Parameter("arming.required", value=False),
    ])
    n.published = []
    original = n.pub_wrench.publish
    # A real listener on desired_wrench: the node publishes only to matched subscribers.
    from geometry_msgs.msg import Wrench

    listener = ros_node.create_subscription(Wrench, n.pub_wrench.topic_name, lambda _: None, 10)
    end = time.monotonic() + 10
    while n.pub_wrench.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.01)
    assert n.pub_wrench.get_subscription_count() > 0, "the test's listener never matched"

    def capture(msg):
        n.published.append((msg.force.x, msg.force.y, msg.force.z, msg.torque.x, msg.torque.y, msg.torque.z))
        original(msg)

    n.pub_wrench.publish = capture
    yield n
    ros_node.destroy_subscription(listener)
    n.destroy_node()


def odometry(values):
    """A serialized nav_msgs/Odometry (the middleware's own serializer), as
    the controller's raw odometry subscription takes it off the wire."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    m = Odometry()
    p, o, t = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    (p.x, p.y, p.z, o.w, o.x, o.y, o.z, t.linear.x, t.linear.y, t.linear.z,
     t.angular.x, t.angular.y, t.angular.z) = map(float, values)  # an int would serialize as garbage
    return serialize_message(m)


message = st.one_of(
    st.tuples(st.just("odometry"), st.tuples(*([anything] * 13))),
    st.tuples(st.just("joy"), st.tuples(st.lists(anything, max_size=10), st.lists(st.integers(-3, 3), max_size=14))),
    st.tuples(st.just("setpoint"), st.tuples(*([anything] * 7))),
)


@settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(msgs=st.lists(message, min_size=1, max_size=3))
def test_published_wrench_is_always_finite(node, msgs):
    from geometry_msgs.msg import Pose
    from sensor_msgs.msg import Joy

    node.published.clear()
    node._arm(True)  # a random Start + Back may have disarmed it; the fuzz is of the armed path
    for kind, values in msgs:
        if kind == "odometry":
            node._on_odometry(odometry(values))
        elif kind == "joy":
            j = Joy()
            j.axes = [float(a) for a in values[0]]
            j.buttons = list(values[1])
            node._on_joy(j)
        else:
            p = Pose()
            p.position.x, p.position.y, p.position.z, p.orientation.w, p.orientation.x, p.orientation.y, \
                p.orientation.z = values
            node._on_setpoint(p)
    node.tick()
    assert node.published
    for w in node.published:
        assert all(math.isfinite(v) for v in w), w


def test_undecodable_odometry_is_refused_and_answered_from_the_last_good_state(node):
    node.published.clear()
    good = (1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.2)
    node._on_odometry(odometry(good))  # fresh odometry first: the fuzz before may have left it stale
    assert node._arm(True)[0]
    node._on_odometry(odometry(good))
    ref = node.published[-1]
    raw = odometry(good)
    for bad in (b"", b"\x00\x01\x00\x00", raw[:40], b"\xff" * len(raw), raw + b"\x00" * 64):
        node._on_odometry(bad)  # must not raise
        np.testing.assert_allclose(node.published[-1], ref)
        assert all(math.isfinite(v) for v in node.published[-1])


def test_zero_and_nan_quaternions_are_rejected_and_the_last_good_state_stays(node):
    node.published.clear()
    good = (1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.2)
    node._on_odometry(odometry(good))
    assert node._arm(True)[0]
    node._on_odometry(odometry(good))
    ref = node.published[-1]
    assert np.linalg.norm(ref) > 1.0  # armed: the law's wrench (damping and restoring), not zero
    for bad in ((1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 0.0) + good[7:],
                (1.0, 2.0, 3.0, float("nan"), 0.0, 0.0, 0.0) + good[7:],
                (1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0, float("inf")) + good[8:],
                (2e4, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0) + good[7:],
                (1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0, 25.0) + good[8:]):
        node._on_odometry(odometry(bad))
        np.testing.assert_allclose(node.published[-1], ref)  # answered from the last good state
    # A quaternion of norm 1.5 is normalised, not rejected.
    node._on_odometry(odometry(good[:3] + (1.5, 0.0, 0.0, 0.0) + good[7:]))
    np.testing.assert_allclose(node.published[-1], ref, atol=1e-9)


def test_a_stream_of_bad_input_warns_once_per_kind_per_period(monkeypatch):
    """The nodes' warning throttle: per key, one line per WARN_PERIOD of the
    steady clock, whatever the message rate; another key is not held back."""
    from uuvctl.ros import runtime

    clock = [100.0]
    monkeypatch.setattr(runtime.time, "monotonic", lambda: clock[0])
    lines = []

    class Logger:
        warning = staticmethod(lines.append)

    warn = runtime.Throttle(Logger(), period=2.0)
    for _ in range(1000):  # 1000 bad messages over 1.0 s
        warn("odom-bad", "rejected odometry")
        clock[0] += 0.001
    warn("setpoint-bad", "rejected setpoint")
    clock[0] = 101.999  # just short of 2 s after the first line: still held back
    warn("odom-bad", "rejected odometry")
    clock[0] = 102.0  # 2 s after it
    warn("odom-bad", "rejected odometry")
    assert lines == ["rejected odometry", "rejected setpoint", "rejected odometry"]


def test_a_failing_tick_commands_zero_thrust_and_the_node_lives_on(ros_node):
    """Should the tick itself fail (a bug: bad input is refused before it),
    the odometry callback must not raise, which would end the node's spin and
    leave the ESCs on their last command: zero wrench and neutral PWM go out,
    and the next tick, working again, answers as before."""
    from geometry_msgs.msg import Wrench
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray

    from uuvctl.ros.controller_node import ControllerNode

    n = ControllerNode(namespace="/failing_tick", parameter_overrides=[  # not the module controller's twin
        Parameter("enable_controller", value=True), Parameter("odometry_timeout", value=5.0),
        Parameter("arming.required", value=False)])
    got = {"wrench": [], "pwm": []}
    subs = [ros_node.create_subscription(Wrench, n.pub_wrench.topic_name,
                                         lambda m: got["wrench"].append(m.torque.z), 10),
            ros_node.create_subscription(Float64MultiArray, n.pub_pwm.topic_name,
                                         lambda m: got["pwm"].append(list(m.data)), 10)]
    try:
        end = time.monotonic() + 10
        while (n.pub_wrench.get_subscription_count() == 0 or n.pub_pwm.get_subscription_count() == 0) \
                and time.monotonic() < end:
            time.sleep(0.01)
        n._ask_rclpy()  # as the next control-rate tick would
        turning = odometry([0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0.5])  # yaw rate 0.5: the law damps it
        n._on_odometry(turning)

        def broken(*_):
            raise RuntimeError("a bug")

        working, n.loop.tick = n.loop.tick, broken
        n._on_odometry(turning)  # must not raise
        n.loop.tick = working
        n._on_odometry(turning)

        import rclpy

        end = time.monotonic() + 5
        while (len(got["wrench"]) < 3 or len(got["pwm"]) < 3) and time.monotonic() < end:
            rclpy.spin_once(ros_node, timeout_sec=0.05)
        kd = n.config.gains.Kd[5]
        assert got["wrench"][:3] == pytest.approx([-kd * 0.5, 0.0, -kd * 0.5])
        assert got["pwm"][1] == [1500.0] * 8 and got["pwm"][0] != [1500.0] * 8
    finally:
        for s in subs:
            ros_node.destroy_subscription(s)
        n.destroy_node()


def test_a_node_warns_and_errs_through_its_throttles_on_one_logger():
    """rclpy refuses a logging call site whose severity changes; a node's
    warning and error throttles share its logger, so each severity must log
    from its own line."""
    import rclpy.logging

    from uuvctl.ros import runtime

    logger = rclpy.logging.get_logger("uuvctl_throttle_test")
    warn, error = runtime.Throttle(logger), runtime.Throttle(logger, "error")
    warn("a", "a warning")
    error("b", "an error")  # raised ValueError when both logged from one line
    warn("c", "another warning")
