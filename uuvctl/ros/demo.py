"""``uuvctl demo``: the simulator and the controller as separate ROS 2
processes, driven as a pilot and a path generator would, reproducing the
thesis' results chapter on the simulated BlueROV2 Heavy.

Segments (simulated time):
1. Step responses of table 4.1 / figs. 4.1-4.6 (c = 20, Kd = 5, Kx = 0,
   attitude control, setpoints on ``setpoint``): yaw 90, yaw 180, roll 90,
   pitch 90, each from level, with a return to level in between.
2. Path following of 4.2: dive to 0.4 m, then surge 10 m, with linear XY and
   Z control on (gains in :data:`PATH_GAINS`).
3. Joystick: yaw stick for 2 s, then release; the yaw where the vehicle
   stopped is held (``teleop.release: stopped``, no spring back).

The simulator flies on thrusters by default (``--actuation thrusters``): the
controller allocates each wrench and sends PWM, the simulator turns the PWM
into thrust with the T200 model; ``--actuation wrench`` applies the
controller's wrench exactly instead.

Everything lands in ``runs/<timestamp>/`` (or ``--out``): ``summary.md``,
``summary.json`` (with the thrusters' peaks, the time saturated and the
desired against the delivered wrench), ``steps.png``, ``path.png`` and the
recorded topics in ``logs/`` (CSV per topic).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.model.vehicle import load_vehicle
from uuvctl.sim import metrics as met
from uuvctl.sim.scenarios import PATH_GAINS, STEP_GAINS

STOP_TIMEOUT = 20.0  # s the nodes get to exit after SIGINT before they are killed

STEPS = (("yaw 90", (0, 0, 90)), ("yaw 180", (0, 0, 180)), ("roll 90", (90, 0, 0)), ("pitch 90", (0, 90, 0)))
STEP_TIME = 10.0  # s of simulated time per step (figs. 4.1-4.6 span about 10 s)
LEVEL_TIME = 6.0  # s back to level between steps
PATH_DEPTH, PATH_LENGTH, PATH_SPEED = 0.4, 10.0, 0.5  # m, m, m/s
JOY_STICK = 0.08  # right stick deflection for the yaw segment: a slow, careful turn of about 30 deg/s
JOY_TIME, HOLD_TIME = 2.0, 6.0
WATCHDOG = 5.0  # s of wall time without odometry or wrench before giving up
SIM_RATE = 50.0  # Hz, the simulator's odometry
# The vehicles start floating at rest at the surface, as a pool test does.
FLOATING_DEPTH = load_vehicle("bluerov2_heavy").floating_depth()


class DemoError(RuntimeError):
    pass


@dataclasses.dataclass
class Pair:
    """The demo's view of one simulator + controller pair (what it recorded of it)."""

    ns: str
    odom: list = dataclasses.field(default_factory=list)  # (t, x, q, nu)
    wrench: list = dataclasses.field(default_factory=list)  # (t, tau)
    setpoints: list = dataclasses.field(default_factory=list)  # (t, x_d, q_d)
    joy: list = dataclasses.field(default_factory=list)  # (t, axes)
    held: list = dataclasses.field(default_factory=list)  # controller/setpoint: (t, x_d, q_d)
    thrust_cmd: list = dataclasses.field(default_factory=list)  # thrusters/thrust: (t, f)
    pwm: list = dataclasses.field(default_factory=list)  # thrusters/pwm: (t, pwm)
    applied: list = dataclasses.field(default_factory=list)  # simulator/wrench: (stamp, tau)
    thrust: list = dataclasses.field(default_factory=list)  # simulator/thrust: (stamp, f)
    allocation: list = dataclasses.field(default_factory=list)  # controller/status: (t, saturated, time saturated)
    last_odom_wall: float = 0.0
    last_wrench_wall: float = 0.0

    def state(self):
        if not self.odom:
            raise DemoError(f"no odometry on {self.ns}/odometry")
        return self.odom[-1]


def _stamp_s(header) -> float:
    """A message header's stamp in seconds."""
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _odom_tuple(m):
    p, o, t = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    return (_stamp_s(m.header), np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z]),
            np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z]))


class Demo:
    def __init__(self, out: Path, rtf: float, n_vehicles: int, progress=print, actuation: str = "thrusters"):
        self.out = out
        self.rtf = rtf
        self.actuation = actuation  # how the simulator takes the controller's output
        # A fleet is simulated by one simulator node on one /clock; the fleet
        # benchmark instead runs a simulator per vehicle on the wall clock.
        self.wall_clock = False
        self.progress = progress
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self.vehicles = [Pair(f"/rov{i + 1}") for i in range(n_vehicles)]
        self.results: dict = {}
        self.record_bag = True
        self.start_armed = False  # the controllers start disarmed and are armed as a pilot would

    # -- processes --------------------------------------------------------------
    def _start(self, verb: str, ns: str, params: dict) -> None:
        import yaml

        (self.out / "logs").mkdir(parents=True, exist_ok=True)
        pfile = self.out / "logs" / f"{verb}{ns.replace('/', '_')}.params.yaml"
        pfile.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
        log = open(self.out / "logs" / f"{verb}{ns.replace('/', '_')}.log", "w")
        # Their own session: a Ctrl-C in the terminal reaches the demo only,
        # which stops them in order (stop_nodes), not mid-start with a traceback.
        proc = subprocess.Popen(
            [sys.executable, "-m", "uuvctl.cli", verb, "--ros-args", "-r", f"__ns:={ns}", "--params-file", str(pfile)],
            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True,
        )
        self.procs.append((f"{verb} {ns}", proc))

    @property
    def rtf_used(self) -> float:
        return 1.0 if self.wall_clock else self.rtf

    def start_nodes(self, sim_extra=lambda ns: {}) -> None:
        sim_time = not self.wall_clock
        # On simulated time the loop runs in lock step, so the results do not
        # depend on how busy the machine is.
        sim_params = {"real_time_factor": self.rtf_used, "publish_clock": sim_time, "rate": SIM_RATE,
                      "lockstep": sim_time, "actuation": self.actuation, "initial_position": [0.0, 0.0, FLOATING_DEPTH]}
        if sim_time and len(self.vehicles) > 1:
            self._start("simulator", "/fleet", {**sim_params, **sim_extra("/fleet"),
                                                "vehicles": [v.ns for v in self.vehicles]})
        for v in self.vehicles:
            if not (sim_time and len(self.vehicles) > 1):
                self._start("simulator", v.ns, {**sim_params, **sim_extra(v.ns)})
            self._start("controller", v.ns, {
                "use_sim_time": sim_time, "enable_controller": True, "setpoint_from_topic": True,
                "odometry_timeout": 0.5, "joy_timeout": 0.5, "arming.required": not self.start_armed, **STEP_GAINS,
                "logging.enabled": True, "logging.directory": str(self.out / "controller_logs" / v.ns.strip("/"))})
        if self.record_bag:
            # One rosbag2 (MCAP) of every vehicle's topics, as `uuvctl record` writes it.
            from uuvctl.ros.record import DEFAULT_TOPICS

            topics = [f"{v.ns}/{t}" for v in self.vehicles for t in DEFAULT_TOPICS]
            log = open(self.out / "logs" / "record.log", "w")
            self.procs.append(("recorder", subprocess.Popen(
                [sys.executable, "-m", "uuvctl.cli", "record", *topics, "--out", str(self.out / "bag"), "--ros-args",
                 "-p", f"use_sim_time:={'true' if sim_time else 'false'}"],
                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)))

    def check_processes(self) -> None:
        for name, proc in self.procs:
            code = proc.poll()
            if code is not None:
                raise DemoError(f"the {name} node exited with code {code}; see {self.out / 'logs'}")

    def stop_nodes(self) -> None:
        for _, proc in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        # Room for the controller to write its workbooks on the way out, even on a loaded machine.
        deadline = time.monotonic() + STOP_TIMEOUT
        for _, proc in self.procs:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    # -- ROS side ---------------------------------------------------------------
    def connect(self) -> None:
        import rclpy
        from geometry_msgs.msg import Pose, PoseStamped, Wrench
        from nav_msgs.msg import Odometry
        from rclpy.parameter import Parameter
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from geometry_msgs.msg import WrenchStamped

        from uuvctl.ros.convert import wrench_to_tau
        from sensor_msgs.msg import Joy
        from std_msgs.msg import Float64MultiArray, String

        self.node = rclpy.create_node(
            "uuvctl_demo", parameter_overrides=[Parameter("use_sim_time", value=not self.wall_clock)])
        qos = QoSProfile(depth=100)
        self.pubs = {}
        for v in self.vehicles:
            def on_odom(m, v=v):
                v.odom.append(_odom_tuple(m))
                v.last_odom_wall = time.monotonic()

            def on_wrench(m, v=v):
                v.wrench.append((self.now(), wrench_to_tau(m, "ned")))  # as published, no frame change
                v.last_wrench_wall = time.monotonic()

            def on_held(m, v=v):  # stamped with the controller's (simulated) time
                p, o = m.pose.position, m.pose.orientation
                v.held.append((_stamp_s(m.header), np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z])))

            self.node.create_subscription(Odometry, f"{v.ns}/odometry", on_odom, qos)
            self.node.create_subscription(PoseStamped, f"{v.ns}/controller/setpoint", on_held, qos)
            self.node.create_subscription(Wrench, f"{v.ns}/desired_wrench", on_wrench, qos)

            def on_status(m, v=v):
                s = json.loads(m.data)
                if "saturated" in s:
                    v.allocation.append((self.now(), bool(s["saturated"]), float(s["saturated_time_s"])))

            for topic, msg_type, callback in (
                ("thrusters/thrust", Float64MultiArray, lambda m, v=v: v.thrust_cmd.append((self.now(), list(m.data)))),
                ("thrusters/pwm", Float64MultiArray, lambda m, v=v: v.pwm.append((self.now(), list(m.data)))),
                ("simulator/thrust", Float64MultiArray, lambda m, v=v: v.thrust.append((self.now(), list(m.data)))),
                ("simulator/wrench", WrenchStamped,
                 lambda m, v=v: v.applied.append((_stamp_s(m.header), wrench_to_tau(m.wrench, "ned")))),
                ("controller/status", String, on_status),
            ):
                self.node.create_subscription(msg_type, f"{v.ns}/{topic}", callback, qos)
            self.pubs[v.ns] = (self.node.create_publisher(Pose, f"{v.ns}/setpoint", qos),
                               self.node.create_publisher(Joy, f"{v.ns}/joy", qos_profile_sensor_data))

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def spin_wall(self, seconds: float) -> None:
        import rclpy

        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.01)

    def wait_ready(self, timeout: float = 60.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.check_processes()
            self.spin_wall(0.1)
            if all(v.odom and v.wrench for v in self.vehicles) and self.now() > 0:
                self.arm()
                return
        raise DemoError(f"the nodes did not start within {timeout:.0f} s; see {self.out / 'logs'}")

    def arm(self) -> None:
        """Arm every controller through its ``arm`` service, as ``uuvctl arm``
        does (retried while the odometry is not yet fresh)."""
        import rclpy

        from uuvctl.ros.arm import ArmError, call_arm

        def spin_once():
            self.check_processes()
            rclpy.spin_once(self.node, timeout_sec=0.02)

        for v in self.vehicles:
            try:
                ok, message = call_arm(self.node, True, wait=10.0, service=f"{v.ns}/arm", spin_once=spin_once)
            except ArmError as exc:
                raise DemoError(str(exc)) from None
            if not ok:
                raise DemoError(f"{v.ns}/controller refused to arm: {message}")

    def set_params(self, params: dict) -> None:
        import rclpy
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        for v in self.vehicles:
            client = self.node.create_client(SetParameters, f"{v.ns}/controller/set_parameters")
            if not client.wait_for_service(timeout_sec=10.0):
                raise DemoError(f"{v.ns}/controller does not offer set_parameters")
            req = SetParameters.Request(parameters=[Parameter(k, value=val).to_parameter_msg()
                                                    for k, val in params.items()])
            future = client.call_async(req)
            end = time.monotonic() + 10
            while not future.done() and time.monotonic() < end:
                self.check_processes()
                rclpy.spin_once(self.node, timeout_sec=0.05)
            if not future.done():
                raise DemoError(f"{v.ns}/controller did not answer a parameter change")
            for r in future.result().results:
                if not r.successful:
                    raise DemoError(f"{v.ns}/controller refused {params}: {r.reason}")
            self.node.destroy_client(client)

    def publish_setpoint(self, v: Pair, x_d, q_d) -> None:
        from geometry_msgs.msg import Pose

        m = Pose()
        m.position.x, m.position.y, m.position.z = (float(a) for a in x_d)
        m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z = (float(a) for a in q_d)
        self.pubs[v.ns][0].publish(m)
        v.setpoints.append((self.now(), np.array(x_d, dtype=float), np.array(q_d, dtype=float)))

    def publish_joy(self, v: Pair, axes: list[float], buttons: list[int] | None = None) -> None:
        from sensor_msgs.msg import Joy

        m = Joy()
        m.header.stamp = self.node.get_clock().now().to_msg()
        m.axes, m.buttons = [float(a) for a in axes], buttons or [0] * 11
        self.pubs[v.ns][1].publish(m)
        v.joy.append((self.now(), list(axes)))

    def run_for(self, seconds: float, each=None, period: float = 0.1) -> tuple[float, float]:
        """Advance ``seconds`` of (simulated) time, calling ``each(t)`` every
        ``period``. Returns (start, end) times. Watches the nodes throughout."""
        import rclpy

        t0 = self.now()
        next_call = t0
        while True:
            t = self.now()
            if t >= t0 + seconds:
                return t0, t
            if each is not None and t >= next_call:
                each(t)
                next_call = t + period
            rclpy.spin_once(self.node, timeout_sec=0.005)
            self.check_processes()
            wall = time.monotonic()
            for v in self.vehicles:
                if wall - v.last_odom_wall > WATCHDOG:
                    raise DemoError(f"no odometry on {v.ns}/odometry for {WATCHDOG:.0f} s")
                if wall - v.last_wrench_wall > WATCHDOG:
                    raise DemoError(f"no wrench from {v.ns}/controller for {WATCHDOG:.0f} s")

    # -- the scenario -----------------------------------------------------------
    def hold(self, x_d, q_d, seconds):
        def each(t):
            for v in self.vehicles:
                self.publish_setpoint(v, x_d(v) if callable(x_d) else x_d, q_d)
        return self.run_for(seconds, each)

    def press_b(self) -> None:
        """The pilot's B: start or end a logging interval (thesis 3.1.4). The
        pad is silent in between, so it is first seen released (a button
        counts only as a press after a release)."""
        for buttons in ([0] * 11, [0, 1] + [0] * 9, [0] * 11):
            for v in self.vehicles:
                self.publish_joy(v, [0.0] * 8, buttons)
            self.spin_wall(0.02)

    def scenario(self) -> None:
        level = np.array([1.0, 0, 0, 0])
        steps = self.results["steps"] = {}  # filled as each step ends: an interrupted run keeps them
        for name, rpy in STEPS:
            self.progress(f"[demo] step {name} (c = 20, Kd = 5, Kx = 0) ...")
            q_d = quat.from_euler(*np.radians(rpy))
            self.press_b()  # one interval workbook per step, as the thesis' pilots did
            steps[name] = (self.hold(lambda v: v.state()[1], q_d, STEP_TIME), q_d)
            self.press_b()
            self.hold(lambda v: v.state()[1], level, LEVEL_TIME)

        self.progress(f"[demo] path: dive to {PATH_DEPTH} m, then surge {PATH_LENGTH} m "
                      f"(Kx = {PATH_GAINS['gains.position']}, Kd = {PATH_GAINS['gains.damping']}) ...")
        self.set_params({"linear_control_z": True, "linear_control_xy": True, **PATH_GAINS})
        starts = {v.ns: v.state()[1].copy() for v in self.vehicles}
        t_start = self.now()
        dive_time = 4.0
        surge_time = PATH_LENGTH / PATH_SPEED

        def path_point(v, t):
            p0 = starts[v.ns]
            s = t - t_start
            z = p0[2] + (PATH_DEPTH - p0[2]) * min(1.0, s / dive_time)
            north = p0[0] + PATH_LENGTH * min(1.0, max(0.0, s - dive_time - 2.0) / surge_time)
            return np.array([north, p0[1], z])

        def each(t):
            for v in self.vehicles:
                self.publish_setpoint(v, path_point(v, t), level)

        span = self.run_for(dive_time + 2.0 + surge_time + 14.0, each)
        goals = {v.ns: np.array([starts[v.ns][0] + PATH_LENGTH, starts[v.ns][1], PATH_DEPTH]) for v in self.vehicles}
        self.results["path"] = (span, goals)

        self.progress(f"[demo] joystick: yaw stick {JOY_STICK} for {JOY_TIME:g} s, then release and hold ...")
        self.set_params({"setpoint_from_topic": False})
        axes_yaw = [0.0] * 8
        axes_yaw[3] = -JOY_STICK  # right stick to the right: yaw right
        pushed = self.run_for(JOY_TIME, lambda t: [self.publish_joy(v, axes_yaw) for v in self.vehicles], 0.05)
        released = self.run_for(HOLD_TIME, lambda t: [self.publish_joy(v, [0.0] * 8) for v in self.vehicles], 0.05)
        self.results["joystick"] = (pushed, released)

    # -- outputs ----------------------------------------------------------------
    def analyse(self, v: Pair) -> dict:
        t = np.array([o[0] for o in v.odom])
        x = np.array([o[1] for o in v.odom])
        q = np.array([o[2] for o in v.odom])
        out = {"steps": self.step_metrics(v), "vehicle": v.ns}
        (p0, p1), goals = self.results["path"]
        sel = (t >= p0) & (t <= p1)
        out["path"] = {"goal_m": goals[v.ns].tolist(), "final_m": x[sel][-1].tolist(),
                       "final_error_m": float(np.linalg.norm(x[sel][-1] - goals[v.ns]))}
        pushed, (r0, r1) = self.results["joystick"]
        # The controller's held setpoint follows the vehicle while the stick
        # is moved and stops changing at the last capture (at release, or
        # where the vehicle stopped with `teleop.release: stopped`).
        held = [(h[0], quat.to_euler(h[2])[2]) for h in v.held if r0 - 1.0 <= h[0] <= r1]
        if not held:
            raise DemoError(f"{v.ns}/controller published no setpoint around the release")
        yaw_held = held[-1][1]
        t_capture = next(th for th, yh in held if abs(yh - yaw_held) < 1e-9)
        sel = (t >= t_capture) & (t <= t_capture + 5.0)
        dev = np.degrees(np.angle(np.exp(1j * (quat.to_euler(q[sel])[:, 2] - yaw_held))))
        turned = quat.to_euler(q[(t >= pushed[0]) & (t <= pushed[1])])[[0, -1], 2]
        yaw_release = quat.to_euler(q[t <= r0][-1])[2]  # the vehicle's yaw when the stick went back
        out["joystick"] = {"yaw_at_release_deg": float(np.degrees(yaw_release)),
                           "yaw_held_deg": float(np.degrees(yaw_held)),
                           "turned_deg": float(np.degrees(np.angle(np.exp(1j * (turned[1] - turned[0]))))),
                           "max_deviation_after_release_deg": float(np.abs(dev).max()),
                           "final_deviation_deg": float(dev[-1])}
        out["thrusters"] = self.analyse_thrusters(v)
        return out

    def segments(self) -> dict:
        """(start, end) of each part of the scenario, simulated time."""
        spans = [span for span, _ in self.results["steps"].values()]
        pushed, released = self.results["joystick"]
        return {"steps": (spans[0][0], spans[-1][1]), "path": self.results["path"][0],
                "joystick": (pushed[0], released[1])}

    def analyse_thrusters(self, v: Pair) -> dict:
        """What the thrusters did: the peak thrust of each (as the simulator
        applied it; the commanded one on the ideal wrench), how long the
        allocation saturated (the controller's status counts it), and the
        wrench the controller asked for against the one the vehicle got."""
        doc = {"actuation": self.actuation}
        source = v.thrust if v.thrust else v.thrust_cmd
        if source:
            doc["peak_thrust_N"] = met.peak_thrust([f for _, f in source])
            doc["peak_thrust_of"] = "simulator/thrust" if v.thrust else "thrusters/thrust (commanded)"
        if v.allocation:
            counted = np.array([a[2] for a in v.allocation])
            times = np.array([a[0] for a in v.allocation])

            def counter(t):  # the controller's running total at time t
                i = np.searchsorted(times, t, side="right") - 1
                return float(counted[i]) if i >= 0 else 0.0

            doc["time_saturated_s"] = float(counted[-1])
            doc["time_saturated_by_segment_s"] = {name: counter(t1) - counter(t0)
                                                  for name, (t0, t1) in self.segments().items()}
        if v.applied and v.wrench:
            # One sample per tick of each, over the time the simulator applied
            # a wrench: the controller's zero wrench while it waited for the
            # first odometry was flown by no one, and a slow start would make
            # more of it. A Wrench carries no stamp, so the two streams are
            # compared as wholes, not sample by sample.
            t0, t1 = v.applied[0][0], v.applied[-1][0]
            wanted = [w for t, w in v.wrench if t0 <= t <= t1] or [w for _, w in v.wrench]
            doc["wrench"] = met.wrench_comparison(wanted, [a[1] for a in v.applied], aligned=False)
        return doc

    def write_logs(self, v: Pair) -> None:
        logs = self.out / "logs"
        tag = v.ns.strip("/")
        pose = "t,x,y,z,qw,qx,qy,qz".split(",")
        for topic, header, rows in (
            ("odometry", pose + ["u", "v", "w", "p", "q", "r"], [[o[0], *o[1], *o[2], *o[3]] for o in v.odom]),
            ("desired_wrench", "t,X,Y,Z,K,M,N".split(","), [[t, *tau] for t, tau in v.wrench]),
            ("setpoint", pose, [[t, *x, *q] for t, x, q in v.setpoints]),
            ("controller_setpoint", pose, [[t, *x, *q] for t, x, q in v.held]),
            ("joy", ["t"] + [f"axis{i}" for i in range(8)], [[t, *a] for t, a in v.joy]),
            ("thrusters_thrust", ["t"] + [f"t{i + 1}" for i in range(_width(v.thrust_cmd))],
             [[t, *f] for t, f in v.thrust_cmd]),
            ("thrusters_pwm", ["t"] + [f"pwm{i + 1}" for i in range(_width(v.pwm))], [[t, *p] for t, p in v.pwm]),
            ("simulator_thrust", ["t"] + [f"t{i + 1}" for i in range(_width(v.thrust))],
             [[t, *f] for t, f in v.thrust]),
            ("simulator_wrench", "t,X,Y,Z,K,M,N".split(","), [[t, *tau] for t, tau in v.applied]),
            ("allocation", ["t", "saturated", "saturated_time_s"], [[t, int(s), c] for t, s, c in v.allocation]),
        ):
            with open(logs / f"{tag}_{topic}.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(header)
                w.writerows(rows)

    def step_metrics(self, v: Pair) -> dict:
        """Each step flown so far: its metrics (JSON-ready) and final error."""
        t = np.array([o[0] for o in v.odom])
        q = np.array([o[2] for o in v.odom])
        out = {}
        for name, ((t0, t1), q_d) in self.results.get("steps", {}).items():
            sel = (t >= t0) & (t <= t1)
            if sel.any():
                m = met.attitude_metrics(t[sel], q[sel], q_d).as_dict(True)
                m["final_error_deg"] = float(np.degrees(quat.error_angle(q_d, q[sel][-1])))
                out[name] = m
        return out

    def write_partial(self) -> str:
        """After Ctrl-C: the topic logs, and a summary of the steps flown so
        far (the controllers wrote their session workbooks as they stopped).
        Returns what was kept, in a line."""
        flown: dict = {}
        for v in self.vehicles:
            try:
                self.write_logs(v)
            except Exception:  # noqa: BLE001 - keep what can be kept, never a traceback on the way out
                pass
            flown[v.ns] = self.step_metrics(v)
        names = list(self.results.get("steps", {}))
        (self.out / "summary.json").write_text(json.dumps({"interrupted": True, "steps_flown": flown,
                                                           "real_time_factor": self.rtf_used}, indent=2) + "\n")
        lines = ["# uuvctl demo (interrupted)", "",
                 f"Interrupted with Ctrl-C after {len(names)} of {len(STEPS)} steps.", ""]
        if names:
            lines += ["| vehicle | step | rise 10-90 % [s] | overshoot [%] | 2 % settling [s] | final error [deg] |",
                      "|---|---|---|---|---|---|"]
            for ns, steps in flown.items():
                for name, m in steps.items():
                    lines.append(f"| {ns} | {name} | {_f(m.get('rise_time_s'))} | {_f(m.get('overshoot_pct'), '.1f')} | "
                                 f"{_f(m.get('settling_time_s'))} | {m['final_error_deg']:.2f} |")
        (self.out / "summary.md").write_text("\n".join(lines) + "\n")
        return (f"kept {self.out}: the topic logs, the controllers' session workbooks and a summary of "
                f"{len(names)} of {len(STEPS)} steps")

    def write_outputs(self) -> list[dict]:
        from uuvctl.app import plots

        analyses = []
        for v in self.vehicles:
            self.write_logs(v)
            analyses.append(self.analyse(v))
        v, a = self.vehicles[0], analyses[0]
        t = np.array([o[0] for o in v.odom])
        q = np.array([o[2] for o in v.odom])
        x = np.array([o[1] for o in v.odom])
        panels = []
        for name, ((t0, t1), q_d) in self.results["steps"].items():
            sel = (t >= t0) & (t <= t1)
            panels.append((plots.metrics_title(f"{v.ns} {name}", a["steps"][name]), t[sel] - t0, q[sel], q_d))
        plots.save_response_grid(self.out / "steps.png", panels)
        (p0, p1), goals = self.results["path"]
        sel = (t >= p0) & (t <= p1)
        ts = np.array([s[0] for s in v.setpoints])
        xs = np.array([s[1] for s in v.setpoints])
        ssel = (ts >= p0) & (ts <= p1)
        plots.save_path(self.out / "path.png", x[sel], xs[ssel],
                        f"{v.ns}: dive to {PATH_DEPTH} m, surge {PATH_LENGTH} m; final error "
                        f"{a['path']['final_error_m'] * 100:.1f} cm")
        (self.out / "summary.json").write_text(json.dumps(
            {"vehicles": analyses, "step_gains": STEP_GAINS, "path_gains": PATH_GAINS,
             "real_time_factor": self.rtf_used, "actuation": self.actuation}, indent=2) + "\n")
        (self.out / "summary.md").write_text(summary_markdown(analyses, self.rtf_used))
        return analyses


def _width(rows) -> int:
    return len(rows[0][1]) if rows else 0


def _f(v, spec=".2f") -> str:
    return "n/a" if v is None else format(v, spec)


def summary_markdown(analyses: list[dict], rtf: float) -> str:
    lines = ["# uuvctl demo", "",
             f"Simulated BlueROV2 Heavy (`bluerov2_heavy`), simulator and controller as separate ROS 2 "
             f"processes, real-time factor {rtf:g}.", "",
             "## Step responses (thesis table 4.1: c = 20, Kd = 5, Kx = 0, attitude control)", "",
             "| vehicle | step | rise 10-90 % [s] | overshoot [%] | 2 % settling [s] | steady-state error [deg] "
             "| final error [deg] |",
             "|---|---|---|---|---|---|---|"]
    for a in analyses:
        for name, m in a["steps"].items():
            lines.append(f"| {a['vehicle']} | {name} | {_f(m['rise_time_s'])} | {_f(m['overshoot_pct'])} | "
                         f"{_f(m['settling_time_s'])} | {_f(m['steady_state_error_deg'], '.3f')} | "
                         f"{_f(m['final_error_deg'], '.3f')} |")
    lines += ["", f"## Path following (thesis 4.2): dive to {PATH_DEPTH} m, then surge {PATH_LENGTH} m", "",
              f"Linear XY and Z control on; Kx = {PATH_GAINS['gains.position']} N/m, c = "
              f"{PATH_GAINS['gains.attitude']} N m, Kd = {PATH_GAINS['gains.damping']}; the setpoint moves at "
              f"{PATH_SPEED} m/s.", "",
              "| vehicle | goal (N, E, D) [m] | final (N, E, D) [m] | final position error [m] |", "|---|---|---|---|"]
    for a in analyses:
        p = a["path"]
        lines.append(f"| {a['vehicle']} | {', '.join(f'{c:.3f}' for c in p['goal_m'])} | "
                     f"{', '.join(f'{c:.3f}' for c in p['final_m'])} | {p['final_error_m']:.4f} |")
    lines += ["", f"## Joystick: yaw stick {JOY_STICK} for {JOY_TIME:g} s, then release", "",
              "| vehicle | turned [deg] | yaw at release [deg] | yaw held [deg] | largest deviation from the held "
              "yaw in the next 5 s [deg] | deviation after 5 s [deg] |", "|---|---|---|---|---|---|"]
    for a in analyses:
        j = a["joystick"]
        lines.append(f"| {a['vehicle']} | {j['turned_deg']:.1f} | {j['yaw_at_release_deg']:.2f} | "
                     f"{j['yaw_held_deg']:.2f} | {j['max_deviation_after_release_deg']:.3f} | "
                     f"{j['final_deviation_deg']:.3f} |")
    lines += thrusters_markdown(analyses)
    lines += ["", "Recorded topics: `bag/` (rosbag2, MCAP, every vehicle: `ros2 bag play bag`, Foxglove, "
              "PlotJuggler) and `logs/` (CSV per topic and vehicle); node logs beside them. The controller's own "
              "log is in `controller_logs/`: `session.xlsx` and one `interval_<n>.xlsx` per step (B pressed at "
              "its start and end); try `uuvctl compare` on one.", ""]
    return "\n".join(lines)


def thrusters_markdown(analyses: list[dict]) -> list[str]:
    """The summary's thruster part: peaks per motor, time saturated, and the
    wrench asked for against the one delivered."""
    on = analyses[0]["thrusters"]["actuation"] == "thrusters"
    lines = ["", "## Thrusters", "",
             "On thrusters: the controller allocates each wrench and sends the PWM; the simulator turns it "
             "into thrust with the T200 model and applies tau = T f." if on else
             "On the ideal wrench: the simulator applies the controller's wrench exactly; the thrust below is "
             "what the controller commanded.", "",
             "| vehicle | motor | most reverse thrust [N] | most forward thrust [N] |", "|---|---|---|---|"]
    for a in analyses:
        for k, (lo, hi) in enumerate(a["thrusters"].get("peak_thrust_N", [])):
            lines.append(f"| {a['vehicle']} | {k + 1} | {lo:.2f} | {hi:.2f} |")
    lines += ["", "| vehicle | time saturated [s] | in the steps [s] | in the path [s] | in the joystick "
              "segment [s] |", "|---|---|---|---|---|"]
    for a in analyses:
        t = a["thrusters"]
        seg = t.get("time_saturated_by_segment_s", {})
        lines.append(f"| {a['vehicle']} | {_f(t.get('time_saturated_s'), '.3f')} | {_f(seg.get('steps'), '.3f')} | "
                     f"{_f(seg.get('path'), '.3f')} | {_f(seg.get('joystick'), '.3f')} |")
    lines += ["", "Desired (the controller's `desired_wrench`) against delivered (what the simulator applied, "
              "`simulator/wrench`), every tick of the run [N, N m]:", "",
              "| vehicle | axis | RMS desired | RMS delivered | peak desired | peak delivered |",
              "|---|---|---|---|---|---|"]
    for a in analyses:
        for axis, w in a["thrusters"].get("wrench", {}).items():
            lines.append(f"| {a['vehicle']} | {axis} | {w['rms_desired']:.3f} | {w['rms_delivered']:.3f} | "
                         f"{w['peak_desired']:.2f} | {w['peak_delivered']:.2f} |")
    return lines


def run_on_ros(body, cleanup, kept=lambda: "") -> tuple[int, object]:
    """A demo's ROS part, for every backend: rclpy up, ``body()``, then
    ``cleanup()`` and rclpy down whatever happens. Returns (0, what body
    returned), or the exit code with its message printed: 1 for a
    DemoError, 130 for Ctrl-C (one line: ``kept()``, what was kept).
    rclpy does not take SIGINT here: a Ctrl-C is a KeyboardInterrupt in
    the demo's own code, not an invalid context in the middle of a call."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    ctrl_c = threading.Event()

    def on_sigint(signum, frame):
        ctrl_c.set()
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, on_sigint)
    interrupted = False
    try:
        return 0, body()
    except DemoError as exc:
        print(f"uuvctl demo: {exc}", file=sys.stderr)
        return 1, None
    except KeyboardInterrupt:
        interrupted = True
        return 130, None
    except Exception:  # noqa: BLE001
        # Raised inside rclpy's C++ (a message being taken), pybind11 turns
        # the KeyboardInterrupt into a RuntimeError: still a Ctrl-C.
        if not ctrl_c.is_set():
            raise
        interrupted = True
        return 130, None
    finally:
        signal.signal(signal.SIGINT, previous)
        try:
            cleanup()
        except KeyboardInterrupt:  # a second Ctrl-C: stop the nodes all the same
            cleanup()
        if rclpy.ok():
            rclpy.shutdown()
        if interrupted:
            print(f"uuvctl demo: interrupted; {kept() or 'nothing was flown yet'}", file=sys.stderr)


def run_demo(out: Path, rtf: float = 4.0, n_vehicles: int = 1, actuation: str = "thrusters") -> int:
    """Run the whole demo; returns the process exit code."""
    out.mkdir(parents=True, exist_ok=True)
    demo = Demo(out, rtf, n_vehicles, actuation=actuation)
    t_wall = time.monotonic()

    def fly():
        demo.progress(f"[demo] starting the simulator and {n_vehicles} controller(s) (x{rtf:g} real time, "
                      f"{'on thrusters' if actuation == 'thrusters' else 'on the ideal wrench'}) ...")
        demo.start_nodes()
        demo.connect()
        demo.wait_ready()
        demo.scenario()
        demo.stop_nodes()
        return demo.write_outputs()

    code, analyses = run_on_ros(fly, demo.stop_nodes, demo.write_partial)
    if code:
        return code
    a = analyses[0]
    demo.progress("[demo] results (" + a["vehicle"] + "): " + ", ".join(
        f"{k} settles to {m['final_error_deg']:.2f} deg" for k, m in a["steps"].items())
        + f"; path error {a['path']['final_error_m'] * 100:.1f} cm; yaw held within "
        f"{a['joystick']['max_deviation_after_release_deg']:.2f} deg after release"
        + (f"; thrusters saturated {a['thrusters']['time_saturated_s']:.2f} s"
           if "time_saturated_s" in a["thrusters"] else ""))
    demo.progress(f"[demo] wrote {out} in {time.monotonic() - t_wall:.0f} s of wall time")
    return 0


def _own_domain(domain: int | None) -> None:
    """Run this demo, and every process it starts, in a ROS domain of its
    own: two demos at once share namespaces and /clock otherwise."""
    from uuvctl.ros.runtime import free_domain

    current = os.environ.get("ROS_DOMAIN_ID", "0")
    if domain is None:
        domain = free_domain(avoid=int(current) if current.isdigit() else None)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    print(f"[demo] in ROS domain {domain} of its own (ROS_DOMAIN_ID={domain} to watch it)", flush=True)


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(
        prog="uuvctl demo", description=__doc__.split("\n\n")[0],
        epilog="The demo runs in a ROS domain of its own (printed at the start; --domain chooses one), so "
               "that two demos never see each other. The vehicles fly in the namespaces /rov1 ... /rovN; "
               "watch one while the demo runs with ROS_DOMAIN_ID=N uuvctl status --follow --ros-args -r "
               "__ns:=/rov1")
    ap.add_argument("--out", type=Path, help="output directory [runs/<timestamp>]")
    ap.add_argument("--rtf", type=float, default=4.0, help="real-time factor of the simulation [%(default)s]")
    ap.add_argument("--vehicles", type=int, default=1,
                    help="vehicles, each with its own controller, in one simulated fleet [%(default)s]")
    ap.add_argument("--actuation", choices=("thrusters", "wrench"), default="thrusters",
                    help="thrusters: the simulator takes the controller's PWM through the T200 model; wrench: "
                    "it applies the controller's wrench exactly [%(default)s]")
    ap.add_argument("--backend", choices=("sim", "ardusub-sitl"), default="sim",
                    help="the plant: the built-in simulator, or the real ArduSub firmware in SITL through "
                         "the ardusub bridge, compared with the built-in simulator [%(default)s]")
    ap.add_argument("--sitl", metavar="PATH",
                    help="ArduSub SITL binary (or its directory) [$UUVCTL_ARDUSUB_SITL, ../shared/ardusub-sitl]")
    ap.add_argument("--speedup", type=float, default=3.0,
                    help="ArduSub SITL's speed-up over real time, 1-5 [%(default)s]")
    ap.add_argument("--domain", type=int, metavar="N",
                    help="ROS domain id to run in [one no other ROS program on this machine uses]")
    args = ap.parse_args(argv)
    if args.domain is not None and not 0 <= args.domain <= 232:
        ap.error("--domain: a ROS domain id is 0..232")
    _own_domain(args.domain)
    if args.backend == "ardusub-sitl":
        if not 1 <= args.speedup <= 5:  # the bridge streams on the wall clock; faster outruns RC_OVERRIDE_TIME
            ap.error("--speedup: must be in [1, 5]")
        if args.vehicles != 1:
            ap.error("--vehicles: the ardusub-sitl backend flies one vehicle")
        from uuvctl.ros import demo_ardusub

        out = args.out or Path("runs") / time.strftime("%Y%m%d-%H%M%S-ardusub")
        return demo_ardusub.run(out, args.speedup, args.sitl)
    if not (math.isfinite(args.rtf) and 0 < args.rtf <= 100):
        ap.error("--rtf: must be in (0, 100]")
    if not 1 <= args.vehicles <= 64:
        ap.error("--vehicles: must be between 1 and 64")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out = args.out or Path("runs") / time.strftime("%Y%m%d-%H%M%S")
    return run_demo(out, args.rtf, args.vehicles, args.actuation)
