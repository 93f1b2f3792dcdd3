"""ros2 launch uuvctl simulation.launch.py [namespace:=/rov1] [real_time_factor:=1.0]

The simulated BlueROV2 Heavy and the controller, as `uuvctl demo` runs them:
the simulator owns simulated time (/clock) and the controller follows it.
The controller starts disarmed: arm it with Start + Back on the pad or
`ros2 service call /rov1/arm std_srvs/srv/SetBool "{data: true}"`."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("uuvctl")
    ns = LaunchConfiguration("namespace")
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="/rov1"),
            DeclareLaunchArgument("real_time_factor", default_value="1.0"),
            DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "controller.yaml")),
            Node(package="uuvctl", executable="simulator", name="simulator", namespace=ns, output="screen",
                 parameters=[{"real_time_factor": LaunchConfiguration("real_time_factor"), "publish_clock": True}]),
            Node(package="uuvctl", executable="controller", name="controller", namespace=ns, output="screen",
                 parameters=[LaunchConfiguration("params_file"), {"use_sim_time": True}]),
        ]
    )
