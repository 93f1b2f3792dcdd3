"""The simulator against independent integrators and physical facts."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from uuvctl.base import quaternion as quat
from uuvctl.core.control import FULL, Gains, Limits
from uuvctl.model.vehicle import Vehicle, load_vehicle
from uuvctl.sim import kernel
from uuvctl.sim.dynamics import derivative, pack, rk4_step
from uuvctl.sim.simulator import Noise, Simulator, batch_pd_controller, pd_controller

ROV = load_vehicle("bluerov2_heavy")


def neutral_vehicle():
    """W = B and r_g = r_b: g(q) = 0."""
    data = ROV.to_dict()
    data.update(buoyancy=data["weight"], center_of_buoyancy=data["center_of_gravity"])
    return Vehicle.from_dict(data, name="neutral")


def random_state(rng):
    return pack(rng.normal(size=3), quat.normalize(rng.normal(size=4)), rng.normal(size=6))


@settings(max_examples=30)
@given(seed=st.integers(0, 10_000), with_current=st.booleans())
def test_compiled_kernel_equals_the_reference_equations(seed, with_current):
    rng = np.random.default_rng(seed)
    s, tau = random_state(rng), rng.normal(size=6) * 20
    current = rng.normal(size=3) if with_current else None
    for v in (ROV, load_vehicle("bluerov2_heavy_vonbenzon")):
        ref = rk4_step(v, s, tau, 1e-3, current)
        np.testing.assert_allclose(kernel.rk4_hold(s, tau, kernel.params(v), 1e-3, 1, current), ref, atol=1e-13)


def test_rk4_matches_solve_ivp():
    s0 = pack([0.0, 0.0, 0.0], quat.from_euler(0.3, -0.2, 1.0), [0.5, -0.2, 0.1, 0.6, -0.4, 0.8])
    tau = np.array([10.0, -5.0, 3.0, 0.5, -0.3, 0.7])
    current = np.array([0.2, -0.1, 0.05])
    duration = 5.0
    ref = solve_ivp(lambda t, s: derivative(ROV, s, tau, current, surface=None), (0, duration), s0,
                    method="DOP853", rtol=1e-9, atol=1e-11)
    ours = kernel.rk4_hold(s0, tau, kernel.params(ROV), 1e-3, int(duration / 1e-3), current, surface=None)
    expected = ref.y[:, -1]
    expected[3:7] /= np.linalg.norm(expected[3:7])
    np.testing.assert_allclose(ours, expected, atol=1e-7)


def test_kinetic_energy_never_increases_without_forcing():
    v = neutral_vehicle()
    s = pack(np.zeros(3), quat.from_euler(0.5, 0.2, -1.0), [1.0, -0.5, 0.3, 1.5, -1.0, 2.0])
    P = kernel.params(v)
    T_prev = v.kinetic_energy(s[7:])
    for _ in range(3000):
        s = kernel.rk4_hold(s, np.zeros(6), P, 1e-3, surface=None)
        T = v.kinetic_energy(s[7:])
        assert T <= T_prev * (1 + 1e-12)
        T_prev = T
    assert T_prev < 0.5 * v.kinetic_energy(np.array([1.0, -0.5, 0.3, 1.5, -1.0, 2.0]))


def lyapunov(v, s, x_d, q_d, gains):
    """Fjellstad & Fossen (1994): V = nu^T M nu / 2 + x~^T Kx x~ / 2 + 2c (1 - |eta~|),
    with V_dot = -nu^T (D + Kd) nu <= 0 for the law of eq. 2.11."""
    x_err = s[..., :3] - x_d
    eta = quat.error(q_d, s[..., 3:7])[..., 0]
    return (
        v.kinetic_energy(s[..., 7:])
        + 0.5 * np.sum(gains.Kx * x_err**2, axis=-1)
        + 2.0 * gains.c[0] * (1.0 - np.abs(eta))
    )


@pytest.mark.parametrize("target", [(0.3, -0.4, 2.5), (1.2, 0.6, -2.0)])
def test_lyapunov_function_decreases_in_closed_loop(target):
    gains = Gains(Kx=8.0, c=20.0, Kd=5.0)
    x_d, q_d = np.array([1.0, -2.0, 0.5]), quat.from_euler(*target)
    # Control at the integration rate, so the loop is (nearly) continuous.
    sim = Simulator(ROV, dt=1e-3, control_rate=1000.0, surface=None)  # V holds in open water
    s0 = pack(np.zeros(3), [1.0, 0, 0, 0], [0.2, 0.0, -0.1, 0.0, 0.3, 0.0])
    traj = sim.run(pd_controller(ROV, gains, x_d, q_d, FULL, control_rate=1000.0), s0, 20.0)
    V = lyapunov(ROV, traj.s, x_d, q_d, gains)
    assert np.all(np.diff(V) <= 1e-9 * V[0])
    assert V[-1] < 1e-2 * V[0]


def test_controller_runs_at_its_own_rate_with_zero_order_hold():
    calls = []

    def ctl(t, s):
        calls.append(t)
        return np.full(6, float(len(calls)))

    sim = Simulator(ROV, dt=1e-3, control_rate=40.0)
    traj = sim.run(ctl, pack(np.zeros(3), [1, 0, 0, 0], np.zeros(6)), 1.0)
    np.testing.assert_allclose(calls, np.arange(40) / 40.0)
    changes = np.flatnonzero(np.any(np.diff(traj.tau, axis=0) != 0, axis=1)) + 1
    np.testing.assert_allclose(traj.t[changes], np.arange(1, 40) / 40.0)


def test_control_period_must_be_whole_steps():
    with pytest.raises(ValueError, match="whole number"):
        Simulator(ROV, dt=1e-3, control_rate=30.0)


def test_thrust_limits_bound_the_applied_wrench():
    sim = Simulator(ROV, thrust_limits=Limits(force=10.0, torque=2.0))
    traj = sim.run(lambda t, s: np.array([100.0, 50, 0, 5, 5, 5]), pack(np.zeros(3), [1, 0, 0, 0], np.zeros(6)), 0.5)
    assert np.all(np.linalg.norm(traj.tau[:, :3], axis=1) <= 10.0 + 1e-9)
    assert np.all(np.linalg.norm(traj.tau[:, 3:], axis=1) <= 2.0 + 1e-9)
    # direction kept
    np.testing.assert_allclose(traj.tau[0, :3] / np.linalg.norm(traj.tau[0, :3]), np.array([2, 1, 0]) / np.sqrt(5))


def test_measurement_noise_has_the_requested_spread():
    noise = Noise(position=0.05, attitude=0.01, linear_velocity=0.02, angular_velocity=0.03)
    rng = np.random.default_rng(1)
    s = np.tile(pack(np.zeros(3), [1, 0, 0, 0], np.zeros(6)), (20000, 1))
    noisy = noise.apply(s, rng)
    assert np.std(noisy[:, :3]) == pytest.approx(0.05, rel=0.03)
    assert np.std(noisy[:, 7:10]) == pytest.approx(0.02, rel=0.03)
    assert np.std(noisy[:, 10:]) == pytest.approx(0.03, rel=0.03)
    angles = quat.error_angle(np.array([1.0, 0, 0, 0]), noisy[:, 3:7])
    # |N(0, s^2 I3)| is Maxwell distributed with mean 2 s sqrt(2/pi).
    assert np.mean(angles) == pytest.approx(2 * 0.01 * np.sqrt(2 / np.pi), rel=0.03)
    np.testing.assert_allclose(np.linalg.norm(noisy[:, 3:7], axis=1), 1.0)


def test_vehicle_drifts_with_a_constant_current():
    """A neutral vehicle left alone in a current ends up moving with the water."""
    v = neutral_vehicle()
    current = np.array([0.3, -0.2, 0.0])
    sim = Simulator(v, current=current)
    traj = sim.run(lambda t, s: np.zeros(6), pack(np.zeros(3), [1, 0, 0, 0], np.zeros(6)), 60.0,
                   record_every_step=False)
    world_velocity = quat.R(traj.q[-1]) @ traj.nu[-1, :3]
    np.testing.assert_allclose(world_velocity, current, atol=1e-3)


def test_batch_of_gain_sets_equals_single_runs():
    Kd = np.array([2.0, 5.0, 8.0, 12.0])
    gains = Gains(Kx=0.0, c=np.repeat([[20.0]], 4, 0).repeat(3, 1), Kd=Kd[:, None].repeat(6, 1))
    q_d = quat.from_euler(0, 0, np.radians(90))
    s0 = np.tile(pack(np.zeros(3), [1, 0, 0, 0], np.zeros(6)), (4, 1))
    sim = Simulator(ROV)
    batch = sim.run(batch_pd_controller(ROV, gains, np.zeros(3), q_d), s0, 3.0, record_every_step=False)
    for i, kd in enumerate(Kd):
        single = Simulator(ROV).run(pd_controller(ROV, Gains(0.0, 20.0, kd), np.zeros(3), q_d), s0[i], 3.0,
                                    record_every_step=False)
        np.testing.assert_allclose(batch.s[:, i], single.s, atol=1e-12)


def test_batch_of_different_vehicles_equals_single_runs():
    vehicles = [ROV, load_vehicle("bluerov2_heavy_vonbenzon")]
    q_d = quat.from_euler(0.3, 0.0, 1.0)
    gains = Gains(Kx=5.0, c=20.0, Kd=5.0)
    s0 = np.tile(pack(np.zeros(3), [1, 0, 0, 0], np.zeros(6)), (2, 1))
    batch = Simulator(vehicles).run(batch_pd_controller(vehicles, gains, [0.5, 0, 0.2], q_d, FULL), s0, 2.0,
                                    record_every_step=False)
    for i, v in enumerate(vehicles):
        single = Simulator(v).run(pd_controller(v, gains, [0.5, 0, 0.2], q_d, FULL), s0[i], 2.0,
                                  record_every_step=False)
        np.testing.assert_allclose(batch.s[:, i], single.s, atol=1e-12)


def test_bad_initial_state_is_refused():
    sim = Simulator(ROV)
    with pytest.raises(ValueError):
        sim.run(lambda t, s: np.zeros(6), np.full(13, np.nan), 1.0)
    with pytest.raises(ValueError, match="zero"):
        sim.run(lambda t, s: np.zeros(6), np.zeros(13), 1.0)


def test_the_simulated_vehicle_flies_the_saturated_wrench():
    """A controller asking for 50 N (30, 40) and 5 N m (0, 3, 4) against limits
    of 10 N and 1 N m: the plant must be driven by (6, 8) N and (0, 0.6, 0.8)
    N m (scaled by hand), so the run equals an unlimited run of that wrench,
    and differs from one of the wrench asked for."""
    asked = np.array([30.0, 40.0, 0.0, 0.0, 3.0, 4.0])
    by_hand = np.array([6.0, 8.0, 0.0, 0.0, 0.6, 0.8])
    s0 = pack(np.zeros(3), quat.from_euler(0.1, 0.0, 0.3), np.zeros(6))
    limited = Simulator(ROV, thrust_limits=Limits(force=10.0, torque=1.0)).run(lambda t, s: asked, s0, 1.0)
    reference = Simulator(ROV).run(lambda t, s: by_hand, s0, 1.0)
    np.testing.assert_allclose(limited.tau, np.broadcast_to(by_hand, limited.tau.shape))
    np.testing.assert_allclose(limited.s, reference.s, atol=1e-12)
    free = Simulator(ROV).run(lambda t, s: asked, s0, 1.0)
    assert np.linalg.norm(free.x[-1] - limited.x[-1]) > 0.5


def _terminal_speed(linear, quadratic, force):
    """Speed at which |linear| s + |quadratic| s^2 = force (Tables A.3)."""
    a, b = abs(quadratic), abs(linear)
    return (-b + np.sqrt(b * b + 4 * a * force)) / (2 * a)


@pytest.mark.parametrize("dof, force", [(0, 20.0), (1, 15.0), (5, 1.0)])
def test_constant_thrust_reaches_the_terminal_speed_of_the_damping_table(dof, force):
    """A neutral vehicle under a constant body force (surge, sway) or torque
    (yaw) settles where the profile's linear plus quadratic damping balances
    it, solved here by hand from the published coefficients. r_g = r_b = 0:
    with the centre of gravity below the origin, a force at the origin would
    also pitch or roll the vehicle."""
    data = ROV.to_dict()
    data.update(buoyancy=data["weight"], center_of_gravity=[0.0, 0.0, 0.0], center_of_buoyancy=[0.0, 0.0, 0.0])
    v = Vehicle.from_dict(data, name="centred")
    tau = np.zeros(6)
    tau[dof] = force
    s = kernel.rk4_hold(pack(np.zeros(3), [1, 0, 0, 0], np.zeros(6)), tau, kernel.params(v), 1e-3, 60_000,
                        surface=None)  # open water
    expected = _terminal_speed(ROV.to_dict()["linear_damping"][dof], ROV.to_dict()["quadratic_damping"][dof], force)
    nu = s[7:]
    assert nu[dof] == pytest.approx(expected, rel=1e-4)
    assert np.abs(np.delete(nu, dof)).max() < 1e-6  # no coupling into the other DOFs


def test_the_positively_buoyant_heavy_rises_at_its_terminal_speed():
    """B - W = 2 N lifts the level BlueROV2 Heavy (z down, so w < 0) until heave
    damping balances it: from 20 m down, it is still 10 m deep after the 60 s."""
    s = kernel.rk4_hold(pack([0.0, 0.0, 20.0], [1, 0, 0, 0], np.zeros(6)), np.zeros(6), kernel.params(ROV), 1e-3,
                        60_000)
    d = ROV.to_dict()
    expected = _terminal_speed(d["linear_damping"][2], d["quadratic_damping"][2], d["buoyancy"] - d["weight"])
    assert s[9] == pytest.approx(-expected, rel=1e-4)
    assert 5.0 < s[2] < 20.0  # it has risen
