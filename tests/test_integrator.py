"""The optional integrator at gains other than 1 and attitudes other than
level, against numbers worked by hand and rotations from scipy.

The controller is built with zero P and D gains and a zero restoring model, so
its output is the integral term alone: tau_I = -[R(q)^T Ki_x xi_x; Ki_a xi_a],
xi_dot = z (class docstring of ``Integrator``), each DOF clamped so that
|Ki xi| <= limit.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from uuvctl.base import quaternion as quat
from uuvctl.core.control import FULL, Gains, Integrator, PDController

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def integral_only(Ki, limit):
    """A controller whose output is its integral term only."""
    return PDController(lambda q: np.zeros(6), Gains(Kx=0.0, c=0.0, Kd=0.0), FULL,
                        integrator=Integrator(Ki=Ki, limit=limit))


def hold(ctl, x, q, x_d, q_d, ticks, dt):
    """Run ``ticks`` control ticks with the vehicle held still; the last output."""
    for _ in range(ticks):
        out = ctl.compute(np.asarray(x, dtype=float), q, np.zeros(6), np.asarray(x_d, dtype=float), q_d, dt)
    return out.tau


def euler_matrix(roll, pitch, yaw):
    """Body -> world rotation, ZYX, from scipy (not from uuvctl's quaternion code)."""
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


@pytest.mark.parametrize("Ki", [4.0, 0.5])
def test_the_clamp_bounds_the_integral_force_at_the_limit_in_newtons(Ki):
    """1 m below the setpoint, Ki = 4 N/(m s) or 0.5 N/(m s), limit 5 N: after
    t seconds the integral pushes up with min(Ki t, 5) N. With Ki = 4 the 5 N
    are reached after 1.25 s (an unclamped or wrongly scaled integral would
    reach 40 N after 10 s); with Ki = 0.5 after 10 s."""
    dt = 0.05
    ctl = integral_only(Ki, 5.0)
    tau = hold(ctl, [0, 0, 1.0], LEVEL, [0, 0, 0], LEVEL, 10, dt)  # 0.5 s: not clamped yet
    np.testing.assert_allclose(tau, [0, 0, -Ki * 0.5, 0, 0, 0], atol=1e-12)
    tau = hold(ctl, [0, 0, 1.0], LEVEL, [0, 0, 0], LEVEL, 590, dt)  # 30 s in all
    np.testing.assert_allclose(tau, [0, 0, -5.0, 0, 0, 0], atol=1e-12)
    # The clamp is on |Ki xi|, so coming back from it takes limit / (Ki |z|) s,
    # not the whole time spent there: 1 m above the setpoint for 5/Ki s zeroes it.
    back = int(round(5.0 / Ki / dt))
    tau = hold(ctl, [0, 0, -1.0], LEVEL, [0, 0, 0], LEVEL, back, dt)
    np.testing.assert_allclose(tau, np.zeros(6), atol=1e-9)


def test_each_dof_is_clamped_at_its_own_limit():
    """Per-DOF gains and limits, both linear and angular, worked by hand."""
    Ki = np.array([4.0, 0.5, 2.0, 3.0, 0.25, 1.5])
    limit = np.array([5.0, 5.0, 1.0, 2.0, 0.5, 3.0])
    ctl = integral_only(Ki, limit)
    # World error [+1, -2, +0.5] m; the attitude 0.2 rad about body x from the
    # setpoint: eps~ = [sin 0.1, 0, 0].
    q = quat.from_axis_angle([1.0, 0, 0], 0.2)
    dt = 0.05
    tau = hold(ctl, [1.0, -2.0, 0.5], q, [0, 0, 0], LEVEL, 20, dt)  # 1 s
    # Unclamped after 1 s: -Ki * z * 1 s = [-4, +1, -1, -3 sin 0.1, 0, 0]; the
    # roll torque is clamped at 2 N m only if 3 sin(0.1) > 2: it is not.
    R = euler_matrix(0.2, 0, 0)
    expected_world = np.array([-4.0, 1.0, -1.0])
    np.testing.assert_allclose(R @ tau[:3], expected_world, atol=1e-9)
    np.testing.assert_allclose(tau[3:], [-3.0 * np.sin(0.1), 0, 0], atol=1e-12)
    tau = hold(ctl, [1.0, -2.0, 0.5], q, [0, 0, 0], LEVEL, 400, dt)  # 21 s
    # Clamped: |Ki xi| = limit, in the direction that opposes the error.
    np.testing.assert_allclose(R @ tau[:3], [-5.0, 5.0, -1.0], atol=1e-9)
    np.testing.assert_allclose(tau[3:], [-2.0, 0, 0], atol=1e-12)


def test_a_dof_without_integral_gain_gets_no_integral_action():
    ctl = integral_only([0.0, 2.0, 0.0, 0.0, 0.0, 0.0], 10.0)
    tau = hold(ctl, [3.0, 1.0, -2.0], LEVEL, [0, 0, 0], LEVEL, 10, 0.1)
    np.testing.assert_allclose(tau, [0, -2.0, 0, 0, 0, 0], atol=1e-12)


def test_yawed_90_degrees_the_position_integral_pushes_north_error_along_body_y():
    """Facing east (yaw 90 deg), 1 m north of the setpoint: the integral force
    points south, which is the body's +y (starboard) axis. Ki = 2, 1 s: 2 N."""
    q = quat.from_euler(0, 0, np.pi / 2)
    ctl = integral_only(2.0, 100.0)
    tau = hold(ctl, [1.0, 0, 0], q, [0, 0, 0], q, 10, 0.1)
    np.testing.assert_allclose(tau, [0, 2.0, 0, 0, 0, 0], atol=1e-12)


def test_pitched_up_the_depth_integral_has_a_surge_component():
    """Pitched up 30 deg, 1 m below the setpoint (must rise): the world force is
    up, -Ki t e_z. In body axes (FRD) up is [sin 30, 0, -cos 30] (the bow
    points up, so "up" is partly ahead). Ki = 3, 1 s: 3 N."""
    q = quat.from_euler(0, np.radians(30), 0)
    ctl = integral_only(3.0, 100.0)
    tau = hold(ctl, [0, 0, 1.0], q, [0, 0, 0], q, 10, 0.1)
    np.testing.assert_allclose(tau[:3], 3.0 * np.array([0.5, 0, -np.sqrt(3) / 2]), atol=1e-12)


angle = st.floats(-np.pi, np.pi, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(roll=angle, pitch=st.floats(-1.5, 1.5), yaw=angle,
       err=st.tuples(*(st.floats(-2, 2, allow_nan=False),) * 3))
def test_at_any_attitude_the_integral_force_opposes_the_world_error(roll, pitch, yaw, err):
    """Whatever the attitude, rotated to the world the position integral is
    -Ki * (accumulated world error): it pushes towards the setpoint."""
    q = quat.from_euler(roll, pitch, yaw)
    Ki = np.array([1.5, 2.5, 4.0, 0.0, 0.0, 0.0])
    ctl = integral_only(Ki, 1e3)
    tau = hold(ctl, err, q, [0, 0, 0], q, 8, 0.125)  # 1 s
    np.testing.assert_allclose(euler_matrix(roll, pitch, yaw) @ tau[:3], -Ki[:3] * np.asarray(err), atol=1e-9)
    np.testing.assert_allclose(tau[3:], 0.0, atol=1e-12)


@pytest.mark.parametrize("Ki", [5e-324, 1e-310])
def test_a_vanishing_gain_set_live_keeps_the_integral_term_finite(Ki):
    """A gain of a few subnormals, set live: carrying the term Ki xi over
    divides it by Ki, which overflows. The term must stay finite (and
    tiny, Ki times the largest float at most), never inf or NaN."""
    ctl = integral_only(1.0, 5.0)
    hold(ctl, [0, 0, 1.0], LEVEL, [0, 0, 0], LEVEL, 20, 0.05)  # some integral: 1 N
    new = integral_only(Ki, 5.0)
    new.integrator.carry_over(ctl.integrator, np.ones(6, dtype=bool))
    tau = hold(new, [0, 0, 1.0], LEVEL, [0, 0, 0], LEVEL, 3, 0.05)
    assert np.isfinite(tau).all()
    assert np.abs(tau).max() <= Ki * np.finfo(float).max * (1 + 1e-12)
