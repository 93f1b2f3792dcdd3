"""Acceptance: the thesis' Table 3.2 steps on the default vehicle with the
thesis gains (c = 20, Kd = 5, Kx = 0)."""

import math

import numpy as np
import pytest

from uuvctl.base import quaternion as quat
from uuvctl.core.control import Gains
from uuvctl.model.vehicle import load_vehicle
from uuvctl.sim.scenarios import TABLE_3_2, Step, run_step
from uuvctl.sim.simulator import Noise

ROV = load_vehicle("bluerov2_heavy")


@pytest.mark.parametrize("step", TABLE_3_2, ids=lambda s: s.name)
def test_table_3_2_steps_settle_within_2_degrees(step):
    r = run_step(ROV, step, Gains(Kx=0.0, c=20.0, Kd=5.0), duration=10.0)
    err_deg = np.degrees(quat.error_angle(step.q_d, r.trajectory.q))
    assert err_deg[0] == pytest.approx(max(abs(step.roll), abs(step.pitch), abs(step.yaw)), abs=1e-6)
    assert math.isfinite(r.metrics.settling_time_s) and r.metrics.settling_time_s < 5.0
    t_settle = r.metrics.settling_time_s
    assert np.all(err_deg[r.trajectory.t >= t_settle] <= 0.02 * err_deg[0] + 1e-9)
    assert np.all(err_deg[r.trajectory.t >= 5.0] < 2.0)
    assert r.metrics.steady_state_error < math.radians(0.01)  # no steady-state error left


def test_yaw_180_leaves_the_unstable_equilibrium():
    step = Step("yaw 180", yaw=180)
    r = run_step(ROV, step, duration=10.0)
    err = np.degrees(quat.error_angle(step.q_d, r.trajectory.q))
    assert err[0] == pytest.approx(180.0)
    assert err[r.trajectory.t.searchsorted(1.0)] < 170.0  # it moved
    assert err[-1] < 0.01


def test_position_step_in_full_mode_converges():
    step = Step("surge 2 m, dive 0.4 m", position=(2.0, 0.0, 0.4))
    r = run_step(ROV, step, Gains(Kx=30.0, c=20.0, Kd=20.0), duration=20.0)
    assert not r.angular
    assert np.linalg.norm(r.trajectory.x[-1] - step.x_d) < 0.01


def test_noise_does_not_break_convergence():
    step = Step("yaw 90", yaw=90)
    r = run_step(ROV, step, duration=10.0, noise=Noise(attitude=math.radians(0.5), angular_velocity=0.01))
    assert np.degrees(quat.error_angle(step.q_d, r.trajectory.q[-1])) < 2.0
