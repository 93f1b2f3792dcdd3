"""Plausibility checks for incoming state, setpoints and joystick input.

Bad input is rejected with a reason (:class:`InputError`); the caller keeps
the last good value. A quaternion with norm in [0.5, 2] is normalised; outside
that range it is treated as garbage rather than guessed at.
"""

from __future__ import annotations

import math

import numpy as np

MAX_POSITION = 10_000.0  # m: 10 km from the origin
MAX_SPEED = 20.0  # m/s
MAX_ANGULAR_RATE = 20.0  # rad/s (about 3 turns a second)
MAX_WRENCH = 1e5  # N, N m: beyond any vehicle's thrusters; larger is garbage (and overflows RK4)
QUAT_NORM_RANGE = (0.5, 2.0)


class InputError(ValueError):
    pass


def all_finite(values: list) -> bool:
    """Whether every float of ``values`` is finite, for the handful of values
    of one message or one tick (numpy's per-call overhead would dominate):
    a finite sum has finite terms, so only a sum that is not finite needs
    the terms checked."""
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


def _finite(name: str, v) -> list[float]:
    values = list(map(float, v))
    if not all_finite(values):
        raise InputError(f"{name} has NaN or infinite values")
    return values


def _norm(values) -> float:
    return math.hypot(*values)


def check_quaternion(q) -> np.ndarray:
    q = _finite("orientation", q)
    n = _norm(q)
    lo, hi = QUAT_NORM_RANGE
    if not lo <= n <= hi:
        raise InputError(f"orientation quaternion has norm {n:.3g}, outside [{lo}, {hi}]")
    return np.array([a / n for a in q])


def check_position(x) -> np.ndarray:
    x = _finite("position", x)
    if _norm(x) > MAX_POSITION:
        raise InputError(f"position {_norm(x):.3g} m from the origin is beyond {MAX_POSITION:g} m")
    return np.array(x)


def check_pose(x, q) -> tuple[np.ndarray, np.ndarray]:
    return check_position(x), check_quaternion(q)


def check_state(x, q, nu) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x, q = check_pose(x, q)
    nu = _finite("twist", nu)
    if _norm(nu[:3]) > MAX_SPEED:
        raise InputError(f"speed {_norm(nu[:3]):.3g} m/s is beyond {MAX_SPEED:g} m/s")
    if _norm(nu[3:]) > MAX_ANGULAR_RATE:
        raise InputError(f"angular rate {_norm(nu[3:]):.3g} rad/s is beyond {MAX_ANGULAR_RATE:g} rad/s")
    return x, q, np.array(nu)
