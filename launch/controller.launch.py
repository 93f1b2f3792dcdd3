"""ros2 launch uuvctl controller.launch.py [params_file:=...] [namespace:=/rov1]
[odometry:=/CSEI/observer/odom] [with_joy:=true]

The controller starts disarmed: arm it with Start + Back on the pad or
`ros2 service call <namespace>/arm std_srvs/srv/SetBool "{data: true}"`."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("uuvctl")
    return LaunchDescription(
        [
            DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "controller.yaml")),
            DeclareLaunchArgument("namespace", default_value=""),
            DeclareLaunchArgument("odometry", default_value="odometry",
                                  description="state estimate topic to remap `odometry` to"),
            DeclareLaunchArgument("with_joy", default_value="false", description="also start the joy driver"),
            Node(
                package="uuvctl",
                executable="controller",
                name="controller",
                namespace=LaunchConfiguration("namespace"),
                parameters=[LaunchConfiguration("params_file")],
                remappings=[("odometry", LaunchConfiguration("odometry"))],
                output="screen",
            ),
            Node(
                package="joy",
                executable="joy_node",
                name="joy",
                namespace=LaunchConfiguration("namespace"),
                condition=IfCondition(LaunchConfiguration("with_joy")),
            ),
        ]
    )
