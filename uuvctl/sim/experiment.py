"""The experiment layer's pure part: what a plant offers a pilot
(:class:`Plant`) and the step flights the demos fly (:class:`StepFlight`),
each with its own durations and control mode.

The pilot that flies a flight on a plant spins a ROS node and lives in
:mod:`uuvctl.ros.pilot`; the plants are the ROS simulator nodes
(:mod:`uuvctl.ros.demo`) and ArduSub SITL (:mod:`uuvctl.ros.demo_ardusub`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.core.control import ATTITUDE, DEPTH, Mode
from uuvctl.sim.scenarios import STEP_GAINS, TABLE_4_1, Step

#: The thesis' attitude steps of table 4.1 / figs. 4.1-4.6, each from level.
STEPS = TABLE_4_1


class Plant(Protocol):
    """A vehicle (or a fleet) a pilot flies: uuvctl's controller in each of
    ``namespaces`` and what it drives. Durations are timed on :meth:`now`,
    the plant's own clock (simulated time, or the autopilot's)."""

    namespaces: Sequence[str]
    #: its nodes run on /clock (use_sim_time), so its pilot does too; a plant without it runs on the wall clock
    sim_time: bool

    def start(self) -> None:
        """Start the plant's processes."""

    def stop(self) -> None:
        """Stop them, in the reverse order of their start."""

    def attach(self, client) -> None:
        """Observe and command the plant through the pilot's ``client``."""

    def check(self) -> None:
        """Raise the caller's error if a part of the plant stopped."""

    def now(self) -> float:
        """The plant's clock, s."""

    def behind(self, t: float) -> bool:
        """What the plant sent up to its time ``t`` is not all seen yet."""

    def state(self, ns: str) -> tuple[np.ndarray, np.ndarray]:
        """The vehicle's position (NED, m) and attitude quaternion, as its controller sees them."""

    def ready(self) -> bool:
        """The plant can be armed and flown."""

    def mission_log(self, ns: str) -> tuple[list, list]:
        """Where the pilot records ``ns``'s guidance reference and status."""

    def setpoint(self, ns: str, x_d, q_d) -> None:
        """Send the controller of ``ns`` a setpoint (NED, m; quaternion)."""

    def arm(self) -> None:
        """Arm every controller (and what arms with it)."""

    def set_params(self, params: dict) -> None:
        """Set parameters of every controller."""


@dataclasses.dataclass(frozen=True)
class StepFlight:
    """Attitude steps flown one after another on a plant: each from
    ``level_before`` s at level, held ``step_time`` s, then ``level_after``
    s at level (s of the plant's clock). The controller flies ``mode`` with
    ``gains`` (its parameters). ``hold_depth``: the depth held under the
    steps (None: where the vehicle is); ``depth_step``, ``depth_time``: a
    depth change after them (0: none)."""

    steps: tuple = STEPS
    step_time: float = 10.0
    level_before: float = 0.0
    level_after: float = 0.0
    mode: Mode = ATTITUDE
    gains: dict = dataclasses.field(default_factory=dict)
    hold_depth: float | None = None
    depth_step: float = 0.0
    depth_time: float = 0.0

    def __post_init__(self):
        for name in ("step_time", "level_before", "level_after", "depth_time"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: a duration is a finite number of seconds >= 0, not {value!r}")
        if self.step_time <= 0:
            raise ValueError("step_time: must be > 0 s")
        if not self.steps:
            raise ValueError("steps: a flight has at least one step")
        for step in self.steps:
            if not (isinstance(step, Step) and step.is_attitude and all(math.isfinite(a) for a in step.rpy)):
                raise ValueError(f"steps: each is an attitude Step with finite angles, not {step!r}")

    def only(self, steps) -> StepFlight:
        """The same flight over ``steps`` (a part of :data:`STEPS`, say)."""
        return dataclasses.replace(self, steps=tuple(steps))

    @property
    def controller_params(self) -> dict:
        """The controller's parameters for this flight: its mode and gains."""
        mode = {"linear_control_z": True} if self.mode.control_z else {}
        if self.mode.control_xy:
            mode["linear_control_xy"] = True
        return {**mode, **self.gains}


def step_target(level, rpy) -> np.ndarray:
    """The attitude a step of ``rpy`` (deg) asks for, from ``level``."""
    return quat.multiply(level, quat.from_euler(*np.radians(rpy)))


#: ``uuvctl demo``'s steps: table 4.1's gains (Kx = 0, attitude control),
#: 10 s each (figs. 4.1-4.6 span about 10 s), then 6 s back to level.
DEMO_FLIGHT = StepFlight(STEPS, step_time=10.0, level_after=6.0, mode=ATTITUDE, gains=STEP_GAINS)

#: ``uuvctl demo --backend ardusub-sitl``'s: table 4.1's gains with depth
#: held (Kx = 40 N/m on z, Kd = 20: SITL's vehicle floats) at 0.5 m, 8 s at
#: level before each 12 s step, then a 1 m depth change held 20 s.
SITL_FLIGHT = StepFlight(
    STEPS, step_time=12.0, level_before=8.0, mode=DEPTH,
    gains={"gains.position": [0.0, 0.0, 40.0], "gains.attitude": 20.0,
           "gains.damping": [20.0, 20.0, 20.0, 5.0, 5.0, 5.0]},
    hold_depth=0.5, depth_step=1.0, depth_time=20.0)
