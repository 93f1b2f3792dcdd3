"""Step metrics against closed-form responses."""

import math

import numpy as np
import pytest

from uuvctl.base import quaternion as quat
from uuvctl.sim.metrics import attitude_metrics, step_metrics


def test_first_order_response():
    """e(t) = e0 exp(-t/T): rise (10-90 %) = T ln 9, 2 % settling = T ln 50, no overshoot."""
    T = 0.7
    t = np.linspace(0, 10, 200_001)
    e = (2.0 * np.exp(-t / T))[:, None] * np.array([0.6, 0.8, 0.0])
    m = step_metrics(t, e)
    assert m.rise_time_s == pytest.approx(T * math.log(9), abs=1e-4)
    assert m.settling_time_s == pytest.approx(T * math.log(50), abs=1e-4)
    assert m.overshoot_pct == 0.0
    assert m.step_size == pytest.approx(2.0)
    assert m.steady_state_error < 1e-4


def test_underdamped_second_order_overshoot():
    """Peak overshoot of a second-order step is exp(-pi zeta / sqrt(1 - zeta^2))."""
    zeta, wn = 0.3, 4.0
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.linspace(0, 15, 150_001)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    m = step_metrics(t, (1 - y)[:, None])
    assert m.overshoot_pct == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=1e-4)
    # The envelope bound 4/(zeta wn) is the textbook 2 % estimate; the true time is within it.
    assert 0 < m.settling_time_s < 4 / (zeta * wn)


def test_not_settled_and_never_rising():
    t = np.linspace(0, 1, 101)
    m = step_metrics(t, np.ones((101, 1)))
    assert math.isnan(m.settling_time_s) and math.isnan(m.rise_time_s)
    assert m.steady_state_error == pytest.approx(1.0)
    with pytest.raises(ValueError, match="zero size"):
        step_metrics(t, np.zeros((101, 1)))


def test_attitude_error_is_the_rotation_angle():
    t = np.linspace(0, 5, 501)
    yaw = np.radians(90) * (1 - np.exp(-t))
    q = quat.from_euler(np.zeros_like(t), np.zeros_like(t), yaw)
    m = attitude_metrics(t, q, quat.from_euler(0, 0, np.radians(90)))
    assert m.step_size == pytest.approx(math.pi / 2)
    assert m.rise_time_s == pytest.approx(math.log(9), abs=2e-3)
