"""The quaternion sign near 180 deg: with a noisy attitude estimate the
thesis' sgn(eta~) makes the torque chatter; the hysteresis of Mayhew,
Sanfelice & Teel (2011) stops it."""

import math

import numpy as np
import pytest

from uuvctl.base import quaternion as quat
from uuvctl.core.control import Gains, HysteresisSign, PDController
from uuvctl.model.vehicle import load_vehicle
from uuvctl.sim.dynamics import pack
from uuvctl.sim.simulator import Noise, Simulator, pd_controller

ROV = load_vehicle("bluerov2_heavy")


def yaw_torques(width: float, seed: int) -> np.ndarray:
    q_d = quat.from_euler(0, 0, math.radians(179.9))
    sim = Simulator(ROV, noise=Noise(attitude=math.radians(5.0)), seed=seed, surface=None)  # a poor attitude estimate
    ctl = pd_controller(ROV, Gains(0.0, 20.0, 5.0), np.zeros(3), q_d, sign_hysteresis=width)
    traj = sim.run(ctl, pack(np.zeros(3), [1, 0, 0, 0], np.zeros(6)), 4.0, record_every_step=False)
    err = quat.error_angle(q_d, traj.q)
    assert np.mean(err[-40:]) < math.radians(3.0)  # both get there in the end
    # The ticks spent near 180 deg, where the sign of eta~ is in doubt (after
    # that, noise flips the small holding torque with either law).
    near = err[:-1] > math.radians(150.0)
    return traj.tau[:-1, 5][near]


def flips(tau_n: np.ndarray) -> int:
    s = np.sign(tau_n[np.abs(tau_n) > 1e-9])
    return int(np.sum(s[1:] != s[:-1]))


def test_hysteresis_removes_the_torque_chatter_of_a_179_9_degree_step():
    """20 noisy runs of each: yaw torque sign flips while the error is still
    above 150 deg."""
    thesis = [flips(yaw_torques(0.0, seed)) for seed in range(20)]
    hybrid = [flips(yaw_torques(0.1, seed)) for seed in range(20)]
    print(f"yaw torque sign flips near 180 deg over 20 runs: thesis law {sum(thesis)} "
          f"(worst run {max(thesis)}), hysteresis 0.1: {sum(hybrid)} (worst {max(hybrid)})")
    assert sum(thesis) >= 20
    assert sum(hybrid) * 10 <= sum(thesis)


def test_width_zero_is_the_thesis_sign():
    s = HysteresisSign(0.0)
    assert [s(e) for e in (0.3, -0.01, 0.0, 0.02, -0.5)] == [1.0, -1.0, 1.0, 1.0, -1.0]


def test_hysteresis_switches_only_beyond_the_width():
    s = HysteresisSign(0.1)
    assert [s(e) for e in (0.05, -0.05, -0.09, -0.11, 0.05, 0.09, 0.2)] == [1, 1, 1, -1, -1, -1, 1]
    s.reset()
    assert s(-0.05) == -1.0  # after a reset the sign starts from sgn(eta~) again
    with pytest.raises(ValueError):
        HysteresisSign(1.0)


def test_controller_uses_the_hysteresis_sign():
    ctl = PDController(ROV.g, Gains(), sign_hysteresis=0.2)
    q_d = quat.from_euler(0, 0, math.radians(170))
    a = ctl.compute(np.zeros(3), [1, 0, 0, 0], np.zeros(6), np.zeros(3), q_d).tau[5]  # eta~ > 0: h = +1
    q_past = quat.from_euler(0, 0, math.radians(-20))  # 190 deg away: eta~ < 0 but within the band
    b = ctl.compute(np.zeros(3), q_past, np.zeros(6), np.zeros(3), q_d).tau[5]
    thesis = PDController(ROV.g, Gains()).compute(np.zeros(3), q_past, np.zeros(6), np.zeros(3), q_d).tau[5]
    assert np.sign(a) == np.sign(b) == -np.sign(thesis)  # kept turning the same way
