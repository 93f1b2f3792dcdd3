"""The operator's linear capture and braking at general attitudes (yawed,
pitched, rolled), against the world-frame rule written out here on its own,
with rotations from scipy.

The rule (thesis 3.1.2; docs/vehicle.md "Operator behaviour", docs/safety.md
"Bounce-back"):

* a linear stick vector ``a`` (body) commands the world axes where
  ``R(q) a`` has a component; those axes of the position setpoint follow the
  vehicle while the stick is held, and are captured when it is released;
* with ``release: stopped`` a released world axis keeps the pose at release
  while the vehicle brakes, and takes the pose where it is once its world
  velocity ``R(q) v`` is below 0.02 m/s or has changed sign since release.
"""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from uuvctl.base import quaternion as quat
from uuvctl.core.control import FULL, Gains, PDController
from uuvctl.core.operator import Operator, OperatorSettings
from uuvctl.model.vehicle import load_vehicle

ROV = load_vehicle("bluerov2_heavy")
STOP_SPEED = 0.02  # m/s, docs/safety.md "Bounce-back"


def world_matrix(roll, pitch, yaw):
    """Body -> world, ZYX Euler angles, from scipy."""
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


def setup(release):
    settings_ = OperatorSettings(enabled=True, mode=FULL, release=release)
    return settings_, PDController(ROV.g, Gains(Kx=10.0, c=20.0, Kd=5.0), FULL), Operator()


def stick(linear):
    return np.concatenate([np.asarray(linear, dtype=float), np.zeros(3)])


def body_velocity(v):
    return np.concatenate([np.asarray(v, dtype=float), np.zeros(3)])


@pytest.mark.parametrize("release", ["pose", "stopped"])
def test_surge_pitched_and_yawed_moves_east_and_depth_not_north(release):
    """Yaw 90 deg, pitch 0.3 rad: the bow points east and up, R e_x =
    [0, cos 0.3, -sin 0.3]. A surge stick moves the vehicle east and up, so the
    east and depth setpoints follow and are captured; north is held."""
    settings_, ctl, op = setup(release)
    q = quat.from_euler(0, 0.3, np.pi / 2)
    np.testing.assert_allclose(world_matrix(0, 0.3, np.pi / 2) @ [1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)],
                               atol=1e-15)
    op.tick(settings_, ctl, (np.array([5.0, 1.0, 2.0]), q, np.zeros(6)), np.zeros(6))
    res = op.tick(settings_, ctl, (np.array([5.02, 1.5, 1.85]), q, body_velocity([0.5, 0, 0])), stick([1, 0, 0]),
                  dt=0.02)
    np.testing.assert_allclose(res.x_d, [5.0, 1.5, 1.85])
    res = op.tick(settings_, ctl, (np.array([5.03, 1.7, 1.79]), q, body_velocity([0.4, 0, 0])), np.zeros(6), dt=0.02)
    assert "captured" in res.events
    np.testing.assert_allclose(res.x_d, [5.0, 1.7, 1.79])


def test_sway_at_pitch_and_yaw_keeps_the_depth_setpoint():
    """Without roll the body y axis stays horizontal whatever the pitch and
    yaw: a sway stick never moves the depth setpoint."""
    settings_, ctl, op = setup("pose")
    roll, pitch, yaw = 0.0, 0.5, 1.0
    q = quat.from_euler(roll, pitch, yaw)
    w = world_matrix(roll, pitch, yaw) @ [0, 1, 0]
    assert abs(w[2]) < 1e-15 and abs(w[0]) > 0.5 and abs(w[1]) > 0.5
    op.tick(settings_, ctl, (np.array([0.0, 0, 3.0]), q, np.zeros(6)), np.zeros(6))
    res = op.tick(settings_, ctl, (np.array([-0.4, 0.3, 3.2]), q, np.zeros(6)), stick([0, 1, 0]), dt=0.02)
    np.testing.assert_allclose(res.x_d, [-0.4, 0.3, 3.0])


def test_braking_yawed_60_detects_the_reversal_of_the_world_velocity():
    """Yaw 60 deg, surge stick released while the vehicle moves ahead at
    0.5 m/s (world [0.25, 0.43] north-east). Next tick the body velocity is
    [0.1, 0.3] m/s: in the world that is north -0.21 m/s (reversed: north is
    captured where it is) and east +0.24 m/s (still braking: east keeps the
    release pose)."""
    settings_, ctl, op = setup("stopped")
    yaw = np.radians(60)
    q = quat.from_euler(0, 0, yaw)
    Rw = world_matrix(0, 0, yaw)
    v_release, v_next = np.array([0.5, 0, 0]), np.array([0.1, 0.3, 0])
    np.testing.assert_allclose(Rw @ v_next, [0.05 - 0.3 * np.sin(yaw), 0.1 * np.sin(yaw) + 0.15, 0], atol=1e-15)
    assert (Rw @ v_next)[0] == pytest.approx(-0.21, abs=0.005)
    op.tick(settings_, ctl, (np.zeros(3), q, np.zeros(6)), np.zeros(6))
    op.tick(settings_, ctl, (np.array([0.5, 0.8, 0]), q, body_velocity(v_release)), stick([1, 0, 0]), dt=0.02)
    res = op.tick(settings_, ctl, (np.array([0.6, 0.9, 0]), q, body_velocity(v_release)), np.zeros(6), dt=0.02)
    np.testing.assert_allclose(res.x_d[:2], [0.6, 0.9])  # the pose at release
    res = op.tick(settings_, ctl, (np.array([0.62, 0.95, 0]), q, body_velocity(v_next)), np.zeros(6), dt=0.02)
    np.testing.assert_allclose(res.x_d[:2], [0.62, 0.9])  # north stopped here; east still brakes
    res = op.tick(settings_, ctl, (np.array([0.61, 0.97, 0]), q, body_velocity([0.005, 0, 0])), np.zeros(6),
                  dt=0.02)
    np.testing.assert_allclose(res.x_d[:2], [0.62, 0.97])  # east has stopped too; north stays captured


def test_braking_rolled_vehicle_stops_in_depth_by_world_not_body_velocity():
    """Rolled 90 deg, a sway stick (body y = world down) dives the vehicle.
    After release the body sway velocity is the world heave rate: when it
    drops below 0.02 m/s the depth is captured, although in body axes the
    vehicle then still has 0.3 m/s along its z axis (world north-south is
    not commanded and not braking)."""
    settings_, ctl, op = setup("stopped")
    q = quat.from_euler(np.pi / 2, 0, 0)
    Rw = world_matrix(np.pi / 2, 0, 0)
    np.testing.assert_allclose(Rw @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    op.tick(settings_, ctl, (np.zeros(3), q, np.zeros(6)), np.zeros(6))
    op.tick(settings_, ctl, (np.array([0, 0, 0.4]), q, body_velocity([0, 0.5, 0])), stick([0, 1, 0]), dt=0.02)
    res = op.tick(settings_, ctl, (np.array([0, 0, 0.5]), q, body_velocity([0, 0.4, 0])), np.zeros(6), dt=0.02)
    assert res.x_d[2] == pytest.approx(0.5)
    # body [0, 0.01, 0.3]: world down 0.01 m/s (stopped), world east -0.3 m/s (not a commanded axis)
    np.testing.assert_allclose(Rw @ [0, 0.01, 0.3], [0, -0.3, 0.01], atol=1e-15)
    res = op.tick(settings_, ctl, (np.array([0, 0.0, 0.55]), q, body_velocity([0, 0.01, 0.3])), np.zeros(6),
                  dt=0.02)
    assert res.x_d[2] == pytest.approx(0.55)


# --- the rule at random attitudes ---------------------------------------------

special = st.sampled_from([0.0, np.pi / 2, -np.pi / 2, np.pi, 0.3, -1.1])
angle = st.one_of(special, st.floats(-np.pi, np.pi, allow_nan=False))
component = st.sampled_from([-1.0, -0.5, 0.0, 0.5, 1.0])
speed = st.floats(-0.6, 0.6, allow_nan=False)


def expected_capture(Rw, a, x0, x1, x2, v2, x3, v3, release):
    """The setpoint after: hold at x0, stick ``a`` at x1, release at x2 with
    body velocity v2, one more tick at x3 with body velocity v3."""
    moved = np.abs(Rw @ a) > 1e-6
    after_stick = np.where(moved, x1, x0)
    at_release = np.where(moved, x2, x0)
    if release == "pose":
        return after_stick, at_release, at_release
    w2, w3 = Rw @ v2, Rw @ v3
    braking = moved & (np.abs(w2) >= STOP_SPEED)  # already stopped at release: nothing to brake
    stopped = braking & ((np.abs(w3) < STOP_SPEED) | (w2 * w3 < 0))
    return after_stick, at_release, np.where(stopped, x3, at_release)


@settings(max_examples=150, deadline=None)
@given(roll=angle, pitch=angle, yaw=angle, a=st.tuples(component, component, component),
       v2=st.tuples(speed, speed, speed), v3=st.tuples(speed, speed, speed),
       release=st.sampled_from(["pose", "stopped"]))
def test_capture_and_braking_follow_the_world_frame_rule(roll, pitch, yaw, a, v2, v3, release):
    a, v2, v3 = np.array(a), np.array(v2), np.array(v3)
    assume(np.any(a != 0))
    Rw = world_matrix(roll, pitch, yaw)
    w = Rw @ a
    assume(np.all((np.abs(w) < 1e-9) | (np.abs(w) > 1e-3)))  # clear of the 1e-6 threshold
    for v in (Rw @ v2, Rw @ v3):
        assume(np.all(np.abs(np.abs(v) - STOP_SPEED) > 1e-6) and np.all(np.abs(v) > 1e-9))
    q = quat.from_euler(roll, pitch, yaw)
    x0, x1, x2, x3 = (np.array(p) for p in ([1.0, 2.0, 3.0], [1.5, 2.5, 3.5], [1.7, 2.7, 3.7], [1.8, 2.8, 3.8]))
    exp1, exp2, exp3 = expected_capture(Rw, a, x0, x1, x2, v2, x3, v3, release)
    settings_, ctl, op = setup(release)
    op.tick(settings_, ctl, (x0, q, np.zeros(6)), np.zeros(6))
    res = op.tick(settings_, ctl, (x1, q, body_velocity(v2)), stick(a), dt=0.02)
    np.testing.assert_allclose(res.x_d, exp1)
    res = op.tick(settings_, ctl, (x2, q, body_velocity(v2)), np.zeros(6), dt=0.02)
    np.testing.assert_allclose(res.x_d, exp2)
    res = op.tick(settings_, ctl, (x3, q, body_velocity(v3)), np.zeros(6), dt=0.02)
    np.testing.assert_allclose(res.x_d, exp3)
