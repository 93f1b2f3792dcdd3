"""The ROS 2 node ``ardusub``: a BlueROV2 (ArduSub over MAVLink) as a plant.

    uuvctl ardusub --ros-args -p connection:=tcp:127.0.0.1:5760 -p vehicle:=bluerov2_heavy
    uuvctl ardusub --install-guard [--ros-args -p connection:=...]   put the guard on the autopilot, exit
    uuvctl ardusub --restore [--ros-args -p connection:=...]   put back saved parameters, exit
    uuvctl ardusub --setup-signing --ros-args -p signing_key:=FILE   MAVLink 2 signing on, exit
    uuvctl ardusub --clear-signing --ros-args -p signing_key:=FILE   MAVLink 2 signing off, exit

Publishes ``odometry`` (nav_msgs/Odometry in the controller's conventions;
unknown components carry the variance -1) and ``ardusub/status`` (JSON:
link, the autopilot's armed state and mode, why the output is neutral);
takes ``desired_wrench`` (geometry_msgs/Wrench); arms and disarms ArduSub
with the controller (``controller/status``) or through the service
``ardusub/arm`` (std_srvs/SetBool). The MAVLink side, its failsafes and its
parameter handling are in :mod:`uuvctl.mavlink.bridge`, the node's
parameters in :mod:`uuvctl.ros.ardusub_params`; this node converts and
publishes.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Wrench
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String
from std_srvs.srv import SetBool

from uuvctl.base.validate import InputError
from uuvctl.core.frames import body_frame_id
from uuvctl.mavlink import bridge as ardusub
from uuvctl.mavlink.pacing import Grants
from uuvctl.ros import convert, runtime

# PARAMETERS also for `uuvctl ardusub --help`
from uuvctl.ros.ardusub_params import PARAMETERS, build_settings, pace_port

STATUS_PERIOD = 0.5  # s
PACED_GRACE = 3.0  # wall s of a silent link before a paced SITL is taken to have stopped


class ArduSubNode(runtime.CheckedNode):
    def __init__(self, **kwargs):
        super().__init__("ardusub", **kwargs)

    def _setup(self, created: float) -> None:
        for name, (default, doc) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=doc, dynamic_typing=True,
                                                                      read_only=True))
        runtime.refuse_unknown(self, PARAMETERS)
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.settings = build_settings(values)  # raises ConfigError (a ValueError)
        self.convention = values["frame_convention"]
        self.world_frame = values["world_frame"]
        self.body_frame = body_frame_id(values["body_frame"], self.get_namespace())  # one name per body
        output, max_wrench = ardusub.vehicle_output(values["vehicle"], self.settings.output,
                                                    values["allocation.mode"], values["thrusters.failed"])
        runtime.refuse_twin(self, created, "ArduSub bridge")  # before the link opens
        # On SITL's clock (publish_clock), the failsafes' too: a lock-step SITL
        # slowed by its machine is not a silent autopilot.
        # Paced (pace_port), the bridge and a loaded machine hold SITL's clock
        # themselves, for seconds under a CPU hog: a silence is SITL held,
        # not SITL stopped, until PACED_GRACE.
        paced = pace_port(values)
        clock = ardusub.AutopilotClock(grace=PACED_GRACE if paced else ardusub.AutopilotClock.GRACE) \
            if values["publish_clock"] else time.monotonic
        self.bridge = ardusub.Bridge(self.settings, output, max_wrench, on_state=self._on_state,
                                     on_event=self._on_event, clock=clock)
        self._warn = runtime.Throttle(self.get_logger())
        self._controller_armed = None
        self._odom = Odometry()
        self._odom.header.frame_id, self._odom.child_frame_id = self.world_frame, self.body_frame

        qos = QoSProfile(depth=10)
        self.pub_odom = self.create_publisher(Odometry, "odometry", qos)
        self.pub_status = self.create_publisher(String, "ardusub/status", qos)
        # SITL's time as ROS time (publish_clock): the odometry carries it, so
        # a node on use_sim_time sees its state and its clock agree.
        self.pub_clock = self.create_publisher(ClockMsg, "/clock", qos) if values["publish_clock"] else None
        self._clock_sent = None
        self._pace = Grants(paced, self.settings.telemetry_rate, self.count_publishers,
                            self.resolve_topic_name("desired_wrench"), lambda: self.bridge.active) if paced else None
        self.create_subscription(Wrench, "desired_wrench", self._on_wrench, qos)
        if values["follow_controller"]:
            self.create_subscription(String, "controller/status", self._on_controller_status, qos)
        self.create_service(SetBool, "ardusub/arm", self._on_arm)
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # failsafes and status never follow a clock jump
        self.create_timer(STATUS_PERIOD, self._publish_status, clock=steady)
        if self._pace is not None:
            self.create_timer(Grants.TELEMETRY_GAP / 2, lambda: self._pace.tick(time.monotonic()), clock=steady)
        self._stopping = False
        self._instance = runtime.Instance(self, kind="ArduSub bridge")  # a twin a slow discovery hid
        self.bridge.start()
        self.get_logger().info(f"ardusub bridge on {self.settings.connection}: output {self.settings.output}, "
                               f"vehicle {values['vehicle']}; starts disarmed (neutral)")

    def _on_event(self, level: str, text: str) -> None:
        # One call site per severity: rclpy refuses a site that changes it.
        if level == "error":
            self.get_logger().error(text)
        elif level == "warn":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    # -- state in (called on the link thread) -----------------------------------------
    def _on_state(self, est) -> None:
        stamp = self.get_clock().now().to_msg()
        t = self.bridge.autopilot_time
        if self.pub_clock is not None and t is not None:
            ms = round(t * 1000.0)  # time_boot_ms, whole milliseconds
            stamp = Time(sec=ms // 1000, nanosec=(ms % 1000) * 1_000_000)
            if self._clock_sent != t:  # time_boot_ms never repeats a value within a boot
                self._clock_sent = t
                self.pub_clock.publish(ClockMsg(clock=stamp))
        if self._pace is not None and t is not None:
            self._pace.published(t, time.monotonic())  # before: the answer may come before publish returns
        self.pub_odom.publish(convert.state_to_odometry(
            est.x, est.q, est.nu, self.convention, stamp, self.world_frame,
            self.body_frame, self._odom, est.pose_variance(), est.twist_variance()))

    # -- thrust out ---------------------------------------------------------------------
    def _on_wrench(self, msg: Wrench) -> None:
        try:
            # Paced, every answer goes out at once: SITL goes on when it has.
            self.bridge.command(convert.wrench_to_tau(msg, self.convention), at_once=self._pace is not None)
        except InputError as exc:
            self.bridge.rejected_wrenches += 1
            self._warn("wrench-bad", f"rejected desired_wrench: {exc}; the last good one stays")
        if self._pace is not None:
            self._pace.answered(time.monotonic())  # the answer (or the last good wrench) went out: SITL goes on

    # -- arming ----------------------------------------------------------------------------
    def _arm(self, want: bool, only_ours: bool = False) -> tuple[bool, str]:
        ok, message = self.bridge.arm(want, only_ours=only_ours)
        self._on_event("info" if ok else "warn", f"ArduSub {message}")
        return ok, message

    def _on_arm(self, request, response):
        response.success, response.message = self._arm(bool(request.data))
        return response

    def _on_controller_status(self, msg: String) -> None:
        try:
            armed = json.loads(msg.data).get("armed")
        except (ValueError, AttributeError):
            return
        if not isinstance(armed, bool) or armed == self._controller_armed:
            return
        first, self._controller_armed = self._controller_armed is None, armed
        if first and not armed:
            return  # a controller that starts disarmed asks nothing: a vehicle a pilot armed stays armed
        if armed:  # arming waits for the autopilot's answer: not on the executor's thread
            threading.Thread(target=self._arm, args=(True,), daemon=True).start()
        else:
            self._arm(False, only_ours=True)  # what the bridge armed; never a vehicle a pilot armed

    def _publish_status(self) -> None:
        self.pub_status.publish(String(data=json.dumps(self.bridge.status())))
        if not self.bridge.running and not self._stopping:
            # The link gave up (its reason is logged; the outputs are neutral
            # and the parameters restored where it could): end the node too.
            self._stopping = True
            runtime.exit_with(self, f"the MAVLink link stopped: {self.bridge.error}; exiting",
                              1 if self.bridge.error else 0)

    def destroy_node(self):
        self._stopping = True
        self.bridge.stop()  # neutral, disarm, restore the saved parameters
        if getattr(self, "_pace", None) is not None:  # None too if the parameters were refused
            self._pace.sock.close()
        return super().destroy_node()


def _offline(ros_args: list[str], action) -> int:
    """--restore, --install-guard: the node's parameters, then ``action``
    on the link alone, with no ROS traffic."""
    import rclpy

    runtime.init(["uuvctl ardusub", *ros_args])
    try:
        node = rclpy.create_node("ardusub")
        for name, (default, _) in PARAMETERS.items():
            node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True))
        values = {name: node.get_parameter(name).value for name in PARAMETERS}
        try:
            runtime.refuse_unknown(node, PARAMETERS)
        finally:
            node.destroy_node()
    except ValueError as exc:
        print(f"uuvctl ardusub: invalid parameter {exc}", file=sys.stderr)
        return 2
    finally:
        rclpy.shutdown()
    try:
        settings = build_settings(values)
    except ValueError as exc:
        print(f"uuvctl ardusub: invalid parameter {exc}", file=sys.stderr)
        return 2
    ok = action(settings, lambda level, text: print(f"[{level}] {text}", flush=True))
    return 0 if ok else 1


def main(args: list[str] | None = None) -> int:
    """Entry point for ``uuvctl ardusub`` and ``ros2 run uuvctl ardusub``."""
    args = list(sys.argv if args is None else args)
    own, ros_args = runtime.split_ros_args(args[1:])
    ap = argparse.ArgumentParser(prog="uuvctl ardusub", description=__doc__.split("\n\n")[0])
    what = ap.add_mutually_exclusive_group()
    what.add_argument("--install-guard", action="store_true",
                      help="upload the guard (a Lua script) to the autopilot, restart its scripting and check "
                           "that the guard answers, then exit; needs SCR_ENABLE 1")
    what.add_argument("--restore", action="store_true",
                      help="put back the autopilot parameters a pass-through bridge saved (after a crash), "
                           "then exit")
    what.add_argument("--setup-signing", action="store_true",
                      help="MAVLink 2 signing: give the autopilot the key in the signing_key parameter (made "
                           "if the file is missing), check that it signs, then exit")
    what.add_argument("--clear-signing", action="store_true",
                      help="take MAVLink 2 signing off the autopilot (signing_key: its current key), then exit")
    opts = ap.parse_args(own)
    if opts.setup_signing or opts.clear_signing:
        return _offline(ros_args, lambda settings, say: ardusub.setup_signing(settings, say,
                                                                             enable=opts.setup_signing))
    if opts.install_guard:
        return _offline(ros_args, ardusub.install_guard)
    if opts.restore:
        return _offline(ros_args, ardusub.restore)
    return runtime.run(ArduSubNode, [args[0], *ros_args], "ardusub")


if __name__ == "__main__":
    sys.exit(main())
