"""The ROS 2 node ``simulator``: the core vehicle model as a stand-in vehicle.

Integrates the Fossen model (RK4, 1 ms) under the latest ``desired_wrench``
(zero-order hold) and publishes nav_msgs/Odometry on ``odometry`` at ``rate``
Hz: pose in world, twist in body, frame ids filled in. It owns simulated time:
with ``publish_clock`` it publishes ``/clock``, paced at ``real_time_factor``
times wall-clock, so nodes running with ``use_sim_time`` stay correct when the
simulation runs faster than real time.

A Wrench with a NaN or an infinity is refused: the previous one stays and a
throttled warning is logged.

With ``actuation: thrusters`` it flies on thrusters instead: it takes the
ESC PWM of every thruster on ``thrusters/pwm`` (std_msgs/Float64MultiArray in
motor order, as the controller publishes it), turns it into thrust with the
forward T200 model at ``thrusters.voltage`` (optionally with a lag and a slew
limit) and applies tau = T f. A PWM message of the wrong length, or with a
value that is not a finite number within 1000-2000 us, is refused likewise.
Either way it publishes what it applied: ``simulator/wrench``
(geometry_msgs/WrenchStamped, body) and, on thrusters, ``simulator/thrust``
(N per thruster, Float64MultiArray), averaged over each odometry period and
stamped with the odometry that ends it.

With ``vehicles`` (namespaces, e.g. ``/rov1 /rov2``) one node simulates a
fleet in one batch under one simulated clock: vehicle i publishes
``<ns_i>/odometry`` and listens on ``<ns_i>/desired_wrench``, and lock step
waits for every vehicle's answer.
"""

from __future__ import annotations

import collections
import sys
import time

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Wrench, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import NameValidationException
from rclpy.qos import QoSProfile
from rclpy.validate_full_topic_name import validate_full_topic_name
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64MultiArray

from uuvctl.base.validate import MAX_WRENCH
from uuvctl.core import frames
from uuvctl.core.config import boolean, choice, number
from uuvctl.core.control import Limits, saturate
from uuvctl.model.thruster_model import PWM_NEUTRAL, PWM_VALID
from uuvctl.model.vehicle import ProfileError, load_vehicle
from uuvctl.ros import convert
from uuvctl.ros.runtime import CheckedNode, Instance, Throttle, refuse_twin, refuse_unknown, run
from uuvctl.sim import kernel
from uuvctl.sim import parameters as plant_parameters
from uuvctl.sim.dynamics import pack
from uuvctl.sim.parameters import PARAMETERS
from uuvctl.sim.simulator import substeps
from uuvctl.sim.thruster_plant import ThrusterPlant

WAIT_REPORT_PERIOD = 5.0  # s between "still waiting for a controller" lines
MAX_LAG_STEPS = 2  # odometry periods the simulator may fall behind before it slows time


class SimulatorNode(CheckedNode):
    def __init__(self, **kwargs):
        super().__init__("simulator", **kwargs)

    def _setup(self, created: float) -> None:
        for name, (default, doc) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=doc, dynamic_typing=True))
        refuse_unknown(self, PARAMETERS)
        v = {name: self.get_parameter(name).value for name in PARAMETERS}
        try:
            self.vehicle = load_vehicle(v["vehicle"])
        except ProfileError as exc:
            raise ValueError(f"vehicle: {exc}") from None
        self.convention = choice(v, "frame_convention", ("ned", "enu"))
        self.rate = number(v, "rate", 0.1, 10_000.0)
        self.dt = number(v, "dt", 0.0, 0.1, lo_open=True)
        self.substeps = substeps(self.dt, self.rate)
        self.rtf = number(v, "real_time_factor", 0.0, 1000.0, lo_open=True)
        self.noise = plant_parameters.noise(v)
        force, torque = number(v, "thrust_limits.force", 0.0, MAX_WRENCH), number(v, "thrust_limits.torque", 0.0,
                                                                                  MAX_WRENCH)
        self.limits = Limits(force or None, torque or None)
        current = plant_parameters.current(v)
        self.current = frames.world_enu_to_ned(current) if self.convention == "enu" else current
        self.names = _fleet(v["vehicles"])  # topic prefixes; [""] for this node's own
        n = len(self.names)
        x0, q0 = plant_parameters.start_poses(v, n)
        if self.convention == "enu":
            x0, q0 = frames.pose_enu_to_ned(x0, q0)
        self.s = pack(x0, q0, np.zeros((n, 6)))
        self.surface = plant_parameters.surface(v)
        self.tau = np.zeros((n, 6))
        self.P = kernel.params(self.vehicle)
        self.plant = _plant(v, self.vehicle, self.limits)  # None: on the ideal wrench
        if self.plant is not None:
            self.pwm = np.full((n, self.plant.n), PWM_NEUTRAL)
            self.plant.reset((n,))
        self.applied = np.zeros((n, 6))  # the wrench of the last period (and the thrust, on thrusters)
        self.thrust = None if self.plant is None else np.zeros((n, self.plant.n))
        self.rng = np.random.default_rng(int(number(v, "seed", 0.0, 2.0**63)))
        self.world_frame = str(v["world_frame"])
        # One name per body: each vehicle's own namespace (a fleet's, or this node's) prefixes it.
        self.body_frames = [frames.body_frame_id(v["body_frame"], prefix or self.get_namespace())
                            for prefix in self.names]
        self.publish_clock = boolean(v, "publish_clock")
        kernel.rk4_hold(self.s, self.tau, self.P, self.dt, 1, None, self.surface)  # compile before time starts
        refuse_twin(self, created)  # before any endpoint: two simulators would fight over /clock and odometry

        qos = QoSProfile(depth=10)
        self.pub_odom = [self.create_publisher(Odometry, f"{ns}odometry", qos) for ns in self.names]
        self.pub_clock = self.create_publisher(ClockMsg, "/clock", QoSProfile(depth=10)) if self.publish_clock else None
        self.input_topic = "desired_wrench" if self.plant is None else "thrusters/pwm"
        for i, ns in enumerate(self.names):
            if self.plant is None:
                self.create_subscription(Wrench, f"{ns}desired_wrench", lambda m, i=i: self._on_wrench(i, m), qos)
            else:
                self.create_subscription(Float64MultiArray, f"{ns}thrusters/pwm", lambda m, i=i: self._on_pwm(i, m),
                                         qos)
        self.pub_applied = [self.create_publisher(WrenchStamped, f"{ns}simulator/wrench", qos) for ns in self.names]
        self.pub_thrust = None if self.plant is None else [
            self.create_publisher(Float64MultiArray, f"{ns}simulator/thrust", qos) for ns in self.names]
        self._warn = Throttle(self.get_logger())
        self._error = Throttle(self.get_logger(), "error")
        self.rejected = 0
        self.responses: list[list[float]] = [[] for _ in self.names]  # wall s from an odometry to the wrench
        self.unanswered = [0] * n
        self.sent_measured = 0
        self._pending = [collections.deque() for _ in self.names]
        self.stats_delay = number(v, "stats_delay", 0.0, 3600.0)
        self.stats_seconds = number(v, "stats_seconds", 0.0, 86400.0)
        self.stats_file = str(v["stats_file"])
        self.lockstep = boolean(v, "lockstep")
        self.lockstep_timeout = number(v, "lockstep_timeout", 0.0, 60.0, lo_open=True)
        self._answered = np.ones(n, dtype=bool)
        self._sent_at = 0.0
        self.lockstep_misses = 0
        self.steps = 0  # odometry periods simulated
        self._wall0 = self._first_wrench = None
        self._wait_since = self._wait_said = None  # wall time the wait for a controller began, last said
        self.slowed = 0
        self.wait_for_controller = boolean(v, "wait_for_controller")
        self.wrench_topics = [self.resolve_topic_name(f"{ns}{self.input_topic}") for ns in self.names]
        # Pace on the steady wall clock: simulated time is ours to make.
        period = 1.0 / (self.rate * self.rtf)
        self.timer = self.create_timer(min(period, 0.02), self._on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"simulating {self.vehicle.name}" + (f" x{n} ({', '.join(self.names)})" if self.names != [""] else "")
            + f" at {self.rate:g} Hz odometry, x{self.rtf:g} real time, frames {self.convention}"
            + ("" if self.plant is None else f", on {self.plant.n} thrusters at {self.plant.voltage:g} V"))
        self._instance = Instance(self)  # a twin a slow discovery hid from refuse_twin

    def _refuse(self, i: int, kind: str, what: str) -> None:
        """A bad input: counted, warned about (throttled per kind), the previous one kept."""
        self.rejected += 1
        self._warn(kind, f"refused {what}{' for ' + self.names[i].rstrip('/') if self.names[i] else ''} "
                         f"({self.rejected} so far); keeping the previous one")

    def _on_wrench(self, i: int, msg: Wrench) -> None:
        tau = convert.wrench_to_tau(msg, self.convention)
        if not np.all(np.isfinite(tau)):
            return self._refuse(i, "wrench", "a wrench with NaN or infinite values")
        if np.max(np.abs(tau)) > MAX_WRENCH:
            return self._refuse(i, "wrench-size", f"a wrench of {np.max(np.abs(tau)):.3g} (beyond {MAX_WRENCH:g} "
                                                  "N or N m)")
        self.tau[i] = saturate(tau, self.limits)[0] if self.limits.active else tau
        self._answered_by(i)

    def _on_pwm(self, i: int, msg: Float64MultiArray) -> None:
        pwm = np.array(msg.data, dtype=float)
        if pwm.shape != (self.plant.n,):
            return self._refuse(i, "pwm-size",
                                f"a PWM message of {pwm.size} values (the vehicle has {self.plant.n} thrusters)")
        if not np.all((pwm >= PWM_VALID[0]) & (pwm <= PWM_VALID[1])):  # also NaN
            return self._refuse(i, "pwm-range",
                                f"a PWM message with values outside {PWM_VALID[0]:g}-{PWM_VALID[1]:g} us")
        self.pwm[i] = pwm
        self._answered_by(i)

    def _answered_by(self, i: int) -> None:
        """Vehicle i has its controller's answer to the last odometry."""
        self._answered[i] = True
        if self._first_wrench is None:
            self._first_wrench = time.monotonic()
        if self._pending[i]:  # answers the oldest odometry still waiting, as the vehicle sees it
            self.responses[i].append(time.monotonic() - self._pending[i].popleft())
        if self.lockstep and self._answered.all():
            self._on_timer()  # go on at once, rather than at the next timer tick

    def _say_waiting(self, now: float) -> None:
        """While time is held for a controller: say so at once, then every
        WAIT_REPORT_PERIOD seconds with how long it has been."""
        if self._wait_since is None:
            self._wait_since, self._wait_said = now, now
            self.get_logger().info(
                f"waiting for a controller: simulated time stays at 0 until {', '.join(self.wrench_topics)} "
                "has a publisher (wait_for_controller: false starts at once)")
        elif now - self._wait_said >= WAIT_REPORT_PERIOD:
            self._wait_said = now
            self.get_logger().warning(f"still waiting for a controller on {', '.join(self.wrench_topics)} "
                                      f"({now - self._wait_since:.0f} s); is it in the same namespace?")

    @property
    def sim_time(self) -> float:
        return self.steps / self.rate

    def _on_timer(self) -> None:
        now = time.monotonic()
        if self._wall0 is None:
            # Time starts once a controller is there: a vehicle left without a
            # wrench would drift before anyone could catch it.
            if self.wait_for_controller and any(self.count_publishers(t) == 0 for t in self.wrench_topics):
                self._say_waiting(now)
                return
            if self._wait_since is not None and now - self._wait_since >= WAIT_REPORT_PERIOD:
                self.get_logger().info(f"a controller is there after {now - self._wait_since:.0f} s: "
                                       "simulated time starts")
            self._wall0 = now
        due = int((now - self._wall0) * self.rtf * self.rate) - self.steps
        if due > MAX_LAG_STEPS:
            # Behind: slow simulated time down rather than integrate many
            # periods without reading the wrenches sent in between.
            self._wall0 += (due - 1) / (self.rtf * self.rate)
            due = 1
            self.slowed += 1
            if self.slowed == 1 or self.slowed % 500 == 0:
                self.get_logger().warning(
                    f"cannot keep x{self.rtf:g} real time; simulated time runs slower ({self.slowed} slips)")
        for _ in range(max(0, due)):
            if self.lockstep and not self._answered.all():
                if now - self._sent_at < self.lockstep_timeout:
                    # Hold simulated time until the controller has answered.
                    self._wall0 = now - self.steps / (self.rtf * self.rate)
                    return
                self.lockstep_misses += 1
                if self.lockstep_misses == 1 or self.lockstep_misses % 100 == 0:
                    silent = [self.names[j].rstrip("/") for j in np.flatnonzero(~self._answered) if self.names[j]]
                    self.get_logger().warning(
                        f"no wrench{' from ' + ', '.join(silent) if silent else ''} within "
                        f"{self.lockstep_timeout:g} s of an odometry ({self.lockstep_misses} times); "
                        "going on with the last one")
            self._advance()
            self.steps += 1
            self._publish()
            self._answered[:], self._sent_at = False, now

    def _advance(self) -> None:
        """One odometry period; a vehicle whose state went non-finite (it
        should not: the inputs are bounded) keeps its last good state, and
        says so, so no NaN is ever published."""
        before = self.s.copy()
        self._integrate()
        bad = ~np.all(np.isfinite(self.s), axis=1)
        if bad.any():
            self.s[bad] = before[bad]
            self.s[bad, 7:13] = 0.0  # at rest: a velocity that led there is no good
            for i in np.flatnonzero(bad):
                self._error(f"state-{i}", f"the simulated state of vehicle {self.names[i] or 'this'} went "
                                          "non-finite; holding its last good pose, at rest")

    def _integrate(self) -> None:
        """One odometry period under the held wrench, or the held PWM."""
        if self.plant is None:
            self.s = kernel.rk4_hold(self.s, self.tau, self.P, self.dt, self.substeps, self.current, self.surface)
            self.applied = self.tau.copy()
        else:  # the wrench of the period: the mean thrust's (it moves within the period with lag or slew)
            self.s, self.thrust, self.applied = self.plant.advance(self.s, self.pwm, self.P, self.dt, self.substeps,
                                                               self.current, self.surface)

    def _stamp(self) -> TimeMsg:
        if self.pub_clock is None:
            # No /clock of ours: the other nodes run on the ROS (wall) clock,
            # so stamp as a real estimator would.
            return self.get_clock().now().to_msg()
        sec, frac = divmod(self.sim_time, 1.0)
        return TimeMsg(sec=int(sec), nanosec=int(round(frac * 1e9)) % 1_000_000_000)

    def _publish(self) -> None:
        stamp = self._stamp()
        if self.pub_clock is not None:
            self.pub_clock.publish(ClockMsg(clock=stamp))
        states = self.noise.apply(self.s, self.rng) if self.noise.active else self.s
        timed = self._timed(time.monotonic())
        if timed:
            self.sent_measured += 1
        for i, s in enumerate(states):
            self.pub_odom[i].publish(convert.state_to_odometry(
                s[0:3], s[3:7], s[7:13], self.convention, stamp, self.world_frame, self.body_frames[i]))
            self._publish_applied(i, stamp)
            now, pending = time.monotonic(), self._pending[i]
            while pending and now - pending[0] > 1.0 / self.rate:
                pending.popleft()  # not answered within an odometry period
                self.unanswered[i] += 1
            if timed:
                pending.append(now)

    def _timed(self, now: float) -> bool:
        """Whether an odometry sent now is timed: from stats_delay after the
        controller first answers, for stats_seconds (0: until exit), so a
        controller stopped before this node is not counted as silent."""
        if self._first_wrench is None:
            return False
        since = now - self._first_wrench - self.stats_delay
        return since >= 0.0 and (self.stats_seconds == 0.0 or since < self.stats_seconds)

    def _publish_applied(self, i: int, stamp) -> None:
        """What vehicle i was given over the period that ends at ``stamp``."""
        w = WrenchStamped()
        w.header.stamp, w.header.frame_id = stamp, self.body_frames[i]
        convert.tau_to_wrench(self.applied[i], self.convention, w.wrench)
        self.pub_applied[i].publish(w)
        if self.pub_thrust is not None:
            m = convert.motor_array("thrust_N", self.plant.n)
            m.data = self.thrust[i].tolist()
            self.pub_thrust[i].publish(m)

    def response_stats(self) -> dict:
        """The controllers' response times; one vehicle's figures, or one
        entry per namespace for a fleet."""
        per = {}
        for name, responses, unanswered in zip(self.names, self.responses, self.unanswered):
            lat = np.array(responses) * 1e3
            per[name.rstrip("/")] = {
                "odometry_sent": self.sent_measured, "answered": int(lat.size), "unanswered": unanswered,
                "p50_ms": float(np.percentile(lat, 50)) if lat.size else None,
                "p99_ms": float(np.percentile(lat, 99)) if lat.size else None,
                "max_ms": float(lat.max()) if lat.size else None, "slips": self.slowed,
            }
        return per[""] if self.names == [""] else per

    def destroy_node(self):
        path = self.stats_file
        if path:
            import json

            with open(path, "w") as fh:
                json.dump(self.response_stats(), fh)
        return super().destroy_node()


def _plant(v, vehicle, limits: Limits) -> ThrusterPlant | None:
    """The simulated thrusters of ``actuation: thrusters``, validated; None on the ideal wrench."""
    if choice(v, "actuation", ("wrench", "thrusters")) == "wrench":
        return None
    if limits.active:
        raise ValueError("thrust_limits: the thrusters set the limits with actuation: thrusters; leave them at 0")
    if not vehicle.thrusters:
        raise ValueError(f"actuation: vehicle {vehicle.name!r} has no thrusters in its profile")
    return plant_parameters.thruster_plant(v, vehicle)


def _fleet(value) -> list[str]:
    """Topic prefixes ("/rov1/", ...) from the ``vehicles`` parameter; [""]
    (this node's own namespace) when it is empty."""
    names = value.replace(",", " ").split() if isinstance(value, str) else value
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"vehicles: must be namespaces (\"/rov1 /rov2\" or a list), got {value!r}")
    prefixes = ["/" + n.strip("/") + "/" for n in names]
    if any(p == "//" for p in prefixes) or len(set(prefixes)) != len(prefixes):
        raise ValueError(f"vehicles: must be distinct, non-empty namespaces, got {value!r}")
    for p in prefixes:
        try:
            validate_full_topic_name(p + "odometry")
        except NameValidationException as exc:
            raise ValueError(f"vehicles: {p.rstrip('/')!r} is not a valid namespace ({exc})") from None
    return prefixes or [""]


def main(args: list[str] | None = None) -> int:
    """Entry point for ``uuvctl simulator`` and ``ros2 run uuvctl simulator``."""
    return run(SimulatorNode, args, "simulator")


if __name__ == "__main__":
    sys.exit(main())
