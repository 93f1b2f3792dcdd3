"""Helpers for ROS 2 integration tests: start uuvctl nodes as real processes
and talk to them over real DDS from a test node."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

_ns_counter = itertools.count()
ANSWER_WINDOW = 0.02  # s: under the timer's 0.9 / rate hold-off at the tests' rates (<= 40 Hz)


def unique_ns(prefix: str = "t") -> str:
    return f"/{prefix}{os.getpid()}_{next(_ns_counter)}"


def stop_process(proc: subprocess.Popen, timeout: float = 5.0) -> int:
    """SIGINT (Ctrl-C), then kill after ``timeout``; the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def ctrl_c_after(args: list[str], marker: str, delay: float = 0.0, timeout: float = 90.0,
                 merge: bool = False, env=None) -> tuple[int, str, str]:
    """``uuvctl ARGS`` in a session of its own; once a line of its output
    holds ``marker`` (and ``delay`` later), Ctrl-C as a terminal sends it:
    SIGINT to the whole process group. Returns (exit code, all of stdout,
    stderr; empty with ``merge``, which puts stderr in stdout)."""
    proc = subprocess.Popen([sys.executable, "-m", "uuvctl.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT if merge else subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    seen = []
    try:
        for line in proc.stdout:
            seen.append(line)
            if marker in line:
                break
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, "".join(seen) + out, err or ""


class NodeProcess:
    """``uuvctl VERB --ros-args -r __ns:=NS --params-file FILE [extra]`` as a subprocess."""

    def __init__(self, verb: str, tmp_path: Path, ns: str, params: dict | None = None, extra=()):
        self.ns = ns
        self.log_path = tmp_path / f"{verb}{ns.replace('/', '_')}.log"
        args = [sys.executable, "-m", "uuvctl.cli", verb, "--ros-args", "-r", f"__ns:={ns}"]
        if params:
            pfile = tmp_path / f"{verb}{ns.replace('/', '_')}.yaml"
            pfile.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
            args += ["--params-file", str(pfile)]
        args += list(extra)
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT)

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text()

    def stop(self) -> int:
        stop_process(self.proc)
        self._log.close()
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


class Harness:
    """A test-side node with publishers for a controller's inputs and
    subscribers for its outputs."""

    def __init__(self, node, ns: str, odometry_topic: str | None = None):
        from geometry_msgs.msg import Pose, Wrench
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from sensor_msgs.msg import Joy
        from std_msgs.msg import Float64MultiArray, String

        self.node, self.ns = node, ns
        qos = QoSProfile(depth=50)
        self.odom = node.create_publisher(Odometry, odometry_topic or f"{ns}/odometry", qos)
        self.joy = node.create_publisher(Joy, f"{ns}/joy", qos_profile_sensor_data)
        self.setpoint = node.create_publisher(Pose, f"{ns}/setpoint", qos)
        self.wrenches: list = []
        self.status: list = []
        self.errors: list = []
        self._subs = [
            node.create_subscription(Wrench, f"{ns}/desired_wrench", lambda m: self.wrenches.append(m), qos),
            node.create_subscription(String, f"{ns}/controller/status", lambda m: self.status.append(m.data), qos),
            node.create_subscription(Float64MultiArray, f"{ns}/controller/error", lambda m: self.errors.append(m), qos),
        ]

    def close(self) -> None:
        """Destroy this harness' endpoints: the test node lives for the whole
        run, and every endpoint left on it is one more that each later
        process has to discover."""
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        for pub in (self.odom, self.joy, self.setpoint):
            self.node.destroy_publisher(pub)
        self._subs = []

    def spin(self, seconds: float) -> None:
        import rclpy

        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.01)

    def wait_for(self, predicate, timeout: float = 10.0) -> bool:
        import rclpy

        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            rclpy.spin_once(self.node, timeout_sec=0.01)
        return predicate()

    def wait_ready(self, proc: NodeProcess, timeout: float = 20.0) -> None:
        ok = self.wait_for(
            lambda: self.odom.get_subscription_count() > 0 and len(self.wrenches) > 0
            or proc.proc.poll() is not None,
            timeout,
        )
        assert proc.proc.poll() is None, f"node exited early:\n{proc.log()}"
        assert ok, f"node not ready in {timeout} s:\n{proc.log()}"
        # Let the joy and setpoint subscriptions match as well.
        self.wait_for(lambda: self.joy.get_subscription_count() > 0 and self.setpoint.get_subscription_count() > 0, 5)

    def arm(self, want: bool = True):
        """Call the controller's ``arm`` service as ``uuvctl arm`` does;
        returns (success, message)."""
        from uuvctl.ros.arm import call_arm

        return call_arm(self.node, want, service=f"{self.ns}/arm")

    # -- inputs ---------------------------------------------------------------
    def odometry_msg(self, x=(0, 0, 0), q=(1, 0, 0, 0), nu=(0,) * 6, stamp_ns: int | None = None, frame="world"):
        from nav_msgs.msg import Odometry

        m = Odometry()
        m.header.frame_id = frame
        m.child_frame_id = "base_link"
        if stamp_ns is None:
            m.header.stamp = self.node.get_clock().now().to_msg()
        else:
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        p, o = m.pose.pose.position, m.pose.pose.orientation
        p.x, p.y, p.z = (float(v) for v in x)
        o.w, o.x, o.y, o.z = (float(v) for v in q)
        t = m.twist.twist
        t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = (float(v) for v in nu)
        return m

    def send_joy(self, axes=None, buttons=None, n_axes=8, n_buttons=11):
        from sensor_msgs.msg import Joy

        m = Joy()
        m.header.stamp = self.node.get_clock().now().to_msg()
        a = [0.0] * n_axes
        b = [0] * n_buttons
        for i, v in (axes or {}).items():
            a[i] = float(v)
        for i, v in (buttons or {}).items():
            b[i] = int(v)
        m.axes, m.buttons = a, b
        self.joy.publish(m)

    def hold_joy(self, predicate, axes=None, buttons=None, timeout: float = 10.0) -> bool:
        """Send the pad's state at a pad's 20 Hz (a dead-man lets a single
        message go stale) until ``predicate()`` holds; its last value."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.send_joy(axes, buttons)
            if self.wait_for(predicate, 0.05):
                return True
        return predicate()

    def send_setpoint(self, x, q):
        from geometry_msgs.msg import Pose

        m = Pose()
        m.position.x, m.position.y, m.position.z = (float(v) for v in x)
        m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z = (float(v) for v in q)
        self.setpoint.publish(m)

    def wrench_after(self, msg, timeout: float = 5.0) -> np.ndarray:
        """Publish odometry ``msg`` and return the wrench that answers it. A
        timer tick may publish just before the answer; the node skips its
        timer for most of a period after any tick, so the last wrench within
        ANSWER_WINDOW of the first one is the answer."""
        n = len(self.wrenches)
        self.odom.publish(msg)
        assert self.wait_for(lambda: len(self.wrenches) > n, timeout), "no wrench after odometry"
        self.spin(ANSWER_WINDOW)
        return wrench_array(self.wrenches[-1])

    def settle(self, msg, expected, tol=1e-6, timeout: float = 5.0):
        """Publish ``msg`` repeatedly until the answer equals ``expected`` (input
        messages on other topics may need a tick to arrive); returns the last."""
        end = time.monotonic() + timeout
        tau = None
        while time.monotonic() < end:
            tau = self.wrench_after(msg)
            if np.allclose(tau, expected, atol=tol):
                return tau
            self.spin(0.02)
        return tau

    def last_status(self) -> dict:
        import json

        return json.loads(self.status[-1]) if self.status else {}

    def set_params(self, node_name: str, params: dict):
        """Set parameters through the node's real set_parameters service."""
        import rclpy
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = self.node.create_client(SetParameters, f"{self.ns}/{node_name}/set_parameters")
        assert client.wait_for_service(timeout_sec=10.0), "set_parameters service not found"
        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in params.items()]
        future = client.call_async(req)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=10.0)
        self.node.destroy_client(client)
        return future.result().results


def wrench_array(w) -> np.ndarray:
    return np.array([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])


def journal(logdir: Path) -> list[tuple[float, np.ndarray, np.ndarray, list]]:
    """The rows a controller with ``logging.enabled`` has journaled so far in
    ``logdir`` (flushed every tick), each (the tick's ROS time, tau, the NED
    position x, the joystick axes as last heard). The ROS time is read with
    the tick's steady time (the system clock without use_sim_time): times
    from here are the node's own, free of the delivery to a loaded test."""
    from uuvctl.log.journal import COLUMNS, iter_journal

    path = next(Path(logdir).glob("*/session.journal.csv"), None)
    if path is None:
        return []
    x = [c for c, _ in COLUMNS].index("x_n")
    return [(r[1], np.array(r[2:8]), np.array(r[x:x + 3]), r[-1]) for r in iter_journal(path)]
