"""When the controller node's timer ticks (``ControlLoop.timer_due``).

A lock-step simulator holds its clock until the controller answers each
odometry. A timer tick in that wait would send the last state's command as
the answer to the next odometry, and leave the plant a control period
behind for the rest of the run (found as demo results that changed with
the machine's load). So while the odometry comes on time in the ROS
clock's own time, only it ticks; the failsafes (a stale state, a silent
pad) still tick on the steady clock, whatever the ROS clock does."""

import numpy as np

from uuvctl.core.config import build_config, defaults
from uuvctl.core.loop import ControlLoop

S = 1_000_000_000  # ns
RATE = 40.0  # Hz, the default control rate
PERIOD = 1.0 / RATE
ODOMETRY_PERIOD = 0.02  # s: a simulator's 50 Hz, faster than the control rate
STATE = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(6))
FRAMES = ("world", "base_link")


def _loop(**values) -> ControlLoop:
    config = build_config(dict(defaults(), **{"enable_controller": True, "arming.required": False,
                                              "rate": RATE, "logging.directory": "unused", **values}))
    return ControlLoop(config, armed=True)


def _after_odometry(loop, mono=10.0, ros=100 * S):
    assert loop.odometry(STATE, ros, FRAMES, mono, ros)
    loop.tick(mono, ros)
    return mono, ros


def test_while_the_odometry_is_on_time_in_ros_time_only_it_ticks():
    loop = _loop()
    mono, ros = _after_odometry(loop)
    # Held (the simulator waits for this tick's answer), or moved on to the next odometry's
    # stamp: however long that takes on the steady clock, within odometry_timeout.
    for wait in (PERIOD, 3 * PERIOD, 0.9 * loop.config.odometry_timeout):
        for moved in (0.0, ODOMETRY_PERIOD):
            assert not loop.timer_due(mono + wait, ros + int(moved * S)), (wait, moved)
    # The odometry is late in the vehicle's own time: the timer fills in, at the control rate.
    assert loop.timer_due(mono + PERIOD, ros + int(PERIOD * S))
    assert not loop.timer_due(mono + 0.5 * PERIOD, ros + int(PERIOD * S))


def test_on_the_wall_clock_the_timer_keeps_the_rate_between_odometries():
    loop = _loop()
    mono, ros = _after_odometry(loop)
    assert loop.timer_due(mono + PERIOD, ros + int(PERIOD * S))


def test_a_stale_state_ticks_the_failsafe_on_a_held_clock():
    loop = _loop()
    mono, ros = _after_odometry(loop)
    later = mono + loop.config.odometry_timeout + 0.01
    assert loop.timer_due(later, ros)
    out = loop.tick(later, ros)
    assert not out.state_fresh and out.res.closed_loop is False
    assert loop.timer_due(later + PERIOD, ros)  # and goes on at the rate


def test_a_silent_pad_is_released_on_a_held_clock():
    loop = _loop(joy_timeout=0.3)
    mono, ros = 10.0, 100 * S
    loop.joy([0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0], [0] * 11, mono)
    _after_odometry(loop, mono, ros)
    assert not loop.timer_due(mono + 0.2, ros)  # the pad is still fresh: nothing changed
    assert loop.timer_due(mono + 0.31, ros)  # its dead-man acts, within joy_timeout and a period


def test_without_any_state_the_timer_keeps_the_rate():
    """Pure teleoperation (no estimator): the timer is the only tick."""
    loop = _loop(enable_controller=False)
    mono = 10.0
    assert loop.timer_due(mono, 0)
    loop.tick(mono, 0)
    assert loop.timer_due(mono + PERIOD, 0)  # no /clock yet: it ticks all the same
    assert not loop.timer_due(mono + 0.5 * PERIOD, 0)
