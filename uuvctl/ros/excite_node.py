"""``uuvctl excite --ros``: the identification manoeuvre of
:mod:`uuvctl.sim.excitation` flown through the ArduSub bridge (SITL or a
vehicle) instead of the simulator, logged in the folder ``uuvctl
identify`` reads.

    uuvctl excite --ros --vehicle bluerov2_heavy --depth 1.5 --out DIR --ros-args -r __ns:=/rov1

In the namespace it subscribes ``odometry`` and ``ardusub/status``, arms
through ``ardusub/arm`` and publishes ``desired_wrench``: the excitation
plus the weak PD hold (eq. 2.11, HOLD_GAINS) of the pose it starts from
(at ``--depth``), computed on the odometry, at ``--rate``. First the hold
alone brings it to that pose (``--lead`` s, not logged).

It stops to neutral (a zero wrench, then disarm) on Ctrl-C, when the
odometry is older than ``--stale``, when the autopilot disarms, or when
the bridge stops streaming; what was logged is kept. Its ticks and
timeouts run on the node's clock: with ``--ros-args -p use_sim_time:=true``
on ``/clock`` (the bridge's ``publish_clock`` on SITL in lock step), so the
manoeuvre is the same at any speed-up. Each row is the
odometry's state at the tick and the wrench applied from it to the next:
the wrench the bridge's allocator achieves for the command at the battery
voltage ArduSub reports (``ardusub/status``; the profile's voltage until
then), with each thruster's thrust and PWM through the T200 model, as the
bridge sends them. Where the bridge flies ``manual_control`` (no thruster
outputs) it is the commanded wrench.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

STATUS_TIMEOUT = 5.0  # s without ardusub/status: the bridge is gone
CLOCK_STALL = 5.0  # wall s without /clock advancing (use_sim_time): the plant is gone


class Stop(Exception):
    """A failsafe: the reason, one line."""


def _parser():
    from uuvctl.app import excite

    ap = argparse.ArgumentParser(prog="uuvctl")
    sub = ap.add_subparsers()
    excite.add_parser(sub)
    cmd = sub.choices["excite"]
    cmd.prog = "uuvctl excite --ros"
    return ap


def main(argv: list[str] | None = None) -> int:
    from uuvctl.app import excite
    from uuvctl.ros import runtime

    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = runtime.split_ros_args(argv)
    ap = _parser()
    args = ap.parse_args(["excite", *own])
    parser = args.parser
    args.ros = True
    if args.lead < 0 or args.wait <= 0:
        parser.error("--lead must be >= 0 and --wait > 0 s")
    vehicle, _, spec, _, out, columns, n, meta = excite.plan(args, parser)
    meta.update(plant="ros", noise=None, state="the bridge's odometry (NED)",
                wrench="the bridge's allocation of the command at the reported battery voltage (on thrusters: "
                "T f, f from the PWM through the T200 model); the command itself on manual_control",
                stop=None)
    try:
        log = excite.Log(out, columns, meta, args.rate)
    except OSError as exc:
        print(f"uuvctl excite: cannot write to {out}: {exc}", file=sys.stderr)
        return 1
    import rclpy

    runtime.init(["uuvctl excite", *ros_args])
    node = rclpy.create_node("uuvctl_excite")
    flight = Flight(node, vehicle, spec, args, log, n)
    flight.start()
    code, stop = 0, None
    try:
        flight.run()
    except KeyboardInterrupt:
        code, stop = 130, "Ctrl-C"
    except Stop as exc:
        code, stop = 1, str(exc)
    finally:
        flight.neutral()
        flight.flush()  # every row flown is kept
        log.close(**({"complete": True} if code == 0 else {"stop": stop}))
        flight.stop_spinning()
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    where = out / excite.LOG_NAME
    if code == 0:
        print(f"wrote {where} ({log.flown:.1f} s at {args.rate:g} Hz) and {out / excite.META_NAME}")
    elif code == 130:
        print(f"uuvctl excite: interrupted (Ctrl-C); stopped to neutral; kept {log.flown:.1f} s in {where}",
              file=sys.stderr)
    else:
        print(f"uuvctl excite: stopped to neutral: {stop}; kept {log.flown:.1f} s in {where}", file=sys.stderr)
    return code


class Flight:
    def __init__(self, node, vehicle, spec, args, log, n: int):
        from geometry_msgs.msg import Wrench
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile
        from std_msgs.msg import String

        from uuvctl.core.control import ATTITUDE, FULL, PDController
        from uuvctl.sim.excitation import HOLD_GAINS

        self.node, self.vehicle, self.spec, self.args, self.log, self.n = node, vehicle, spec, args, log, n
        self.sim_time = bool(node.get_parameter("use_sim_time").value)
        self.pub = node.create_publisher(Wrench, "desired_wrench", QoSProfile(depth=10))
        self.state = None  # (time received on the node's clock, x, q, nu)
        self.status: dict = {}
        self.status_at = None
        self.armed = False
        node.create_subscription(Odometry, "odometry", self._odom, QoSProfile(depth=10))
        node.create_subscription(String, "ardusub/status", self._status, 10)
        self.law = None if args.hold == "none" else PDController(vehicle.g, HOLD_GAINS,
                                                                 FULL if args.hold == "position" else ATTITUDE)
        self._drive = None  # (voltage, Drive)

    def _odom(self, m):
        from uuvctl.base.validate import InputError
        from uuvctl.ros.convert import odometry_to_state

        try:
            self.state = (self.now(), *odometry_to_state(m, "ned"))
        except InputError:
            pass  # a bad message is no state; staleness catches a stream of them

    def _status(self, m):
        try:
            self.status = json.loads(m.data)
            self.status_at = self.now()
        except ValueError:
            pass

    def start(self) -> None:
        """The callbacks on a thread of their own: a tick that runs late
        never leaves odometry waiting in the queue."""
        import threading

        from rclpy.executors import SingleThreadedExecutor

        self._halt = False
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._spinning = threading.Thread(target=self._spin, daemon=True)
        self._spinning.start()

    def _spin(self) -> None:
        try:
            while not self._halt:
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:  # noqa: BLE001 - shut down under it on the way out
            pass

    def stop_spinning(self) -> None:
        """Stop the callbacks' thread, and wait for it (a thread left in
        rclpy at exit aborts the process)."""
        self._halt = True
        self.executor.shutdown(timeout_sec=2.0)
        self._spinning.join(3.0)

    def now(self) -> float:
        """The node's clock, s: ROS time on use_sim_time, else monotonic."""
        if self.sim_time:
            return self.node.get_clock().now().nanoseconds * 1e-9
        return time.monotonic()

    def spin(self, seconds: float) -> None:
        """Let ``seconds`` of the node's clock pass (the callbacks run on
        their own thread)."""
        if not self.sim_time:
            time.sleep(max(0.0, seconds))
            return
        end, t, moved = self.now() + seconds, self.now(), time.monotonic()
        while t < end:
            time.sleep(0.0005)
            if self.now() > t:
                t, moved = self.now(), time.monotonic()
            elif time.monotonic() - moved > CLOCK_STALL:
                raise Stop(f"/clock has not advanced for {CLOCK_STALL:g} s (use_sim_time is set)")

    def wait(self, predicate, timeout: float, what: str) -> None:
        end = self.now() + timeout
        while not predicate():
            if self.now() > end:
                raise Stop(f"no {what} within {timeout:g} s (is `uuvctl ardusub` running in this namespace?)")
            self.spin(0.05)

    def publish(self, tau) -> None:
        from uuvctl.ros.convert import tau_to_wrench

        self.pub.publish(tau_to_wrench(tau, "ned"))

    def neutral(self) -> None:
        """A zero wrench, then disarm what this run armed."""
        try:
            for _ in range(3):
                self.publish(np.zeros(6))
                self.spin(0.02)
            if self.armed:
                from uuvctl.ros.arm import call_arm

                call_arm(self.node, False, timeout=3.0, service="ardusub/arm", spin_once=lambda: self.spin(0.05))
                self.armed = False
        except Exception:  # noqa: BLE001 - the context may be gone after Ctrl-C: the bridge's own failsafe stops it
            pass

    def applied(self, tau):
        """(wrench applied, thrusts, PWM) as the bridge allocates ``tau`` at
        the reported voltage (the T200 curve's range)."""
        from uuvctl.core.drive import Drive
        from uuvctl.mavlink.bridge import model_voltage

        if not self.n or self.status.get("output") == "manual_control":
            return tau, np.zeros(0), np.zeros(0)
        v = self.status.get("voltage") or self.vehicle.thruster_voltage
        v = round(model_voltage(float(v)), 1)  # a new allocator per 0.1 V, not per report
        if self._drive is None or self._drive[0] != v:
            self._drive = (v, Drive(self.vehicle, v))
        f, pwm, a = self._drive[1].command_floats(tau)
        return np.asarray(a.achieved), np.asarray(f), np.asarray(pwm)

    def check(self) -> None:
        now = self.now()
        if self.state is None or now - self.state[0] > self.args.stale:
            raise Stop(f"the odometry is older than {self.args.stale:g} s")
        if self.status_at is None or now - self.status_at > STATUS_TIMEOUT:
            raise Stop(f"no ardusub/status for {STATUS_TIMEOUT:g} s")
        if self.armed and not self.status.get("autopilot_armed"):
            raise Stop(f"the autopilot disarmed ({self.status.get('neutral') or self.status.get('latched')})")

    def run(self) -> None:
        from uuvctl.base import quaternion as quat
        from uuvctl.ros.arm import call_arm
        from uuvctl.sim.dynamics import pack

        args = self.args
        self.wait(lambda: self.state is not None and self.status, args.wait, "odometry and ardusub/status")
        if args.hold == "position":
            self.wait(lambda: self.status.get("position_known"), args.wait, "position from the bridge")
        ok, message = call_arm(self.node, True, timeout=20, wait=20, service="ardusub/arm",
                               spin_once=lambda: self.spin(0.05))
        if not ok:
            raise Stop(f"the bridge refused to arm: {message}")
        self.wait(lambda: self.status.get("autopilot_armed"), 15, "armed autopilot")
        self.armed = True
        _, x, q, _ = self.state
        x_d = np.array(x, dtype=float)
        if args.depth is not None:
            x_d[2] = args.depth
        q_d = quat.from_euler(0.0, 0.0, float(quat.to_euler(np.asarray(q))[2]))
        period = 1.0 / args.rate
        ticks = int(round(self.spec.duration * args.rate))
        wrench = self.spec.wrench(np.arange(ticks) / args.rate)
        lead = int(round(args.lead * args.rate))
        print(f"exciting {', '.join(self.log.meta['dofs'])} of {self.vehicle.name} through the bridge for "
              f"{self.spec.duration:g} s after {args.lead:g} s of hold", flush=True)
        self.rows = []
        t0 = self.now()
        for k in range(-lead, ticks):
            due = t0 + (k + lead) * period
            self.spin(max(0.0, due - self.now()))
            self.check()
            _, x, q, nu = self.state
            s = pack(np.asarray(x), np.asarray(q), np.asarray(nu))
            tau = wrench[k] if k >= 0 else np.zeros(6)
            if self.law is not None:
                tau = tau + self.law.compute(np.asarray(x), np.asarray(q), np.asarray(nu), x_d, q_d, period).tau
            applied, f, pwm = self.applied(tau)
            self.publish(tau)
            # A row only on an odometry of the last two ticks (it comes at the
            # tick's rate, not in step with it): a stalled plant's state seen
            # again and again would claim the vehicle stood still; the gap
            # splits the log for the fit instead.
            if k >= 0 and self.now() - self.state[0] <= 2 * period:
                self.rows.append(np.concatenate([[k * period], s, applied, f, pwm]))
                if len(self.rows) >= args.rate:  # a second at a time: an interruption loses at most that
                    self.flush()
        self.flush()

    def flush(self) -> None:
        """Write the rows not yet written (also on the way out of a stop)."""
        rows, self.rows = getattr(self, "rows", []), []
        if rows:
            self.log.write([np.array(rows)])
