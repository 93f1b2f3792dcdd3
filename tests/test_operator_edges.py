"""Operator edges that mutation testing found untested: the settings'
errors and bounds, saturation of the sticks alone and mixed with the law,
the stale event, and the wrench of a moved stick next to the held DOFs.
Expected wrenches are worked by hand from eq. 2.11."""

import numpy as np
import pytest

from uuvctl.base import quaternion as quat
from uuvctl.core.control import ATTITUDE, FULL, Gains, Limits, PDController
from uuvctl.core.operator import GAIN_MIN, Operator, OperatorSettings

ZERO_G = lambda q: np.zeros(6)  # noqa: E731
LEVEL = np.array([1.0, 0, 0, 0])


@pytest.mark.parametrize("kwargs, message", [
    (dict(release="bounce"), r"^release: must be one of pose, stopped, got 'bounce'$"),
    (dict(gain=0.05), r"^gain: must be in \[0\.1, 1\], got 0\.05$"),
    (dict(gain=1.01), r"^gain: must be in \[0\.1, 1\], got 1\.01$"),
])
def test_bad_settings_are_refused_with_the_reason(kwargs, message):
    with pytest.raises(ValueError, match=message):
        OperatorSettings(**kwargs)


def test_the_gain_bounds_and_release_modes_themselves_are_accepted():
    assert OperatorSettings(gain=GAIN_MIN).gain == 0.1 and OperatorSettings(gain=1.0).gain == 1.0
    assert OperatorSettings(release="pose").release == "pose"
    s = OperatorSettings()
    assert (s.enabled, s.setpoint_from_topic, s.scale_linear, s.scale_angular, s.release, s.gain) == \
        (False, False, 40.0, 20.0, "stopped", 1.0)


def test_pure_teleoperation_is_saturated_by_the_limits():
    """Full surge and sway stick: (40, 40) N, |.| = 56.6 N against a 20 N
    bound: (14.14, 14.14) N; yaw 0.5: 10 N m against 4 N m."""
    settings = OperatorSettings(limits=Limits(force=20.0, torque=4.0))
    res = Operator().tick(settings, PDController(ZERO_G), None, np.array([1.0, 1.0, 0, 0, 0, 0.5]))
    np.testing.assert_allclose(res.tau, [20 / np.sqrt(2), 20 / np.sqrt(2), 0, 0, 0, 4.0])
    assert not res.closed_loop and res.override.tolist() == [True, True, False, False, False, True]


def test_stale_is_reported_only_when_the_loop_was_closed_and_enabled():
    op, ctl = Operator(), PDController(ZERO_G)
    off = OperatorSettings(enabled=False)
    on = OperatorSettings(enabled=True)
    state = (np.zeros(3), LEVEL, np.zeros(6))
    assert "stale" not in op.tick(off, ctl, None, np.zeros(6)).events
    assert "resumed" in op.tick(on, ctl, state, np.zeros(6)).events
    res = op.tick(on, ctl, None, np.zeros(6))
    assert "stale" in res.events and not res.closed_loop
    assert "stale" not in op.tick(on, ctl, None, np.zeros(6)).events  # once, not on every tick
    assert "resumed" in op.tick(on, ctl, state, np.zeros(6)).events
    res = op.tick(off, ctl, state, np.zeros(6))  # switched off: teleoperation, no stale event
    assert "stale" not in res.events and not res.closed_loop


def test_a_moved_stick_takes_its_dof_and_the_law_keeps_the_others_within_the_limits():
    """Attitude control with a yaw error of 0.2 rad held, and the surge stick
    at 0.5: X = 0.5 * 40 = 20 N from the stick, N = -c sin(0.1) from the law
    (eq. 2.11: tau = -c eps~ with eps3 = sin(0.1)); then a 10 N force bound
    cuts the stick's force, and the law's torque passes."""
    q = quat.from_euler(0, 0, 0.2)
    state = (np.zeros(3), q, np.zeros(6))
    for limits, X in ((Limits(), 20.0), (Limits(force=10.0), 10.0)):
        settings = OperatorSettings(enabled=True, mode=ATTITUDE, limits=limits)
        op, ctl = Operator(), PDController(ZERO_G, Gains(c=20.0, Kd=5.0), ATTITUDE)
        op.tick(settings, ctl, (np.zeros(3), LEVEL, np.zeros(6)), np.zeros(6))  # holds level
        res = op.tick(settings, ctl, state, np.array([0.5, 0, 0, 0, 0, 0]))
        np.testing.assert_allclose(res.tau, [X, 0, 0, 0, 0, -20.0 * np.sin(0.1)], atol=1e-12)
        assert res.closed_loop


def test_buttons_act_on_their_press():
    settings = OperatorSettings(enabled=True, mode=FULL)
    op, ctl = Operator(), PDController(ZERO_G, Gains(Kx=1.0), FULL)
    q = quat.from_euler(0.1, 0.2, 0.3)
    op.tick(settings, ctl, (np.zeros(3), q, np.zeros(6)), np.zeros(6))
    res = op.tick(settings, ctl, (np.zeros(3), q, np.zeros(6)), np.zeros(6), {"reset_attitude", "log_interval"})
    np.testing.assert_array_equal(res.q_d, LEVEL)
    assert {"reset_attitude", "toggle_logging"} <= res.events
    res = op.tick(settings, ctl, None, np.zeros(6), {"log_interval"})  # also without state
    assert "toggle_logging" in res.events


def test_a_fresh_operator_without_state_reports_teleoperation_and_no_setpoint():
    """Before any state estimate: no setpoint, z zero, open loop, and no
    "stale" event (the loop was never closed)."""
    res = Operator().tick(OperatorSettings(enabled=True), PDController(ZERO_G), None, np.array([0.5, 0, 0, 0, 0, 0]))
    assert res.x_d is None and res.q_d is None
    np.testing.assert_array_equal(res.z, np.zeros(6))
    assert res.closed_loop is False and res.events == set()
    np.testing.assert_allclose(res.tau, [20.0, 0, 0, 0, 0, 0])


def test_ticks_without_a_time_step_integrate_nothing():
    """dt defaults to 0: the integrator of the law is not advanced."""
    from uuvctl.core.control import Integrator

    settings = OperatorSettings(enabled=True, mode=FULL)
    ctl = PDController(ZERO_G, Gains(Kx=1.0, c=0.0, Kd=0.0), FULL, integrator=Integrator(Ki=5.0, limit=100.0))
    op = Operator()
    op.tick(settings, ctl, (np.zeros(3), LEVEL, np.zeros(6)), np.zeros(6))  # holds the origin
    for _ in range(3):
        res = op.tick(settings, ctl, (np.array([0, 0, 1.0]), LEVEL, np.zeros(6)), np.zeros(6))
    np.testing.assert_allclose(res.tau, [0, 0, -1.0, 0, 0, 0])  # the P term alone


# --- the stopped release at its boundaries (docs/safety.md, "Bounce-back") -------

def _released_surge(op, settings, ctl, dt, speed=0.5):
    """Surge stick at level attitude, released while moving at ``speed``."""
    op.tick(settings, ctl, (np.zeros(3), LEVEL, np.zeros(6)), np.zeros(6))
    nu = np.array([speed, 0, 0, 0, 0, 0])
    op.tick(settings, ctl, (np.array([0.5, 0, 0]), LEVEL, nu), np.array([1.0, 0, 0, 0, 0, 0]), dt=dt)
    return op.tick(settings, ctl, (np.array([0.6, 0, 0]), LEVEL, nu), np.zeros(6), dt=dt)


def stopped_setup():
    return (OperatorSettings(enabled=True, mode=FULL, release="stopped"),
            PDController(ZERO_G, Gains(Kx=10.0), FULL), Operator())


def test_exactly_the_stop_speed_is_still_moving():
    """"Below 0.02 m/s" has stopped: 0.02 m/s itself has not."""
    settings, ctl, op = stopped_setup()
    _released_surge(op, settings, ctl, 0.02)
    res = op.tick(settings, ctl, (np.array([0.7, 0, 0]), LEVEL, np.array([0.02, 0, 0, 0, 0, 0])), np.zeros(6), dt=0.02)
    assert res.x_d[0] == 0.6
    res = op.tick(settings, ctl, (np.array([0.71, 0, 0]), LEVEL, np.array([0.0199, 0, 0, 0, 0, 0])), np.zeros(6),
                  dt=0.02)
    assert res.x_d[0] == 0.71


@pytest.mark.parametrize("moving_for, captured", [(2.5, True), (3.0, True), (3.5, False)])
def test_a_stop_within_3_s_of_braking_is_captured_and_a_later_one_is_not(moving_for, captured):
    """Steps of 0.5 s (exact in binary): still moving for 2.5, 3.0 or 3.5 s
    after the release, then stopped. "Still moving after 3 s" keeps the pose
    at release; up to 3 s the stop is captured."""
    settings, ctl, op = stopped_setup()
    _released_surge(op, settings, ctl, 0.5)
    x = 0.6
    for _ in range(int(moving_for / 0.5)):
        x += 0.1
        res = op.tick(settings, ctl, (np.array([x, 0, 0]), LEVEL, np.array([0.3, 0, 0, 0, 0, 0])), np.zeros(6),
                      dt=0.5)
    res = op.tick(settings, ctl, (np.array([x, 0, 0]), LEVEL, np.zeros(6)), np.zeros(6), dt=0.5)
    assert res.x_d[0] == (x if captured else 0.6)


def test_braking_raises_no_numpy_warnings():
    """DOFs never released have a zero release velocity: the reversal test
    must not divide by it."""
    import warnings

    settings, ctl, op = stopped_setup()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _released_surge(op, settings, ctl, 0.02)
        op.tick(settings, ctl, (np.array([0.7, 0, 0]), LEVEL, np.array([-0.1, 0, 0, 0, 0, 0.1])), np.zeros(6), dt=0.02)


def test_a_stick_component_of_exactly_the_threshold_commands_no_world_axis():
    """A world axis counts as commanded when the rotated stick has more than 1e-6."""
    from uuvctl.core.operator import WORLD_AXIS_EPS

    settings, ctl, op = stopped_setup()
    op.tick(settings, ctl, (np.zeros(3), LEVEL, np.zeros(6)), np.zeros(6))
    res = op.tick(settings, ctl, (np.array([0.3, 0, 0]), LEVEL, np.zeros(6)),
                  np.array([WORLD_AXIS_EPS, 2 * WORLD_AXIS_EPS, 0, 0, 0, 0]))
    np.testing.assert_allclose(res.x_d, [0.0, 0.0, 0.0])  # north not commanded; east commanded (did not move)
    res = op.tick(settings, ctl, (np.array([0.3, 0.2, 0]), LEVEL, np.zeros(6)),
                  np.array([WORLD_AXIS_EPS, 2 * WORLD_AXIS_EPS, 0, 0, 0, 0]))
    np.testing.assert_allclose(res.x_d, [0.0, 0.2, 0.0])


def test_a_roll_stick_is_released_and_A_clears_a_braking_roll():
    """Roll (the first attitude DOF) moves and is captured like yaw; A while it
    brakes leaves the level setpoint in place when it stops."""
    settings = OperatorSettings(enabled=True, mode=ATTITUDE, release="pose")
    op, ctl = Operator(), PDController(ZERO_G, Gains(), ATTITUDE)
    op.tick(settings, ctl, (np.zeros(3), LEVEL, np.zeros(6)), np.zeros(6))
    q1 = quat.from_euler(0.3, 0, 0)
    res = op.tick(settings, ctl, (np.zeros(3), q1, np.zeros(6)), np.array([0, 0, 0, 1.0, 0, 0]), dt=0.02)
    assert quat.error_angle(res.q_d, q1) < 1e-6  # follows the roll (acos resolves about 3e-8 rad)
    q2 = quat.from_euler(0.4, 0, 0)
    res = op.tick(settings, ctl, (np.zeros(3), q2, np.zeros(6)), np.zeros(6), dt=0.02)
    assert quat.error_angle(res.q_d, q2) < 1e-6  # captured at release

    settings = OperatorSettings(enabled=True, mode=ATTITUDE, release="stopped")
    op, ctl = Operator(), PDController(ZERO_G, Gains(), ATTITUDE)
    roll_rate = np.array([0, 0, 0, 0.4, 0, 0])
    op.tick(settings, ctl, (np.zeros(3), LEVEL, np.zeros(6)), np.zeros(6))
    op.tick(settings, ctl, (np.zeros(3), q1, roll_rate), np.array([0, 0, 0, 1.0, 0, 0]), dt=0.02)
    op.tick(settings, ctl, (np.zeros(3), q2, roll_rate), np.zeros(6), dt=0.02)  # released, still rolling
    res = op.tick(settings, ctl, (np.zeros(3), q2, roll_rate), np.zeros(6), {"reset_attitude"}, dt=0.02)
    np.testing.assert_array_equal(res.q_d, LEVEL)
    res = op.tick(settings, ctl, (np.zeros(3), quat.from_euler(0.45, 0, 0), np.zeros(6)), np.zeros(6), dt=0.02)
    np.testing.assert_array_equal(res.q_d, LEVEL)  # the roll's stop does not capture over A


def test_closed_loop_results_carry_z_the_gain_and_the_integral():
    """z of eq. 2.12, the pilot's gain, and the time step handed to the law:
    Ki = 2 over 0.5 s of a 1 m error: -1 N on top of -Kx x~ = -1 N."""
    from uuvctl.core.control import Integrator

    settings = OperatorSettings(enabled=True, mode=FULL, gain=0.7)
    ctl = PDController(ZERO_G, Gains(Kx=1.0, c=0.0, Kd=0.0), FULL, integrator=Integrator(Ki=2.0, limit=100.0))
    op = Operator()
    op.tick(settings, ctl, (np.zeros(3), LEVEL, np.zeros(6)), np.zeros(6))
    for _ in range(5):
        res = op.tick(settings, ctl, (np.array([0, 0, 1.0]), LEVEL, np.zeros(6)), np.zeros(6), dt=0.1)
    np.testing.assert_allclose(res.z, [0, 0, 1.0, 0, 0, 0])
    assert res.gain == 0.7
    np.testing.assert_allclose(res.tau, [0, 0, -2.0, 0, 0, 0])


# --- the setpoint topic ----------------------------------------------------------

def test_the_topic_setpoint_is_held_again_after_a_stale_period_and_absent_is_fine():
    settings = OperatorSettings(enabled=True, mode=FULL, setpoint_from_topic=True)
    op, ctl = Operator(), PDController(ZERO_G, Gains(Kx=1.0), FULL)
    state = (np.array([1.0, 2.0, 3.0]), LEVEL, np.zeros(6))
    res = op.tick(settings, ctl, state, np.zeros(6), topic_setpoint=None)  # nothing on the topic yet
    np.testing.assert_allclose(res.x_d, [1.0, 2.0, 3.0])  # holds where it is
    first = (0, np.array([5.0, 0, 0]), LEVEL)
    second = (1, np.array([6.0, 0, 0]), LEVEL)
    op.tick(settings, ctl, state, np.zeros(6), topic_setpoint=first)
    res = op.tick(settings, ctl, state, np.zeros(6), topic_setpoint=second)
    np.testing.assert_allclose(res.x_d, [6.0, 0, 0])
    op.tick(settings, ctl, None, np.zeros(6), topic_setpoint=second)  # stale
    res = op.tick(settings, ctl, state, np.zeros(6), topic_setpoint=second)
    assert "resumed" in res.events
    np.testing.assert_allclose(res.x_d, [6.0, 0, 0])  # the latest topic setpoint, not the pose


def test_a_topic_setpoint_resets_the_sign_once_not_every_tick():
    """Hysteresis 0.2, topic yaw setpoint 170 deg: from level the law turns
    positive (h = +1). At -20 deg (190 deg away, eta~ inside the band) the
    same message must not reset h, so the torque keeps its sign."""
    settings = OperatorSettings(enabled=True, mode=ATTITUDE, setpoint_from_topic=True)
    ctl = PDController(ZERO_G, Gains(c=20.0, Kd=0.0), ATTITUDE, sign_hysteresis=0.2)
    op = Operator()
    sp = (0, np.zeros(3), quat.from_euler(0, 0, np.radians(170)))
    first = op.tick(settings, ctl, (np.zeros(3), LEVEL, np.zeros(6)), np.zeros(6), topic_setpoint=sp).tau[5]
    past = quat.from_euler(0, 0, np.radians(-20))
    kept = op.tick(settings, ctl, (np.zeros(3), past, np.zeros(6)), np.zeros(6), topic_setpoint=sp).tau[5]
    assert first > 0 and kept > 0
