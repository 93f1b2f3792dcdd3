"""A mission flown from a pilot's ROS node, as both demos fly one: the
guidance node's ``mission/start`` called, and its ``reference`` and
``guidance/status`` recorded for :func:`uuvctl.app.mission.recorded_flight`
(which the mission's metrics take).
"""

from __future__ import annotations

import json
import time

from uuvctl.app.demo import DemoError


class MissionWatch:
    """The guidance node of namespace ``ns`` seen from ``node``: its
    reference as (stamp, x_d, q_d) in NED, and its status as (``now()``,
    doc), appended to ``reference`` and ``status`` (lists of the caller's)."""

    def __init__(self, node, ns: str, now, reference: list, status: list, qos=None):
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile
        from std_msgs.msg import String

        from uuvctl.base.validate import InputError
        from uuvctl.ros.convert import odometry_to_state

        self.node, self.ns = node, ns
        self.reference, self.status = reference, status
        qos = qos or QoSProfile(depth=100)

        def on_reference(m):
            try:
                x_d, q_d, _ = odometry_to_state(m, "ned")
            except InputError:
                return  # the controller refuses it too
            self.reference.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, x_d, q_d))

        self._subs = [node.create_subscription(Odometry, f"{ns}/reference", on_reference, qos),
                      node.create_subscription(String, f"{ns}/guidance/status",
                                               lambda m: self.status.append((now(), json.loads(m.data))), qos)]

    @property
    def state(self) -> str | None:
        return self.status[-1][1]["state"] if self.status else None

    def start(self, spin_once, timeout: float = 10.0, wait: float = 10.0) -> None:
        """Call ``mission/start``, again for ``wait`` s while it refuses (a
        guidance node just started has not heard the odometry yet);
        DemoError if it is not there or still refuses."""
        from std_srvs.srv import Trigger

        from uuvctl.ros.param import NodeNotFound, call_service

        name = f"{self.ns}/mission/start"
        give_up = time.monotonic() + wait
        while True:
            try:
                answer = call_service(self.node, Trigger, name, Trigger.Request(), timeout, spin_once)
            except NodeNotFound:
                raise DemoError(f"no guidance node answered {name} within {timeout:g} s") from None
            if answer.success:
                return
            if time.monotonic() >= give_up:
                raise DemoError(f"the guidance node refused to start the mission: {answer.message}")
            pause = time.monotonic() + 0.5
            while time.monotonic() < pause:
                spin_once()

    def close(self) -> None:
        for sub in self._subs:
            self.node.destroy_subscription(sub)
