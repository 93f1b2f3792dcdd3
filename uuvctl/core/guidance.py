"""Guidance without ROS: a reference model that turns a target pose into a
smooth, feasible reference (x_d, q_d) with its velocity and acceleration,
for the law's feed-forward (Fossen 2021, *Handbook of Marine Craft
Hydrodynamics and Motion Control*, 2nd ed., sec. 12.1, reference models).

**Position** (each step of ``dt``, world frame NED): the third-order
low-pass filter

    x_d / r (s) = omega_n^3 / ((s + omega_n)(s^2 + 2 zeta omega_n s + omega_n^2)),

written as the chain x_d' = v_d, v_d' = a_d,

    a_d' = omega_n^3 (r - x_d) - (2 zeta + 1) omega_n^2 v_d - (2 zeta + 1) omega_n a_d,

with the velocity and the acceleration saturated (the handbook's
saturating elements): |v_d| <= v_max and |a_d| <= a_max as vectors, so that a
diagonal go-to is as fast as a straight one. A step far beyond the limits
would wind the filter up against them and overshoot; the filter therefore
sees the target no farther than the distance it can stop in,
v_max^2 / (2 a_max) plus the linear filter's lag at v_max.

**Attitude**: a second-order filter on the rotation vector phi of
q~ = conj(q_d) q_t (the rotation still to go, in the reference's body
frame; always the short way, |phi| <= pi),

    w_d' = omega_n^2 phi - 2 zeta omega_n w_d,   q_d' = T(q_d) w_d (eq. 2.4),

with |w_d| <= w_max and |w_d'| <= alpha_max. The integration keeps q_d a
unit quaternion (it turns it by exp(w_d dt / 2)).

The reference gives x_d, q_d, nu_d and nu_dot_d; :func:`body_feedforward`
puts its velocity and acceleration in the vehicle's body frame for the
law's tau = -Kd (nu - nu_d) - Kp z + g + M nu_dot_d.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from uuvctl.base import quaternion as quat


@dataclasses.dataclass(frozen=True)
class ReferenceLimits:
    """The reference model's bandwidths (rad/s), damping and limits (SI)."""

    omega_n: float = 1.0  # position filter's natural frequency (a 10 m go-to at 0.5 m/s: within 3 % of its fastest)
    zeta: float = 1.0  # its relative damping: 1, no overshoot in the linear range
    v_max: float = 0.5  # m/s
    a_max: float = 0.2  # m/s^2
    omega_n_att: float = 1.0  # attitude filter's natural frequency
    zeta_att: float = 1.0
    w_max: float = math.radians(30.0)  # rad/s
    alpha_max: float = math.radians(30.0)  # rad/s^2

    def __post_init__(self):
        for name, value in dataclasses.asdict(self).items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"reference.{name}: must be a positive number, got {value!r}")


@dataclasses.dataclass(frozen=True)
class Reference:
    """One instant of the reference: pose, and velocity and acceleration
    (linear in the world frame, angular in the reference's body frame)."""

    x_d: np.ndarray  # m, NED
    q_d: np.ndarray  # unit quaternion, body -> world
    v_d: np.ndarray  # m/s, NED
    a_d: np.ndarray  # m/s^2, NED
    w_d: np.ndarray  # rad/s, body of q_d
    w_dot_d: np.ndarray  # rad/s^2, body of q_d


def _clip_norm(v: np.ndarray, bound: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (bound / n) if n > bound else v


class ReferenceModel:
    """The reference model of one vehicle, started at rest at a pose."""

    def __init__(self, x0, q0, limits: ReferenceLimits = ReferenceLimits()):
        self.limits = limits
        self.reset(x0, q0)

    def reset(self, x0, q0) -> None:
        """At rest at (x0, q0): a new setpoint capture starts here."""
        x0, q0 = np.asarray(x0, dtype=float), np.asarray(q0, dtype=float)
        if x0.shape != (3,) or q0.shape != (4,) or not (np.all(np.isfinite(x0)) and np.all(np.isfinite(q0))):
            raise ValueError("reference: the start pose must be 3 + 4 finite values")
        self.x_d, self.q_d = x0.copy(), quat.normalize(q0)
        self.v_d, self.a_d = np.zeros(3), np.zeros(3)
        self.w_d, self.w_dot_d = np.zeros(3), np.zeros(3)

    @property
    def reference(self) -> Reference:
        return Reference(self.x_d.copy(), self.q_d.copy(), self.v_d.copy(), self.a_d.copy(), self.w_d.copy(),
                         self.w_dot_d.copy())

    def _stopping_reach(self) -> float:
        """How far ahead of x_d the filter may see the target: the distance
        it stops in from v_max, plus the linear filter's lag at v_max."""
        lim = self.limits
        return lim.v_max ** 2 / (2.0 * lim.a_max) + (2.0 * lim.zeta + 1.0) * lim.v_max / lim.omega_n

    def step(self, x_t, q_t, dt: float) -> Reference:
        """Advance ``dt`` seconds towards the target pose (x_t, q_t)."""
        lim = self.limits
        x_t, q_t = np.asarray(x_t, dtype=float), np.asarray(q_t, dtype=float)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"reference: dt must be positive, got {dt!r}")
        if x_t.shape != (3,) or q_t.shape != (4,) or not (np.all(np.isfinite(x_t)) and np.all(np.isfinite(q_t))):
            raise ValueError("reference: the target pose must be 3 + 4 finite values")
        q_t = quat.normalize(q_t)
        # Position: the third-order filter, its velocity and acceleration saturated.
        w, z = lim.omega_n, lim.zeta
        r = self.x_d + _clip_norm(x_t - self.x_d, self._stopping_reach())
        jerk = w ** 3 * (r - self.x_d) - (2 * z + 1) * w ** 2 * self.v_d - (2 * z + 1) * w * self.a_d
        self.a_d = _clip_norm(self.a_d + dt * jerk, lim.a_max)
        v_new = _clip_norm(self.v_d + dt * self.a_d, lim.v_max)
        self.a_d = (v_new - self.v_d) / dt  # the acceleration the saturated velocity really had
        self.v_d = v_new
        self.x_d = self.x_d + dt * self.v_d
        # Attitude: a second-order filter on the rotation still to go.
        wa, za = lim.omega_n_att, lim.zeta_att
        phi = quat.rotation_vector(quat.error(self.q_d, q_t))  # the short way: q~ with eta~ >= 0
        w_dot = _clip_norm(wa ** 2 * phi - 2 * za * wa * self.w_d, lim.alpha_max)
        w_new = _clip_norm(self.w_d + dt * w_dot, lim.w_max)
        self.w_dot_d = (w_new - self.w_d) / dt
        self.w_d = w_new
        angle = float(np.linalg.norm(self.w_d)) * dt
        if angle > 0.0:
            turn = quat.from_axis_angle(self.w_d / np.linalg.norm(self.w_d), angle)
            self.q_d = quat.normalize(quat.multiply(self.q_d, turn))  # body-frame rate: q_d (x) dq
        return self.reference


def body_feedforward(ref: Reference, q) -> tuple[np.ndarray, np.ndarray]:
    """(nu_d, nu_dot_d) in the vehicle's body frame (attitude ``q``) for the
    law: the reference's linear velocity and acceleration rotated from the
    world by R(q)^T (eq. 2.4), and its angular rates from the reference's
    body to the vehicle's by R(q)^T R(q_d)."""
    Rt = quat.R(q).T
    to_body = Rt @ quat.R(ref.q_d)
    nu_d = np.concatenate([Rt @ ref.v_d, to_body @ ref.w_d])
    nu_dot_d = np.concatenate([Rt @ ref.a_d, to_body @ ref.w_dot_d])
    return nu_d, nu_dot_d
