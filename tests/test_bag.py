"""`uuvctl record` writes a rosbag2 MCAP bag (rosbags); it is read back here
with a different library (mcap + mcap-ros2-support)."""

import signal
import subprocess
import sys
import time

import pytest
from mcap_ros2.reader import read_ros2_messages

from ros_harness import unique_ns


def test_recorded_bag_reads_back_with_an_independent_reader(ros_node, tmp_path):
    import rclpy
    from geometry_msgs.msg import Wrench
    from nav_msgs.msg import Odometry

    ns = unique_ns("bag")
    out = tmp_path / "bag"
    proc = subprocess.Popen([sys.executable, "-m", "uuvctl.cli", "record", "odometry", "desired_wrench",
                             "--out", str(out), "--ros-args", "-r", f"__ns:={ns}"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    odom_pub = ros_node.create_publisher(Odometry, f"{ns}/odometry", 50)
    wrench_pub = ros_node.create_publisher(Wrench, f"{ns}/desired_wrench", 50)
    end = time.monotonic() + 30
    while (odom_pub.get_subscription_count() == 0 or wrench_pub.get_subscription_count() == 0) \
            and time.monotonic() < end:
        rclpy.spin_once(ros_node, timeout_sec=0.05)
    assert odom_pub.get_subscription_count() > 0, "recorder did not subscribe"
    for i in range(20):
        m = Odometry()
        m.header.frame_id = "world"
        m.pose.pose.position.x = 0.5 * i
        m.pose.pose.orientation.w = 1.0
        m.twist.twist.angular.z = -0.1 * i
        odom_pub.publish(m)
        if i % 2 == 0:
            w = Wrench()
            w.force.x, w.torque.z = float(i), 3.0 * i
            wrench_pub.publish(w)
        rclpy.spin_once(ros_node, timeout_sec=0.02)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    log, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, log
    files = list(out.glob("*.mcap"))
    assert len(files) == 1 and (out / "metadata.yaml").exists()
    odom, wrench = [], []
    for msg in read_ros2_messages(str(files[0])):
        (odom if msg.channel.topic.endswith("/odometry") else wrench).append(msg.ros_msg)
    assert len(odom) == 20 and len(wrench) == 10, log
    assert [m.pose.pose.position.x for m in odom] == [0.5 * i for i in range(20)]
    assert [m.twist.twist.angular.z for m in odom] == pytest.approx([-0.1 * i for i in range(20)])
    assert odom[3].header.frame_id == "world"
    assert [(m.force.x, m.torque.z) for m in wrench] == [(float(i), 3.0 * i) for i in range(0, 20, 2)]
