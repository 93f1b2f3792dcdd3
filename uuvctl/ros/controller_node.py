"""The ROS 2 node ``controller``: message handling around the core.

Subscribes ``odometry`` (nav_msgs/Odometry), ``joy`` (sensor_msgs/Joy),
``setpoint`` (geometry_msgs/Pose) and ``reference`` (nav_msgs/Odometry: a
pose to track with its body velocity, whose feed-forward the law adds;
both topics need ``setpoint_from_topic``); publishes ``desired_wrench``
(geometry_msgs/Wrench) on every odometry message, and from a timer at ``rate``
Hz while no odometry arrives. With thrusters in the vehicle profile each
wrench is also allocated: ``thrusters/thrust`` (N) and ``thrusters/pwm`` (us),
std_msgs/Float64MultiArray in motor order, go out with it. The node starts
disarmed (zero wrench) unless
``arming.required`` is false; service ``arm`` (std_srvs/SetBool) and the pad's
arm combination arm and disarm it. Status for pilots and GUIs:
``controller/setpoint`` (PoseStamped), ``controller/error`` (z, Float64MultiArray)
and ``controller/status`` (JSON in std_msgs/String).

All control math and every decision (watchdogs, arming, stamps, live
changes) is in :mod:`uuvctl.core` (:class:`~uuvctl.core.loop.ControlLoop`);
this module converts, validates and publishes. Timeouts and the timer run on
the steady clock, so the node publishes a wrench and a status at ``rate``
whatever ROS time does (a jump, ``/clock`` stopping or never starting).
Parameters are checked as a whole set in the set-parameters callback and
swapped in atomically; the single-threaded executor runs that callback
between ticks, never inside one.
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped, Wrench
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Joy
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool

from uuvctl.base.validate import InputError
from uuvctl.core.config import PARAMETERS, RENAMED, ControllerConfig, build_config
from uuvctl.core.loop import STALE_REFUSAL, ControlLoop
from uuvctl.core.teleop import DOF_NAMES
from uuvctl.log.recorder import Recorder
from uuvctl.ros import convert
from uuvctl.ros.runtime import CheckedNode, Instance, Throttle, arm_command, arm_hint, refuse_twin, refuse_unknown, run

GRAPH_PERIOD = 1.0  # s between checks for other publishers on desired_wrench
CLOCK_STOPPED = 1.0  # s (steady) without /clock advancing: reported as stopped


class ControllerNode(CheckedNode):
    def __init__(self, **kwargs):
        super().__init__("controller", **kwargs)

    def _setup(self, created: float) -> None:
        for name, (default, doc) in PARAMETERS.items():
            # Dynamic typing: a YAML "20" is as good as "20.0"; build_config checks types.
            self.declare_parameter(name, default, ParameterDescriptor(description=doc, dynamic_typing=True))
        refuse_unknown(self, PARAMETERS, RENAMED)
        self._vehicles: dict = {}
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        config = build_config(values, self._vehicles)  # raises ConfigError
        self._warn = Throttle(self.get_logger())
        self._error = Throttle(self.get_logger(), "error")
        self._reported_once: set[str] = set()
        self.loop = ControlLoop(config, armed=not config.values["arming.required"], report=self._warn)
        self._clock_seen = (-1, 0.0)  # (ROS ns, steady s) when ROS time last advanced

        self._frame_id = "world"
        self._joy_axes: list[float] = []
        self._last_aux = -1e9
        self._wrench = Wrench()  # reused: building a message costs more than the law
        self._logging_interval = False
        self._wrench_publishers = 1
        self._last_graph = -1e9
        # Raw: the odometry is decoded here, by convert.odometry_from_cdr (see
        # there why). Its decoder is built now, not on the first message (0.1 s).
        convert.odometry_from_cdr(serialize_message(Odometry()))
        refuse_twin(self, created)  # before any endpoint: a second controller never touches the first's topics

        qos = QoSProfile(depth=10)  # the inputs: a late reader takes the newest, not a backlog
        # The outputs keep 100: a reliable writer keeps only its depth for a
        # reader that has not acknowledged them, so a recorder or a bag on a
        # loaded machine 10 messages behind lost wrenches (5 % of a demo's).
        out_qos = QoSProfile(depth=100)
        # No QoS-event handlers: each one is a waitable that rclpy's executor
        # walks on every wake-up, and this node must answer 1 kHz odometry.
        pub_ev = PublisherEventCallbacks(use_default_callbacks=False)
        sub_ev = SubscriptionEventCallbacks(use_default_callbacks=False)
        self.pub_wrench = self.create_publisher(Wrench, "desired_wrench", out_qos, event_callbacks=pub_ev)
        self.pub_setpoint = self.create_publisher(PoseStamped, "controller/setpoint", out_qos, event_callbacks=pub_ev)
        self.pub_error = self.create_publisher(Float64MultiArray, "controller/error", out_qos, event_callbacks=pub_ev)
        self.pub_status = self.create_publisher(String, "controller/status", out_qos, event_callbacks=pub_ev)
        self.pub_thrust = self.create_publisher(Float64MultiArray, "thrusters/thrust", out_qos, event_callbacks=pub_ev)
        self.pub_pwm = self.create_publisher(Float64MultiArray, "thrusters/pwm", out_qos, event_callbacks=pub_ev)
        self._outputs = (self.pub_wrench, self.pub_setpoint, self.pub_error, self.pub_status,
                         self.pub_thrust, self.pub_pwm)
        self._ask_rclpy()
        self._thrust_msgs = _thruster_messages(self.config.drive)
        self._allocation = None  # the last allocation (core.allocation.Allocation)
        self._saturated_time = 0.0  # s (steady clock) the allocation spent saturated
        self.create_subscription(Odometry, "odometry", self._on_odometry, qos, event_callbacks=sub_ev, raw=True)
        self.create_subscription(Joy, "joy", self._on_joy, qos_profile_sensor_data, event_callbacks=sub_ev)
        self.create_subscription(Pose, "setpoint", self._on_setpoint, qos, event_callbacks=sub_ev)
        self.create_subscription(Odometry, "reference", self._on_reference, qos, event_callbacks=sub_ev)
        self.recorder = None
        self._sync_recorder(None)
        self.create_service(SetBool, "arm", self._on_arm)
        # The ArduSub bridge's latch: a disarm by the autopilot's pilot (or a
        # restart) disarms the controller too, so that only a new arm
        # request, made after it, arms both again.
        self.disarmed_by: str | None = None
        self._bridge_latches: int | None = None
        self.create_subscription(String, "ardusub/status", self._on_bridge_status, qos, event_callbacks=sub_ev)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # The steady clock: ROS time may jump, stop or never start.
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = self.create_timer(1.0 / config.rate, self._on_timer, clock=self._steady)
        self.get_logger().info(
            f"controller ready: vehicle {config.vehicle.name}, "
            f"{'enabled' if config.operator.enabled else 'pure teleoperation'}, "
            f"frames {config.frame_convention}, pad {config.pad.name}"
        )
        if not self.armed:
            self.get_logger().warning(f"disarmed: zero wrench until armed: {arm_hint(self.get_namespace())} "
                                      "or the pad's arm combination")
        self._check_graph(time.monotonic())
        self._report_rank(None)
        self._report_unheld(None)
        self._instance = Instance(self)  # a twin a slow discovery hid from refuse_twin

    @property
    def config(self) -> ControllerConfig:
        return self.loop.config

    @property
    def armed(self) -> bool:
        return self.loop.armed

    # -- helpers ----------------------------------------------------------------
    def _ros_now(self) -> int:
        # Without use_sim_time, ROS time is the system clock (and reading it costs a tenth).
        return self.get_clock().now().nanoseconds if self._sim_time else time.time_ns()

    def _report_once(self, key: str, message: str) -> None:
        if key not in self._reported_once:
            self._reported_once.add(key)
            self.get_logger().error(message)

    def _clock_state(self, ros: int, mono: float) -> str:
        """"ros", or under use_sim_time "sim", "sim: no /clock" or "sim: stopped"."""
        if not self._sim_time:  # use_sim_time off
            return "ros"
        if ros != self._clock_seen[0]:
            self._clock_seen = (ros, mono)
        if ros == 0:
            self._warn("no-clock", "use_sim_time is set and no /clock has arrived: ROS time is not running "
                                   "(timeouts still act on the steady clock)")
            return "sim: no /clock"
        if mono - self._clock_seen[1] > CLOCK_STOPPED:
            self._warn("clock-stopped", f"/clock has not advanced for {mono - self._clock_seen[1]:.1f} s "
                                        "(timeouts still act on the steady clock)")
            return "sim: stopped"
        return "sim"

    def _ask_rclpy(self) -> None:
        """What rclpy is asked at the control rate, not on every (1 kHz)
        odometry, as each ask costs a few us: the outputs someone listens to
        (a new listener waits at most one control period for its first
        message) and whether simulated time is active (use_sim_time, set live)."""
        self._listened = {pub for pub in self._outputs if pub.get_subscription_count()}
        self._sim_time = self.get_clock().ros_time_is_active

    def _check_graph(self, mono: float) -> None:
        """Another publisher on desired_wrench (a second controller in the
        namespace?) is reported, and shown in the status."""
        self._last_graph = mono
        n = self.count_publishers(self.pub_wrench.topic_name)
        if n > 1 and n != self._wrench_publishers:
            self.get_logger().error(
                f"{n - 1} other publisher(s) on {self.pub_wrench.topic_name}: a second controller in this "
                "namespace? The thrusters would get both wrenches.")
        self._wrench_publishers = n

    # -- parameters -------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        values = dict(self.config.values)
        for p in params:
            if p.name in PARAMETERS:
                values[p.name] = p.value
        old = self.config
        try:
            config = build_config(values, self._vehicles)
            self.loop.reconfigure(config)  # ConfigError: refused in this state (nothing changed)
        except Exception as exc:  # noqa: BLE001 - any bad value is refused, never raised in a callback
            return SetParametersResult(successful=False, reason=str(exc))
        self._sync_recorder(old)
        self._report_rank(old)
        self._report_unheld(old)
        if config.drive is not None and (old.drive is None or config.drive.n != old.drive.n):
            self._thrust_msgs = _thruster_messages(config.drive)
        if config.rate != old.rate:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / config.rate, self._on_timer, clock=self._steady)
        return SetParametersResult(successful=True)

    def _report_rank(self, old: ControllerConfig | None) -> None:
        """A thruster failure that costs rank is an error, with the lost directions."""
        drive = self.config.drive
        if drive is None or drive.allocator.rank == 6:
            return
        if old is not None and old.drive is not None and old.drive.failed == drive.failed:
            return
        lost = "; ".join("[" + " ".join(f"{v:.3f}" for v in d) + "]" for d in drive.allocator.lost_directions)
        self.get_logger().error(
            f"thrusters {', '.join(map(str, drive.failed))} failed: the allocation has rank {drive.allocator.rank} "
            f"of 6; these unit wrenches (X Y Z K M N, body FRD) are out of reach: {lost}. Each wrench is given as "
            "its least-squares projection onto what is left"
            + ("" if self.config.values["allow_rank_loss"] else "; arming is refused (allow_rank_loss: false)"))

    def _report_unheld(self, old: ControllerConfig | None) -> None:
        """Position control on an axis whose Kx is zero holds nothing there: a warning, once per change."""
        axes = self.config.unheld_axes
        if axes and (old is None or old.unheld_axes != axes):
            self.get_logger().warning(
                f"position control is on for {', '.join(axes)} but gains.position is 0 there: the position is not "
                "held on those axes (set gains.position, e.g. 20.0 as in thesis 4.2)")

    def _sync_recorder(self, old: ControllerConfig | None) -> None:
        """Start, stop or move the recorder to follow logging.enabled/directory."""
        cfg = self.config
        want = cfg.values["logging.enabled"]
        same_dir = old is not None and old.values["logging.directory"] == cfg.values["logging.directory"]
        if self.recorder is not None and (not want or not same_dir):
            self._close_recorder()
        if want and self.recorder is None:
            self.recorder = Recorder(cfg.values["logging.directory"], dict(cfg.values),
                                     report=lambda m: self.get_logger().warning(m))
            if self.recorder.active:
                self.get_logger().info(f"recording to {self.recorder.session_dir}")

    def _close_recorder(self) -> None:
        for wb in self.recorder.close():
            self.get_logger().info(f"wrote {wb}")
        self.recorder = None

    def destroy_node(self):
        if self.recorder is not None:
            self._close_recorder()
        return super().destroy_node()

    # -- arming -----------------------------------------------------------------
    def _arm(self, want: bool) -> tuple[bool, str]:
        ok, message = self.loop.arm(want, time.monotonic())
        if not ok:
            return False, self._refusal()
        if want:
            self.disarmed_by = None
        self._log_arming(message)
        return True, message

    def _on_bridge_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
            latches, why = status["latches"], status["latched"]
        except (ValueError, TypeError, KeyError):
            return  # not a bridge's status: ignored
        if not isinstance(latches, int) or isinstance(latches, bool):
            return
        before, self._bridge_latches = self._bridge_latches, latches
        if before is None or latches <= before or not isinstance(why, str):
            return
        self.disarmed_by = f"ArduSub: {why}"
        if self.armed:
            self.get_logger().warning(f"{self.disarmed_by}: the controller disarms too; "
                                      f"{arm_hint(self.get_namespace())} to arm both again")
            self.loop.arm(False, time.monotonic())
            self._log_arming("disarmed")
            self.tick()

    def _log_arming(self, message: str) -> None:
        if message == "disarmed":
            self.get_logger().warning("disarmed: zero wrench")
        else:
            self.get_logger().info("armed")

    def _refusal(self) -> str:
        """Why arming was refused, and what to do."""
        why = self.loop.arm_refusal(time.monotonic())
        if why is not None and why != STALE_REFUSAL:
            return why
        return (f"refused: the controller is enabled and the odometry is stale (none accepted on "
                f"{self.resolve_topic_name('odometry')} within {self.config.odometry_timeout:g} s); "
                "start the estimator or remap it (-r odometry:=/your/odom), or retry until it "
                f"arrives with {arm_command(self.get_namespace(), '--wait 10')}")

    def _on_arm(self, request, response):
        response.success, response.message = self._arm(bool(request.data))
        self.tick()  # a disarm takes effect now, not at the next message
        return response

    def _mode_name(self) -> str:
        return self.config.mode.name if self.config.operator.enabled else "teleoperation"

    # -- inputs -----------------------------------------------------------------
    def _on_odometry(self, raw: bytes) -> None:
        """A nav_msgs/Odometry, serialized (the subscription is raw)."""
        mono, ros = time.monotonic(), self._ros_now()
        try:
            msg = convert.odometry_from_cdr(raw)
            state = convert.odometry_to_state(msg, self.config.frame_convention)
        except InputError as exc:
            self._warn("odom-bad", f"rejected odometry: {exc}; keeping the last good state")
        else:
            header = msg.header
            stamp = header.stamp
            stamp = stamp.sec * 1_000_000_000 + stamp.nanosec
            frames = (header.frame_id, msg.child_frame_id)
            # A negative variance marks a component the estimator does not know (the
            # ardusub bridge before the autopilot has a position): no loop may close on it.
            cov = msg.pose.covariance
            known = (not (cov[0] < 0 or cov[7] < 0), not cov[14] < 0)
            if self.loop.odometry(state, stamp, frames, mono, ros, known) and frames[0]:
                self._frame_id = frames[0]
        self.tick(mono, ros)  # every odometry is answered, from the last good state if this one is refused

    def _on_joy(self, msg: Joy) -> None:
        try:
            self.loop.joy(msg.axes, msg.buttons, time.monotonic())
        except ValueError as exc:
            self._report_once(f"joy:{len(msg.axes)}:{len(msg.buttons)}:{exc}", f"ignoring Joy message: {exc}")
            return
        self._joy_axes = [float(a) for a in msg.axes]

    def _on_setpoint(self, msg: Pose) -> None:
        try:
            x_d, q_d = convert.pose_to_setpoint(msg, self.config.frame_convention)
        except InputError as exc:
            self._warn("setpoint-bad", f"rejected setpoint: {exc}; keeping the last good one")
            return
        self.loop.setpoint(x_d, q_d)

    def _on_reference(self, msg: Odometry) -> None:
        """pose_d and nu_d (the twist, in the reference's body frame), as an
        estimator's odometry gives a state, and checked the same way."""
        try:
            x_d, q_d, nu_d = convert.odometry_to_state(msg, self.config.frame_convention)
        except InputError as exc:
            self._warn("reference-bad", f"rejected reference: {exc}; keeping the last good one")
            return
        stamp = msg.header.stamp
        self.loop.reference(x_d, q_d, nu_d, stamp.sec * 1_000_000_000 + stamp.nanosec, time.monotonic())

    def _on_timer(self) -> None:
        mono = time.monotonic()
        if self.loop.timer_due(mono, self._ros_now()):
            self.tick(mono)

    # -- the control tick ---------------------------------------------------------
    def tick(self, mono: float | None = None, ros: int | None = None) -> None:
        """One control tick. Bad input never fails it (the core refuses it);
        should a bug, the node must not die (rclpy would end the spin) and
        leave the ESCs on the last command: zero thrust goes out, with an
        error, and the next tick tries again."""
        try:
            self._tick(mono, ros)
        except Exception as exc:  # noqa: BLE001 - see above
            self._error("tick-failed", f"control tick failed ({exc!r}); commanding zero thrust")
            try:
                self._publish_outputs(np.zeros(6), *self.loop.command(np.zeros(6)), 0.0)
            except Exception as again:  # noqa: BLE001 - nothing more this node can do
                self._error("zero-failed", f"could not command zero thrust either ({again!r})")

    def _tick(self, mono: float | None, ros: int | None) -> None:
        mono = time.monotonic() if mono is None else mono
        ros = self._ros_now() if ros is None else ros
        last = self.loop.last_tick
        out = self.loop.tick(mono, ros)
        cfg, res, events = self.config, out.res, out.events
        self._publish_outputs(out.tau, out.thrust, out.pwm, out.allocation,
                              0.0 if last is None else mono - last)  # the outputs first

        if events:
            self._log_events(events, res)
        if self.recorder is not None:
            self._record(ros * 1e-9, out.tau, res)
        # Status topics at the control rate (and on events): a 1 kHz
        # estimator must not pay for them on every message.
        if events or mono - self._last_aux >= 0.9 / cfg.rate:  # 0.9: the timer's jitter must not halve it
            self._last_aux = mono
            self._ask_rclpy()
            if mono - self._last_graph >= GRAPH_PERIOD:
                self._check_graph(mono)
            clock = self._clock_state(ros, mono)  # reports a stopped /clock whether or not anyone listens
            if res.x_d is not None and self.pub_setpoint in self._listened:
                self.pub_setpoint.publish(convert.pose_stamped(
                    self.get_clock().now().to_msg(), self._frame_id, res.x_d, res.q_d, cfg.frame_convention))
            if self.pub_error in self._listened:
                self.pub_error.publish(Float64MultiArray(data=res.z.tolist()))
            if self.pub_status in self._listened:
                self._publish_status(res, out, events, clock)

    def _publish_outputs(self, tau, thrust, pwm_us, allocation, dt: float) -> None:
        """The wrench, and on thrusters its thrusts and PWM (``dt``: s since
        the last tick), each only when someone listens: a message nobody
        matched reaches no one, and a publish costs more than the law."""
        if self.pub_wrench in self._listened:
            self.pub_wrench.publish(convert.tau_to_wrench(tau, self.config.frame_convention, self._wrench))
        if allocation is None:
            return
        if self._allocation is not None and self._allocation.saturated:
            self._saturated_time += dt
        self._allocation = allocation
        thrust_msg, pwm_msg = self._thrust_msgs
        if self.pub_pwm in self._listened:  # the ESCs' input first
            pwm_msg.data = pwm_us
            self.pub_pwm.publish(pwm_msg)
        if self.pub_thrust in self._listened:
            thrust_msg.data = thrust
            self.pub_thrust.publish(thrust_msg)

    def _log_events(self, events: set, res) -> None:
        """What the pilot is told of the loop's events (arming, stale state, gain, logging)."""
        cfg = self.config
        if "armed" in events or "disarmed" in events:
            self._log_arming("armed" if "armed" in events else "disarmed")
        if "arm_refused" in events:
            self.get_logger().warning(f"arm combination: {self._refusal()}")
        if "stale" in events:
            self.get_logger().warning(
                f"odometry stale (> {cfg.odometry_timeout} s): closed loop off, joystick only")
        if "gain" in events:
            self.get_logger().info(f"stick gain {res.gain:.0%}")
        if "resumed" in events and self._last_aux > -1e9:
            self.get_logger().info("closed loop on: holding the current pose")
        if "toggle_logging" in events:
            self._logging_interval = not self._logging_interval
            if self.recorder is not None:
                done = self.recorder.toggle_interval()
                if done is not None:
                    self.get_logger().info(f"interval ended: {done} is being finished in the background")

    def _record(self, now: float, tau, res) -> None:
        """One row of table 3.1 (internal NED/FRD) per tick. Before the first
        state estimate the state columns are blank (NaN): a pure
        teleoperation session without an estimator still logs tau and the sticks."""
        nan4, nan3 = [math.nan] * 4, [math.nan] * 3
        x, q, nu = self.loop.state if self.loop.state is not None else (nan3, nan4, [math.nan] * 6)
        values = [time.time(), now, *tau, *res.z, *q,
                  *(res.q_d if res.q_d is not None else nan4), *x,
                  *(res.x_d if res.x_d is not None else nan3), *nu]
        mode = self._mode_name()
        if not self.armed:
            mode += " (disarmed)"
        elif self.config.operator.enabled and not res.closed_loop:
            mode += " (no state)" if self.loop.state is None else " (stale state)"
        self.recorder.record(values, mode, res.override, self._joy_axes)

    def _publish_status(self, res, out, events, clock: str) -> None:
        cfg = self.config
        status = {
            "mode": self._mode_name(),
            "enabled": cfg.operator.enabled,
            "closed_loop": res.closed_loop,
            "setpoint_from_topic": cfg.operator.setpoint_from_topic,
            "state_fresh": out.state_fresh,
            "joy_fresh": out.joy_fresh,
            "override": [n for n, o in zip(DOF_NAMES, res.override) if o],
            "logging_interval": self._logging_interval,
            "armed": self.armed,
            "disarmed_by": self.disarmed_by,
            "gain": round(res.gain, 3),
            "frame_convention": cfg.frame_convention,
            "clock": clock,
            "wrench_publishers": self._wrench_publishers,
            "events": sorted(events),
            "refused": [f"{n}: position unknown" for n in out.refused],
        }
        if res.x_d is not None:
            status["setpoint"] = {"position": [round(float(v), 4) for v in res.x_d],
                                  "orientation_wxyz": [round(float(v), 5) for v in res.q_d]}
        if cfg.drive is not None and self._allocation is not None:
            status.update(_allocation_status(cfg.drive, self._allocation, self._saturated_time, cfg.frame_convention,
                                             out.tau))
        self.pub_status.publish(String(data=json.dumps(status)))


def _thruster_messages(drive) -> tuple[Float64MultiArray, Float64MultiArray] | None:
    """The thrust and PWM messages, reused every tick: one element per thruster
    in motor order, the dimension labelled with what it holds."""
    if drive is None:
        return None
    return convert.motor_array("thrust_N", drive.n), convert.motor_array("pwm_us", drive.n)


def _allocation_status(drive, alloc, saturated_time: float, convention: str, tau) -> dict:
    """The status' allocation part: the achieved wrench and the residual
    (what is not given: tau - achieved), in the message convention like
    desired_wrench, the saturation flag, the rank and the authority left."""
    residual = convert.wrench_out(drive.allocator.residual(tau, alloc.achieved), convention)
    achieved = convert.wrench_out(alloc.achieved, convention)
    return {
        "saturated": bool(alloc.saturated),
        "achieved_wrench": [round(float(v), 4) for v in achieved],
        "residual_wrench": [round(float(v), 4) for v in residual],
        "rank": drive.allocator.rank,
        "lost_directions_frd": [[round(float(v), 4) for v in d] for d in drive.allocator.lost_directions],
        "saturated_time_s": round(saturated_time, 3),
        "thrusters": {"allocation": drive.mode, "voltage": drive.voltage, "failed": list(drive.failed),
                      "max_wrench_frd": _rounded(drive.max_wrench),
                      "max_wrench_frd_intact": _rounded(drive.max_wrench_intact)},
    }


def _rounded(bounds: dict) -> dict:
    return {axis: [round(lo, 3), round(hi, 3)] for axis, (lo, hi) in bounds.items()}


def main(args: list[str] | None = None) -> int:
    """Entry point for ``uuvctl controller`` and ``ros2 run uuvctl controller``."""
    return run(ControllerNode, args, "controller")


if __name__ == "__main__":
    sys.exit(main())
