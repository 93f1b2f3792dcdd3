"""One pilot for every experiment: a ROS node that flies a
:class:`~uuvctl.sim.experiment.StepFlight` and a mission on any
:class:`~uuvctl.sim.experiment.Plant`. ``uuvctl demo`` flies it on the
simulator nodes, the SITL demo and the SITL fit on ArduSub SITL (the plants:
:mod:`uuvctl.ros.plants`).

:class:`ControllerPlant` is what those plants share: uuvctl's controller in
each namespace, commanded through its ``setpoint`` topic, its ``arm``
service and its parameters.
"""

from __future__ import annotations

import os
import time

from uuvctl.app import mission as missions
from uuvctl.app.demo import MISSION, DemoError
from uuvctl.core.mission import load_mission, moved
from uuvctl.sim.experiment import StepFlight, step_target

READY_SPIN = 0.05  # s of wall time spun between two looks at the plant while waiting for it
CATCH_UP = 5.0  # s of wall time a segment's end waits for what the plant sent up to it


def localhost_discovery() -> None:
    """Keep the experiment's ROS traffic on this machine, unless told
    otherwise: set before rclpy starts and the plant's processes do."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


class ControllerPlant:
    """The command side of a plant flown through uuvctl's controller nodes,
    one in each of ``namespaces``; a plant adds its processes, its clock
    and its state. ``where``: what an error points to (the logs)."""

    sim_time = False  # the plant's nodes run on /clock (its pilot does too)
    arm_timeout = 10.0  # s an arm call waits for its answer
    arm_wait = 10.0  # s it is retried while the controller refuses (its odometry not yet fresh)

    def __init__(self, namespaces, where):
        self.namespaces = tuple(namespaces)
        self.where = where
        self.pilot = None
        self._setpoint_pubs: dict = {}

    def attach(self, pilot) -> None:
        from geometry_msgs.msg import Pose

        self.pilot = pilot
        self._setpoint_pubs = {ns: pilot.node.create_publisher(Pose, f"{ns}/setpoint", pilot.qos)
                               for ns in self.namespaces}

    def behind(self, t: float) -> bool:
        return False

    def mission_log(self, ns: str) -> tuple[list, list]:
        """Where the pilot records ``ns``'s guidance reference and status."""
        return [], []

    def setpoint(self, ns: str, x_d, q_d) -> None:
        from geometry_msgs.msg import Pose

        from uuvctl.ros.convert import fill_pose

        self._setpoint_pubs[ns].publish(fill_pose(Pose(), x_d, q_d, "ned"))

    def arm(self) -> None:
        """Arm every controller through its ``arm`` service, as ``uuvctl arm`` does."""
        from uuvctl.ros.arm import ArmError, call_arm

        for ns in self.namespaces:
            try:
                ok, message = call_arm(self.pilot.node, True, timeout=self.arm_timeout, wait=self.arm_wait,
                                       service=f"{ns}/arm", spin_once=self.pilot.spin_checked)
            except ArmError as exc:
                raise DemoError(str(exc)) from None
            if not ok:
                raise DemoError(f"{ns}/controller refused to arm: {message}")

    def set_params(self, params: dict) -> None:
        from uuvctl.ros.param import NodeNotFound, set_parameters

        for ns in self.namespaces:
            try:
                set_parameters(self.pilot.node, f"{ns}/controller", params, spin_once=self.pilot.spin_checked)
            except NodeNotFound:
                raise DemoError(f"{ns}/controller does not answer set_parameters") from None
            except ValueError as exc:
                raise DemoError(f"{ns}/controller refused {params}: {exc}") from None


class Pilot:
    """The ROS node that flies ``plant``: it spins, waits for the plant,
    holds setpoints for a time of the plant's clock, flies a step list and
    a mission. ``sim_time``: the node runs on /clock (by default where the
    plant's nodes do); ``depth``: the history of its topics."""

    def __init__(self, plant: ControllerPlant, name: str = "uuvctl_demo_pilot", sim_time: bool | None = None,
                 depth: int = 100):
        import rclpy
        from rclpy.parameter import Parameter
        from rclpy.qos import QoSProfile

        from uuvctl.ros.mission_pilot import MissionWatch

        self.plant = plant
        sim_time = getattr(plant, "sim_time", False) if sim_time is None else sim_time
        self.node = rclpy.create_node(name, parameter_overrides=[Parameter("use_sim_time", value=sim_time)])
        # In the executor for good: rclpy.spin_once would otherwise add and
        # remove the node on every call, which costs more than the callback
        # and let this client fall behind the nodes it records.
        rclpy.get_global_executor().add_node(self.node)
        self.qos = QoSProfile(depth=depth)
        plant.attach(self)
        self.watch = {ns: MissionWatch(self.node, ns, self.now, *plant.mission_log(ns), self.qos)
                      for ns in plant.namespaces}

    def now(self) -> float:
        """The node's clock, s (the stamps it sees are on it)."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    # -- spinning ---------------------------------------------------------------
    def spin_once(self, timeout: float = 0.005) -> None:
        import rclpy

        rclpy.spin_once(self.node, timeout_sec=timeout)

    def spin(self, seconds: float) -> None:
        """Spin for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin_once(0.01)

    def spin_checked(self, seconds: float = 0.02) -> None:
        """Spin for ``seconds`` of wall time, watching the plant."""
        end = time.monotonic() + seconds
        while True:
            self.plant.check()
            self.spin(min(READY_SPIN, seconds))
            if time.monotonic() >= end:
                return

    def wait(self, predicate, timeout: float, what: str) -> None:
        """Spin, watching the plant, until ``predicate()``; DemoError after
        ``timeout`` s of wall time."""
        end = time.monotonic() + timeout
        while not predicate():
            self.plant.check()
            if time.monotonic() > end:
                raise DemoError(f"timed out waiting for {what} ({timeout:.0f} s); see {self.plant.where}")
            self.spin(READY_SPIN)

    def ready(self, timeout: float, what: str) -> None:
        """Wait for the plant to be ready, then arm it."""
        self.wait(self.plant.ready, timeout, what)
        self.plant.arm()

    # -- flying -----------------------------------------------------------------
    def run_for(self, seconds: float, each=None, period: float = 0.1, until=None) -> tuple[float, float]:
        """Advance ``seconds`` of the plant's clock, or until ``until()``,
        calling ``each(t)`` every ``period`` of it. Returns (start, end) on
        that clock. Watches the plant throughout."""
        t0 = self.plant.now()
        next_call = t0
        while True:
            t = self.plant.now()
            if t >= t0 + seconds or (until is not None and until()):
                # On a busy machine this node falls behind the plant, and a
                # segment's records must hold all of it.
                end = time.monotonic() + CATCH_UP
                while time.monotonic() < end and self.plant.behind(t):
                    self.spin_once()
                return t0, t
            if each is not None and t >= next_call:
                each(t)
                next_call = t + period
            self.spin_once()
            self.plant.check()

    def hold(self, x_d, q_d, seconds: float) -> tuple[float, float]:
        """Send every controller the setpoint (``x_d``: a position, or a
        function of the namespace giving one) for ``seconds`` of the
        plant's clock; the (start, end) of it."""
        def each(t):
            for ns in self.plant.namespaces:
                self.plant.setpoint(ns, x_d(ns) if callable(x_d) else x_d, q_d)
        return self.run_for(seconds, each)

    def fly_steps(self, flight: StepFlight, x_d, level, say=None, before=None, after=None,
                  out: dict | None = None) -> dict:
        """``flight``'s steps from the attitude ``level`` at ``x_d`` (as
        :meth:`hold` takes it): ``say(name)`` as each begins, ``before(name,
        rpy)`` just before its target is sent, ``after(name, rpy, span)``
        once it was held. Each step's ((start, end), q_d) goes into ``out``
        as it ends (an interrupted flight keeps those flown)."""
        out = {} if out is None else out
        for step in flight.steps:
            name, rpy = step.name, step.rpy
            if say is not None:
                say(name)
            if flight.level_before:
                self.hold(x_d, level, flight.level_before)
            q_d = step_target(level, rpy)
            if before is not None:
                before(name, rpy)
            span = self.hold(x_d, q_d, flight.step_time)
            out[name] = (span, q_d)
            if after is not None:
                after(name, rpy, span)
            if flight.level_after:
                self.hold(x_d, level, flight.level_after)
        return out

    def fly_mission(self, origins: dict, then: dict | None = None, start_timeout: float = 10.0):
        """MISSION through the guidance node of each namespace of
        ``origins`` (started about its origin, NED), each from where its
        vehicle is, until every one is done, then ``uuvctl mission``'s
        SETTLE more, as it measures; ``then``: controller parameters set
        once they started. Returns the (start, end) on the plant's clock and
        where each vehicle started."""
        mission = load_mission(missions.mission_path(MISSION))
        t0 = self.plant.now()
        starts = {ns: self.plant.state(ns)[0].copy() for ns in origins}
        bound = max(missions.duration_bound(moved(mission, origins[ns]), x0) for ns, x0 in starts.items())
        for ns in origins:  # the reference takes over from the held pose
            self.watch[ns].start(self.spin_checked, timeout=start_timeout)
        if then:
            self.plant.set_params(then)

        def done():
            return all(self.watch[ns].state == "done" for ns in origins)

        self.run_for(bound, until=done)
        if not done():
            raise DemoError(f"the mission {MISSION} did not finish in {bound:.0f} s of simulated time")
        _, t1 = self.run_for(missions.SETTLE)
        return (t0, t1), starts

    def close(self) -> None:
        import rclpy

        for watch in self.watch.values():
            watch.close()
        rclpy.get_global_executor().remove_node(self.node)
        self.node.destroy_node()
