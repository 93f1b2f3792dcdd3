"""A reference on the topic (ControlLoop.reference): its pose is the
setpoint, its velocity and acceleration the law's feed-forward,
tau = -Kd (nu - nu_d) - Kp z + g + M nu_dot_d, in the vehicle's body frame;
stale, superseded or off the topic, it adds nothing (today's law)."""

import numpy as np
import pytest

from uuvctl.base import quaternion as quat
from uuvctl.core.config import build_config, defaults
from uuvctl.core.control import pd_law
from uuvctl.core.loop import ControlLoop

S = 1_000_000_000
FRAMES = ("world", "base_link")
X = np.array([1.0, -2.0, 3.0])
Q = quat.from_euler(0.05, -0.1, 0.8)  # the vehicle's attitude
NU = np.array([0.1, 0.0, -0.05, 0.0, 0.02, 0.1])
X_D = np.array([1.2, -1.9, 3.1])
Q_D = quat.from_euler(0.0, 0.0, 0.9)
NU_REF = np.array([0.3, 0.1, 0.0, 0.0, 0.0, 0.05])  # in the reference's body frame


def _loop(**values):
    config = build_config(dict(defaults(), **{
        "enable_controller": True, "setpoint_from_topic": True, "linear_control_xy": True,
        "linear_control_z": True, "gains.position": 10.0, "arming.required": False,
        "logging.directory": "unused", **values}))
    loop = ControlLoop(config, armed=True)
    return loop, config


def _odometry(loop, mono, ros):
    assert loop.odometry((X, Q, NU), ros, FRAMES, mono, ros)


def _expected(config, nu_d=None, tau_ff=None):
    tau, _ = pd_law(X, Q, NU, X_D, Q_D, config.gains, config.vehicle.g(Q), config.mode, nu_d=nu_d, tau_ff=tau_ff)
    return tau


def _in_vehicle_body(q_d, nu_ref):
    """The reference's body velocity in the vehicle's body: R(q)^T R(q_d)."""
    M = quat.R(Q).T @ quat.R(q_d)
    return np.concatenate([M @ nu_ref[:3], M @ nu_ref[3:]])


def test_the_references_velocity_is_the_laws_feedforward_in_the_vehicles_frame():
    loop, config = _loop()
    _odometry(loop, 10.0, 100 * S)
    loop.reference(X_D, Q_D, NU_REF, 100 * S, 10.0)
    out = loop.tick(10.0, 100 * S)
    np.testing.assert_allclose(out.res.x_d, X_D) and np.testing.assert_allclose(out.res.q_d, Q_D)
    np.testing.assert_allclose(out.tau, _expected(config, nu_d=_in_vehicle_body(Q_D, NU_REF)), atol=1e-9)
    assert not np.allclose(out.tau, _expected(config), atol=1e-3)  # the feed-forward changed the wrench


def test_the_acceleration_comes_from_consecutive_references_by_their_stamps():
    loop, config = _loop()
    _odometry(loop, 10.0, 100 * S)
    loop.reference(X_D, Q_D, NU_REF, 100 * S, 10.0)
    later = NU_REF + np.array([0.02, 0.0, 0.01, 0.0, 0.0, 0.004])  # body rates 0.1 s later, same attitude
    loop.reference(X_D, Q_D, later, 100 * S + S // 10, 10.0)
    out = loop.tick(10.0, 100 * S)
    nu_dot_d = _in_vehicle_body(Q_D, (later - NU_REF) / 0.1)
    tau_ff = config.vehicle.M @ nu_dot_d
    np.testing.assert_allclose(out.tau, _expected(config, nu_d=_in_vehicle_body(Q_D, later), tau_ff=tau_ff),
                               atol=1e-9)


def test_with_zero_velocity_a_reference_is_a_setpoint():
    loop, config = _loop()
    _odometry(loop, 10.0, 100 * S)
    loop.reference(X_D, Q_D, np.zeros(6), 100 * S, 10.0)
    np.testing.assert_allclose(loop.tick(10.0, 100 * S).tau, _expected(config), atol=1e-12)


@pytest.mark.parametrize("why", ["stale", "a Pose setpoint after it", "not from the topic"])
def test_no_feedforward_from_a_reference_that_does_not_lead(why):
    loop, config = _loop(setpoint_from_topic=why != "not from the topic")
    mono = 10.0
    loop.reference(X_D, Q_D, NU_REF, 100 * S, mono)
    if why == "stale":
        mono += config.odometry_timeout + 0.1  # the planner went silent: hold its last pose, no push
    elif why == "a Pose setpoint after it":
        loop.setpoint(X_D, Q_D)
    _odometry(loop, mono, 100 * S)
    out = loop.tick(mono, 100 * S)
    if why == "not from the topic":
        np.testing.assert_allclose(out.res.x_d, X)  # the pose at enabling holds; the topic is not listened to
    else:
        np.testing.assert_allclose(out.tau, _expected(config), atol=1e-12)
