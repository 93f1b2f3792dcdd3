"""A bare rclpy echo node for latency comparisons: subscribes ``odometry``
and answers each message, with no math. It copies the yaw rate into the
reply so that the benchmark can match replies:

* ``--reply wrench`` (default): a ``desired_wrench`` with that yaw torque;
* ``--reply pwm``: a ``thrusters/pwm`` Float64MultiArray of 8 values (the
  controller's PWM message: same type, layout and size) holding it.
"""

import argparse
import sys

import rclpy
from geometry_msgs.msg import Wrench
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

N_THRUSTERS = 8


class Echo(Node):
    def __init__(self, reply: str = "wrench"):
        super().__init__("echo")
        qos = QoSProfile(depth=10)
        if reply == "wrench":
            self.pub = self.create_publisher(Wrench, "desired_wrench", qos)
            self.create_subscription(Odometry, "odometry", self.on_odom, qos)
        else:
            self.pub = self.create_publisher(Float64MultiArray, "thrusters/pwm", qos)
            self.create_subscription(Odometry, "odometry", self.on_odom_pwm, qos)

    def on_odom(self, msg):
        w = Wrench()
        w.torque.z = msg.twist.twist.angular.z
        self.pub.publish(w)

    def on_odom_pwm(self, msg):
        m = Float64MultiArray()
        m.layout.dim = [MultiArrayDimension(label=f"pwm_us: motor 1..{N_THRUSTERS}", size=N_THRUSTERS,
                                            stride=N_THRUSTERS)]
        m.data = [msg.twist.twist.angular.z] * N_THRUSTERS
        self.pub.publish(m)


def main():
    args = rclpy.utilities.remove_ros_args(sys.argv)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reply", choices=("wrench", "pwm"), default="wrench")
    reply = ap.parse_args(args[1:]).reply
    rclpy.init(args=sys.argv)
    node = Echo(reply)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass


if __name__ == "__main__":
    main()
