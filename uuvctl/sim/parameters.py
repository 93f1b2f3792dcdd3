"""The simulator's parameters (``uuvctl simulator``'s contract) and the
checks of those the simulated plant shares with ``uuvctl sitl-physics``:
the start pose, the current, the noise, the surface and the thrusters.

Pure (no ROS): the node declares exactly :data:`PARAMETERS`; the checks take
a mapping of values and raise ``ConfigError`` (a ValueError) naming the
parameter, so a bad value never reaches the plant.
"""

from __future__ import annotations

import array

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.core import frames
from uuvctl.core.config import boolean, motors, number, vector
from uuvctl.model.vehicle import Vehicle
from uuvctl.sim.simulator import Noise
from uuvctl.sim.thruster_plant import ThrusterPlant

PARAMETERS = {
    "vehicle": ("bluerov2_heavy", "vehicle profile name or YAML path"),
    "rate": (50.0, "odometry rate [Hz] (simulated time)"),
    "dt": (0.001, "RK4 step [s]; 1/rate must be a whole number of steps"),
    "real_time_factor": (1.0, "simulated seconds per wall-clock second"),
    "publish_clock": (True, "publish /clock (simulated time) and stamp odometry with it; false: stamp with "
                            "the node's clock (for wall-clock runs)"),
    "frame_convention": ("ned", "ned or enu for the messages"),
    "world_frame": ("world", "header.frame_id of the odometry"),
    "body_frame": (frames.BODY_FRAME, "child_frame_id of the odometry; a relative name is prefixed with the "
                                     "vehicle's namespace (rov1/base_link), a leading / keeps it as it is"),
    "initial_position": ([0.0, 0.0, 0.0], "start position [m], in the message convention; for a fleet 3 values "
                                          "per vehicle, or 3 shared ones (then vehicle i starts fleet_spacing * i "
                                          "further along the world's second axis)"),
    "initial_rpy_deg": ([0.0, 0.0, 0.0], "start roll, pitch, yaw [deg] (ZYX), in the message convention; for a "
                                         "fleet 3 values per vehicle, or 3 shared ones"),
    "fleet_spacing": (2.0, "m between the start positions of a fleet's vehicles when initial_position is shared"),
    "surface": (True, "the water surface at z = 0: a vehicle with a hull in its profile loses buoyancy as it "
                      "breaches, and floats; false: open water"),
    "noise.position": (0.0, "measurement noise, 1 sigma [m]"),
    "noise.attitude": (0.0, "measurement noise, 1 sigma [rad]"),
    "noise.linear_velocity": (0.0, "measurement noise, 1 sigma [m/s]"),
    "noise.angular_velocity": (0.0, "measurement noise, 1 sigma [rad/s]"),
    "thrust_limits.force": (0.0, "largest force norm the thrusters give [N]; 0 = none"),
    "thrust_limits.torque": (0.0, "largest torque norm [N m]; 0 = none"),
    "actuation": ("wrench", "wrench: apply desired_wrench as it comes; thrusters: take thrusters/pwm and apply "
                            "what the T200s give for it"),
    "thrusters.voltage": (16.0, "battery voltage [V] of the simulated thrusters (T200 curve)"),
    "thrusters.failed": (None, "dead thrusters, motor numbers from 1: no thrust whatever their PWM; unset = none"),
    "thrusters.time_constant": (0.0, "first-order thruster lag [s]; 0 = none"),
    "thrusters.slew_rate": (0.0, "largest thrust rate of change [N/s]; 0 = none"),
    "current": ([0.0, 0.0, 0.0], "constant water current in the world frame [m/s]"),
    "seed": (0, "random seed of the noise"),
    "wait_for_controller": (True, "hold simulated time at 0 until desired_wrench (on thrusters: thrusters/pwm) "
                                  "has a publisher"),
    "stats_file": ("", "if set, write the controller's response times (odometry -> wrench) here as JSON on exit"),
    "stats_delay": (0.0, "wall seconds after time starts before response times are collected"),
    "stats_seconds": (0.0, "wall seconds of response times collected after stats_delay; 0 = until exit "
                           "(a controller stopped before this node would count as unanswered)"),
    "lockstep": (False, "wait for the wrench answering each odometry before simulating on (deterministic "
                        "closed loop whatever the CPU load; real_time_factor becomes an upper bound)"),
    "lockstep_timeout": (0.5, "wall seconds to wait for that wrench before going on with the last one"),
    "vehicles": ("", "namespaces of a fleet simulated by this node (\"/rov1 /rov2\", or a list); "
                     "empty: one vehicle on this node's own topics"),
}


MAX_CURRENT = 10.0  # m/s per component: beyond any sea current a vehicle of this size works in
NOISE_MAX = {"position": 10.0, "attitude": 1.0, "linear_velocity": 10.0, "angular_velocity": 10.0}


def noise(v) -> Noise:
    """``noise.*``: the measurement noise, 1 sigma per quantity."""
    return Noise(*(number(v, f"noise.{k}", 0.0, hi) for k, hi in NOISE_MAX.items()))


def current(v) -> np.ndarray:
    """``current``: 3 values [m/s] in the world frame of the values given."""
    c = vector(v, "current", 3, allow_scalar=False, nonneg=False)
    if np.max(np.abs(c)) > MAX_CURRENT:
        raise ValueError(f"current: each component must be within -{MAX_CURRENT:g}..{MAX_CURRENT:g} m/s, "
                         f"got {c.tolist()}")
    return c


def surface(v) -> float | None:
    """``surface``: the z of the water surface (0), or None for open water."""
    return 0.0 if boolean(v, "surface") else None


def start_poses(v, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) start positions and (n, 4) attitudes, in the convention of the
    values given: one pose per vehicle, or a shared one with the positions
    fleet_spacing apart along the world's second axis (east in NED, north in
    ENU)."""
    poses = []
    for key in ("initial_position", "initial_rpy_deg"):
        raw = v[key]
        n_given = len(raw) if isinstance(raw, (list, tuple, array.array)) else 0
        poses.append(vector({key: raw}, key, n_given if n_given in (3, 3 * n) else 3, allow_scalar=False,
                            nonneg=False).reshape(-1, 3))
    x0, rpy = poses
    if len(x0) == 1:
        spacing = number(v, "fleet_spacing", 0.0, 1000.0)
        x0 = x0 + np.outer(np.arange(n), [0.0, spacing, 0.0])
    q0 = quat.from_euler(*np.radians(np.broadcast_to(rpy, (n, 3))).T)
    return x0, q0


def thruster_plant(v, vehicle: Vehicle) -> ThrusterPlant:
    """``thrusters.*``: the simulated T200s of ``vehicle`` (its allocation
    matrix, channels and reversed thrusters from the profile)."""
    voltage = number(v, "thrusters.voltage", 10.0, 20.0)  # V: the T200 data
    failed = motors(v, "thrusters.failed")
    slew = number(v, "thrusters.slew_rate", 0.0, 1e5)
    try:
        return ThrusterPlant(vehicle, voltage, failed, number(v, "thrusters.time_constant", 0.0, 10.0),
                             slew if slew > 0 else np.inf)
    except ValueError as exc:
        raise ValueError(f"thrusters: {exc}") from None
