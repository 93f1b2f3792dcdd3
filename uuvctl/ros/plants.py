"""The plants a :class:`~uuvctl.ros.pilot.Pilot` flies, each a
:class:`~uuvctl.sim.experiment.Plant`:

- :class:`SimPlant`: the simulator and controller nodes as ``uuvctl demo``
  starts them (one simulator for a fleet on simulated time, or one per
  vehicle on the wall clock), with what the demo records of each vehicle;
- :class:`SitlPlant`: ArduSub SITL (:class:`uuvctl.sitl.ardusub.Sitl`), the
  ardusub bridge and the controller, and an observer on SITL's SERIAL1
  whose clock and ground truth the SITL demo and the SITL fit time and
  judge the steps on.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from uuvctl.app.demo import MISSION, DemoError, Pair
from uuvctl.base import quaternion as quat
from uuvctl.ros.pilot import ControllerPlant
from uuvctl.ros.supervisor import Supervisor
from uuvctl.sim.experiment import DEMO_FLIGHT, SITL_FLIGHT, StepFlight

WATCHDOG = 5.0  # s of wall time without odometry or wrench before giving up
SIM_RATE = 50.0  # Hz, the simulator's odometry


def _stamp_s(header) -> float:
    """A message header's stamp in seconds."""
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _odom_tuple(m):
    p, o, t = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    return (_stamp_s(m.header), np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z]),
            np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z]))


class SimPlant(ControllerPlant):
    """The simulator and a controller per vehicle (``/rov1`` ... ``/rovN``),
    and, with ``record_bag``, a rosbag2 of their topics. ``wall_clock``: a
    simulator per vehicle paced by the wall clock (the fleet benchmark),
    else one for the fleet on /clock; ``start_armed``: the controllers need
    no ``arm`` call; ``sim_extra(ns)``: more parameters of a simulator."""

    def __init__(self, out: Path, rtf: float = 4.0, n_vehicles: int = 1, actuation: str = "thrusters",
                 flight: StepFlight = DEMO_FLIGHT, wall_clock: bool = False, record_bag: bool = True,
                 start_armed: bool = False, sim_extra=lambda ns: {}, progress=print):
        self.vehicles = [Pair(f"/rov{i + 1}") for i in range(n_vehicles)]
        super().__init__([v.ns for v in self.vehicles], out / "logs")
        self.out, self.rtf, self.actuation, self.flight = out, rtf, actuation, flight
        self.wall_clock, self.record_bag, self.start_armed = wall_clock, record_bag, start_armed
        self.sim_extra = sim_extra
        self.nodes = Supervisor(out / "logs", say=progress)
        self._pairs = {v.ns: v for v in self.vehicles}
        self._live = False  # the watchdog is on once the plant was ready

    @property
    def sim_time(self) -> bool:
        return not self.wall_clock

    @property
    def rtf_used(self) -> float:
        return 1.0 if self.wall_clock else self.rtf

    def _start(self, verb: str, ns: str, params: dict) -> None:
        self.nodes.start(f"{verb}{ns.replace('/', '_')}", [verb], params, ns=ns)

    def start(self) -> None:
        from uuvctl.model.vehicle import load_vehicle

        sim_time = not self.wall_clock
        # The vehicles start floating at rest at the surface, as a pool test does.
        floating = load_vehicle("bluerov2_heavy").floating_depth()
        # On simulated time the loop runs in lock step, so the results do not
        # depend on how busy the machine is.
        sim_params = {"real_time_factor": self.rtf_used, "publish_clock": sim_time, "rate": SIM_RATE,
                      "lockstep": sim_time, "actuation": self.actuation, "initial_position": [0.0, 0.0, floating]}
        fleet = sim_time and len(self.vehicles) > 1
        if fleet:
            self._start("simulator", "/fleet", {**sim_params, **self.sim_extra("/fleet"),
                                                "vehicles": list(self.namespaces)})
        for ns in self.namespaces:
            if not fleet:
                self._start("simulator", ns, {**sim_params, **self.sim_extra(ns)})
            self._start("controller", ns, {
                "use_sim_time": sim_time, "enable_controller": True, "setpoint_from_topic": True,
                "odometry_timeout": 0.5, "joy_timeout": 0.5, "arming.required": not self.start_armed,
                **self.flight.controller_params,
                "logging.enabled": True, "logging.directory": str(self.out / "controller_logs" / ns.strip("/"))})
        if self.record_bag:
            # One rosbag2 (MCAP) of every vehicle's topics, as `uuvctl record` writes it.
            from uuvctl.ros.record import DEFAULT_TOPICS

            topics = [f"{ns}/{t}" for ns in self.namespaces for t in DEFAULT_TOPICS]
            self.nodes.start("record", ["record", *topics, "--out", str(self.out / "bag")],
                             ros_args=["-p", f"use_sim_time:={'true' if sim_time else 'false'}"])

    def start_guidance(self, origin, ns: str) -> None:
        """``ns``'s guidance node, MISSION about ``origin`` (NED, m)."""
        self._start("guidance", ns, {"mission": MISSION, "origin": [float(c) for c in origin],
                                     "use_sim_time": not self.wall_clock})

    def stop(self) -> None:
        # The recorder first, the simulator last; the controllers get
        # STOP_TIMEOUT to write their workbooks, even on a loaded machine.
        self.nodes.stop()

    def check(self) -> None:
        self.nodes.check()
        if not self._live:
            return
        wall = time.monotonic()
        for v in self.vehicles:
            if wall - v.last_odom_wall > WATCHDOG:
                raise DemoError(f"no odometry on {v.ns}/odometry for {WATCHDOG:.0f} s")
            if wall - v.last_wrench_wall > WATCHDOG:
                raise DemoError(f"no wrench from {v.ns}/controller for {WATCHDOG:.0f} s")

    def attach(self, pilot) -> None:
        """Record each vehicle's topics into its :class:`Pair`."""
        from geometry_msgs.msg import PoseStamped, Wrench, WrenchStamped
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64MultiArray, String

        from uuvctl.ros.convert import wrench_to_tau

        super().attach(pilot)
        node, qos, now = pilot.node, pilot.qos, pilot.now
        for v in self.vehicles:
            def on_odom(m, v=v):
                v.odom.append(_odom_tuple(m))
                v.last_odom_wall = time.monotonic()

            def on_wrench(m, v=v):
                v.wrench.append((now(), wrench_to_tau(m, "ned")))  # as published, no frame change
                v.last_wrench_wall = time.monotonic()

            def on_applied(m, v=v):  # stamped with the simulator's time, received on the pilot's
                v.applied.append((_stamp_s(m.header), wrench_to_tau(m.wrench, "ned")))
                v.applied_at.append(now())

            def on_held(m, v=v):  # stamped with the controller's (simulated) time
                p, o = m.pose.position, m.pose.orientation
                v.held.append((_stamp_s(m.header), np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z])))

            def on_status(m, v=v):
                s = json.loads(m.data)
                if "saturated" in s:
                    v.allocation.append((now(), bool(s["saturated"]), float(s["saturated_time_s"])))

            for topic, msg_type, callback in (
                ("odometry", Odometry, on_odom),
                ("controller/setpoint", PoseStamped, on_held),
                ("desired_wrench", Wrench, on_wrench),
                ("thrusters/thrust", Float64MultiArray, lambda m, v=v: v.thrust_cmd.append((now(), list(m.data)))),
                ("thrusters/pwm", Float64MultiArray, lambda m, v=v: v.pwm.append((now(), list(m.data)))),
                ("simulator/thrust", Float64MultiArray, lambda m, v=v: v.thrust.append((now(), list(m.data)))),
                ("simulator/wrench", WrenchStamped, on_applied),
                ("controller/status", String, on_status),
            ):
                node.create_subscription(msg_type, f"{v.ns}/{topic}", callback, qos)

    def mission_log(self, ns: str) -> tuple[list, list]:
        return self._pairs[ns].reference, self._pairs[ns].guidance

    def now(self) -> float:
        return self.pilot.now()  # the pilot runs on the simulator's /clock

    def behind(self, t: float) -> bool:
        return any(not v.odom or v.odom[-1][0] < t - 1e-6 for v in self.vehicles)

    def state(self, ns: str) -> tuple[np.ndarray, np.ndarray]:
        _, x, q, _ = self._pairs[ns].state()
        return x, q

    def ready(self) -> bool:
        self._live = all(v.odom and v.wrench for v in self.vehicles) and self.now() > 0
        return self._live

    def setpoint(self, ns: str, x_d, q_d) -> None:
        super().setpoint(ns, x_d, q_d)
        self._pairs[ns].setpoints.append((self.pilot.now(), np.array(x_d, dtype=float), np.array(q_d, dtype=float)))


class SitlPlant(ControllerPlant):
    """ArduSub SITL, the bridge and the controller in ``/rov1``, and an
    observer on SERIAL1. Its clock is the autopilot's (ATTITUDE's
    time_boot_ms), so a slower-than-asked simulation changes no duration;
    its state is the bridge's estimate, the one the controller flies on."""

    arm_timeout = arm_wait = 20.0  # s: the bridge arms ArduSub with the controller

    def __init__(self, out: Path, speedup: float, binary: str | None, progress=print,
                 flight: StepFlight = SITL_FLIGHT, physics: str = "submarine", vehicle: str = "bluerov2_heavy",
                 pace: bool = False):
        """``physics``: SITL's own SIM_Submarine, or ``"uuvctl"``: ``uuvctl
        sitl-physics --vehicle VEHICLE`` in lock step (:data:`uuvctl.sitl.ardusub.PHYSICS`).
        ``pace`` (on uuvctl's physics): the bridge paces the physics (its
        ``pace_port``), for flights where each odometry gets the
        controller's answer: then the loop through ROS is in lock step too."""
        from uuvctl.sitl.ardusub import Sitl, free_udp_port

        super().__init__(["/rov1"], out)
        self.out, self.progress, self.flight = out, progress, flight
        self.ns = "/rov1"
        self.nodes = Supervisor(out, ns=self.ns, say=progress)
        # In lock step SITL's clock is the only clock: the bridge publishes it
        # as /clock and every node runs on it, so a flight at --speedup, or
        # slowed down by a loaded machine, is the same flight.
        self.sim_time = physics == "uuvctl"
        self.bridge_params: dict = {}  # more parameters of the bridge
        self.paced = pace and self.sim_time
        extra = []
        if self.paced:
            port = free_udp_port()
            extra, self.bridge_params["pace_port"] = ["--pace-port", str(port)], port
        # FileNotFoundError if absent
        self.sitl = Sitl(out / "sitl", speedup=speedup, binary=binary, guard=True, physics=physics, vehicle=vehicle,
                         physics_args=extra)
        self.observer = None
        self.odometry = None
        self.track: list = []  # (stamp, x, q) of each odometry
        self.status: dict = {}  # the bridge's latest

    def start(self, controller: bool = True) -> None:
        """The observer with the truth streamed, the bridge and (unless not
        ``controller``) the controller."""
        from pymavlink.dialects.v20.common import MAVLINK_MSG_ID_ATTITUDE, MAVLINK_MSG_ID_SIM_STATE

        self.observer = self.sitl.observer()
        self.observer.interval(MAVLINK_MSG_ID_ATTITUDE, 20)  # Hz: the autopilot's clock
        self.observer.interval(MAVLINK_MSG_ID_SIM_STATE, 25)  # Hz: the ground truth
        # The bridge first, so that it is stopped last: it hands the outputs back.
        self.nodes.start("ardusub", ["ardusub"], {"connection": self.sitl.connection,
                                                  "saved_params": str(self.out / "sitl" / "saved_params.json"),
                                                  "publish_clock": self.sim_time, **self.bridge_params})
        if controller:
            self.start_controller()

    def start_controller(self) -> None:
        self.nodes.start("controller", ["controller"], {"enable_controller": True, "setpoint_from_topic": True,
                                                        "use_sim_time": self.sim_time,
                                                        **self.flight.controller_params})

    def start_guidance(self, origin) -> None:
        """The guidance node, MISSION about ``origin`` (NED, m)."""
        self.nodes.start("guidance", ["guidance"], {"mission": MISSION, "origin": [float(c) for c in origin],
                                                    "use_sim_time": self.sim_time})

    @property
    def ros_args(self) -> list[str]:
        """``--ros-args`` for another node on this plant: its namespace, and SITL's clock where it is ROS time."""
        return ["--ros-args", "-r", f"__ns:={self.ns}", *(["-p", "use_sim_time:=true"] if self.sim_time else [])]

    def wall_paced(self, what: str) -> None:
        """Ready the plant for ``what``, flown by nodes that keep time: SITL
        at real time where they run on the wall clock (SIM_SPEEDUP 1); on
        SITL's own clock nothing needs to change."""
        if not self.sim_time:
            self.set_speedup(1.0, what)

    def set_speedup(self, speedup: float, what: str) -> None:
        """SITL's SIM_SPEEDUP, for ``what`` (DemoError if it does not take it)."""
        if not self.observer.set_param("SIM_SPEEDUP", float(speedup)):
            raise DemoError(f"ArduSub SITL did not take SIM_SPEEDUP {speedup:g} for {what}")

    def check(self) -> None:
        self.nodes.check()
        gone = self.sitl.check()
        if gone:
            raise DemoError(gone)

    def stop(self) -> None:
        self.nodes.stop()
        if self.observer is not None:
            self.observer.close()
        self.sitl.stop()

    def attach(self, pilot) -> None:
        from nav_msgs.msg import Odometry
        from std_msgs.msg import String

        super().attach(pilot)

        def on_odom(m):
            self.odometry = m
            self.track.append((_stamp_s(m.header), *self.state()))

        def on_status(m):
            self.status = json.loads(m.data)

        pilot.node.create_subscription(Odometry, f"{self.ns}/odometry", on_odom, pilot.qos)
        pilot.node.create_subscription(String, f"{self.ns}/ardusub/status", on_status, 10)

    def now(self) -> float:
        """The autopilot's clock: the time_boot_ms of the latest truth row."""
        if not self.observer.sim_log and not self.observer.wait(lambda: self.observer.sim_log, 10.0):
            raise DemoError(f"timed out waiting for the simulator's state; see {self.out}")
        return self.observer.sim_log[-1][0] / 1000.0

    def state(self, ns: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        p, o = self.odometry.pose.pose.position, self.odometry.pose.pose.orientation
        return np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z])

    def pose(self) -> tuple[np.ndarray, float]:
        """(position, yaw) of the estimate."""
        x, q = self.state()
        return x, float(quat.to_euler(q)[2])

    def ready(self) -> bool:
        return self.odometry is not None and bool(self.status.get("position_known"))

    def arm(self) -> None:
        super().arm()
        self.pilot.wait(lambda: self.status.get("autopilot_armed"), 15, "ArduSub to arm")
