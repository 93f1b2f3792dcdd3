"""A bare rclpy echo node for latency comparisons: subscribes ``odometry``
and publishes a ``desired_wrench`` for each message, with no math (it copies
the yaw rate into the yaw torque so that the benchmark can match replies)."""

import sys

import rclpy
from geometry_msgs.msg import Wrench
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile


class Echo(Node):
    def __init__(self):
        super().__init__("echo")
        qos = QoSProfile(depth=10)
        self.pub = self.create_publisher(Wrench, "desired_wrench", qos)
        self.create_subscription(Odometry, "odometry", self.on_odom, qos)

    def on_odom(self, msg):
        w = Wrench()
        w.torque.z = msg.twist.twist.angular.z
        self.pub.publish(w)


def main():
    rclpy.init(args=sys.argv)
    node = Echo()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass


if __name__ == "__main__":
    main()
