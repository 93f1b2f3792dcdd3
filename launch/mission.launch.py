"""ros2 launch uuvctl mission.launch.py [mission:=lawnmower] [autostart:=true] [namespace:=/rov1]
[real_time_factor:=1.0] [params_file:=...] [with_joy:=true [joy_driver:=uuvctl]] [with_view:=true]

A mission flown on the simulated BlueROV2 Heavy: the simulator, the
controller following the guidance node's `reference` (setpoint from topic,
full position control) and the guidance node (`--show-args` lists the
arguments). `mission` is a mission file or the name of a shipped example
(`uuvctl mission --help` lists them). The controller starts disarmed, and
the vehicle holds where it is until the pilot arms it (Start + Back on the
pad, or `ros2 service call /rov1/arm std_srvs/srv/SetBool "{data: true}"`);
a stick moved during the mission pauses it, as the thesis'
teleoperation takes over. When a node exits the launch ends, with an error
if the node failed."""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from uuvctl.ros.launching import end_launch, params_file_argument, pilot_arguments, pilot_nodes, start
from uuvctl.sim.scenarios import PATH_GAINS


def generate_launch_description():
    ns = LaunchConfiguration("namespace")
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="/rov1",
                                  description="namespace of the simulated vehicle's nodes and topics"),
            DeclareLaunchArgument("mission", default_value="lawnmower",
                                  description="mission file, or the name of a shipped example mission"),
            DeclareLaunchArgument("autostart", default_value="true", choices=["true", "false"],
                                  description="start the mission at the first odometry (false: call the "
                                              "mission/start service)"),
            DeclareLaunchArgument("real_time_factor", default_value="1.0",
                                  description="simulated seconds per wall-clock second (> 0)"),
            params_file_argument(),
            *pilot_arguments(),
            *start(
                Node(package="uuvctl", executable="simulator", name="simulator", namespace=ns,
                     parameters=[{"real_time_factor": LaunchConfiguration("real_time_factor"),
                                  "publish_clock": True}],
                     output="screen", on_exit=end_launch),
                # The reference carries a pose in all six degrees of freedom: full position control,
                # with the path-following gains of thesis 4.2 (the shipped file's Kx is 0).
                Node(package="uuvctl", executable="controller", name="controller", namespace=ns,
                     parameters=[LaunchConfiguration("params_file"),
                                 {"use_sim_time": True, "enable_controller": True, "setpoint_from_topic": True,
                                  "linear_control_xy": True, "linear_control_z": True, **PATH_GAINS}],
                     output="screen", on_exit=end_launch),
                Node(package="uuvctl", executable="guidance", name="guidance", namespace=ns,
                     parameters=[{"use_sim_time": True, "mission": LaunchConfiguration("mission"),
                                  "autostart": LaunchConfiguration("autostart")}],
                     output="screen", on_exit=end_launch),
                *pilot_nodes(ns),
            ),
        ]
    )
