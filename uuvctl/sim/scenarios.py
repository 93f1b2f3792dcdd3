"""Step-response scenarios (thesis 3.2.3).

A step starts from rest at the origin with level attitude and asks for a
target attitude (ZYX roll, pitch, yaw) and optionally a target position. It
is flown in open water (no surface), as the thesis' simulations were; give
``surface=0.0`` for a vehicle that starts at the water surface.
``TABLE_3_2`` is the thesis' set of simulated steps; ``TABLE_4_1`` the
steps of its response tests (section 4.1); ``TABLE_4_2`` its realism test
(section 4.3), each step with its own gains. :attr:`Step.mode` is the one
rule of the mode a step flies in.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.core.control import ATTITUDE, DEPTH, FULL, Gains, Integrator, Limits, Mode
from uuvctl.model.vehicle import Vehicle
from uuvctl.sim import metrics as met
from uuvctl.sim.dynamics import pack
from uuvctl.sim.simulator import Noise, Simulator, Trajectory, pd_controller
from uuvctl.sim.thruster_plant import Thrusters

#: A rotation smaller than this is no attitude step (floating-point noise of
#: a 360 deg turn is about 1e-8 rad).
MIN_ROTATION_RAD = 1e-6


@dataclasses.dataclass(frozen=True)
class Step:
    """A step to ``roll/pitch/yaw`` (deg) and ``position`` (NED, m) from rest.

    ``gains`` (Kx, c, Kd) are the step's own gains where a scenario fixes
    them (Table 4.2); None: the caller's."""

    name: str
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gains: tuple[float, float, float] | None = None

    @property
    def rpy(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) in deg."""
        return (self.roll, self.pitch, self.yaw)

    @property
    def q_d(self) -> np.ndarray:
        return quat.from_euler(*(math.radians(a) for a in (self.roll, self.pitch, self.yaw)))

    @property
    def x_d(self) -> np.ndarray:
        return np.asarray(self.position, dtype=float)

    @property
    def half_turn(self) -> bool:
        """A rotation by 180 deg: either way round reaches it, and the first
        disturbance decides which."""
        return abs(float(self.q_d[0])) < 1e-12  # eta = cos(angle / 2) = 0

    @property
    def is_attitude(self) -> bool:
        """No position target: the step is judged by its attitude."""
        return not any(self.position)

    @property
    def mode(self) -> Mode:
        """The closed-loop DOFs the step flies in, in ``uuvctl step``,
        ``tune`` and ``tune --robust`` alike unless a mode is given: the
        fewest of the thesis' operating modes (3.1.3) that close the loop on
        every DOF the step moves. An attitude step flies in attitude control
        (Kx plays no part, as in the thesis' steps, table 4.1); a depth step
        in depth control ("linear-Z control": a depth hold, which needs a
        depth sensor only, the mode the thesis splits off for vehicles
        without an xy estimate); a step north or east in full position
        control (a vehicle that knows its xy position knows its depth)."""
        if self.is_attitude:
            return ATTITUDE
        return DEPTH if not any(self.position[:2]) else FULL

    @property
    def rotation_rad(self) -> float:
        """The angle of the rotation asked for (a 360 deg yaw is none)."""
        return float(quat.error_angle(np.array([1.0, 0.0, 0.0, 0.0]), self.q_d))

    @property
    def has_rotation(self) -> bool:
        return self.rotation_rad > MIN_ROTATION_RAD


TABLE_3_2 = (
    Step("roll 45", roll=45),
    Step("roll 90", roll=90),
    Step("pitch 45", pitch=45),
    Step("pitch 90", pitch=90),
    Step("yaw 45", yaw=45),
    Step("yaw 90", yaw=90),
    Step("yaw 135", yaw=135),
    Step("yaw 180", yaw=180),
)

# Thesis Table 4.2: the realism test's "dull" and "extreme" gains (Kx, c, Kd),
# flown on the physical BlueROV2 Heavy in the pool (figs. 4.8-4.9).
TABLE_4_2 = (
    Step("yaw 90", yaw=90, gains=(0.0, 80.0, 0.0)),
    Step("yaw 180", yaw=180, gains=(0.0, 40.0, 5.0)),
    Step("roll 180", roll=180, gains=(0.0, 50.0, 5.0)),
    Step("pitch 180", pitch=180, gains=(0.0, 10.0, 10.0)),
)

# Thesis Table 4.1: the response tests' steps (figs. 4.1-4.6), flown with
# its gains (Kx = 0, c = 20, Kd = 5: STEP_GAINS).
TABLE_4_1 = (
    Step("yaw 90", yaw=90),
    Step("yaw 180", yaw=180),
    Step("roll 90", roll=90),
    Step("pitch 90", pitch=90),
)

SCENARIOS = {"table3.2": TABLE_3_2, "table4.2": TABLE_4_2}

#: Controller parameters of the thesis' attitude steps (table 4.1) and of its
#: path following (4.2; Kd = 20 on the linear DOFs); a position step without
#: gains given flies with the latter.
STEP_GAINS = {"gains.position": 0.0, "gains.attitude": 20.0, "gains.damping": 5.0}
PATH_GAINS = {"gains.position": 20.0, "gains.attitude": 20.0, "gains.damping": [20.0, 20.0, 20.0, 5.0, 5.0, 5.0]}


@dataclasses.dataclass
class StepResult:
    step: Step
    trajectory: Trajectory
    metrics: met.StepMetrics  # the step's own: of the position if one is asked for, else of the attitude
    angular: bool  # metrics are of the attitude (rad) or of the position (m)
    attitude: met.StepMetrics | None = None  # when the step rotates
    position: met.StepMetrics | None = None  # when the step moves


def run_step(
    vehicle: Vehicle,
    step: Step,
    gains: Gains = Gains(),
    duration: float = 10.0,
    mode: Mode | None = None,
    dt: float = 1e-3,
    control_rate: float = 40.0,
    controller_vehicle: Vehicle | None = None,
    limits: Limits = Limits(),
    thrust_limits: Limits | None = None,
    noise: Noise | None = None,
    current=None,
    seed: int = 0,
    thrusters: Thrusters | None = None,
    surface: float | None = None,
    integrator: Integrator | None = None,
) -> StepResult:
    """Simulate one step response and compute its metrics.

    The mode defaults to the step's own (:attr:`Step.mode`). Metrics are
    of the attitude error for attitude steps, else of the position; a step
    with both targets gets both sets. A step with its own
    gains (Table 4.2) flies those. ``thrusters`` flies on thrusters instead
    of the ideal wrench; ``integrator`` adds integral action (a fresh one:
    it keeps the flight's integral).
    """
    mode = mode or step.mode
    if step.gains is not None:
        gains = Gains(*step.gains)
    sim = Simulator(vehicle, dt, control_rate, thrust_limits, noise, current, seed, thrusters=thrusters,
                    surface=surface)
    ctl = pd_controller(controller_vehicle or vehicle, gains, step.x_d, step.q_d, mode, limits, integrator,
                        control_rate=control_rate, drive=thrusters.drive if thrusters is not None else None)
    s0 = pack(np.zeros(3), [1.0, 0.0, 0.0, 0.0], np.zeros(6))
    traj = sim.run(ctl, s0, duration)
    att = met.attitude_metrics(traj.t, traj.q, step.q_d) if step.has_rotation else None
    pos = None if step.is_attitude else met.position_metrics(traj.t, traj.x, step.x_d, axes=mode.closed_axes)
    if att is None and pos is None:
        raise ValueError(f"the step '{step.name}' asks for no rotation and no move (a 360 deg turn is none)")
    return StepResult(step, traj, pos or att, angular=pos is None, attitude=att, position=pos)
