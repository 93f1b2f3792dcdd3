"""The reference model (uuvctl.core.guidance) and the law's feed-forward,
against independent computations: the third-order filter's own transfer
function (scipy.signal), the chain of integrals, the limits, and the
tracking law written out from its equation."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from uuvctl.base import quaternion as quat
from uuvctl.core.control import ATTITUDE, DEPTH, FULL, Gains, pd_law
from uuvctl.core.guidance import ReferenceLimits, ReferenceModel, body_feedforward

DT = 1e-3
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def _fly(model, x_t, q_t, seconds, dt=DT):
    refs = [model.step(x_t, q_t, dt) for _ in range(int(round(seconds / dt)))]
    return (np.array([r.x_d for r in refs]), np.array([r.v_d for r in refs]), np.array([r.a_d for r in refs]),
            np.array([r.q_d for r in refs]), np.array([r.w_d for r in refs]))


def test_within_its_limits_the_position_filter_is_the_third_order_low_pass():
    """A small step never meets a limit: x_d is the step response of
    omega^3 / ((s + omega)(s^2 + 2 zeta omega s + omega^2))."""
    lim = ReferenceLimits(omega_n=0.8, zeta=0.9, v_max=10.0, a_max=10.0)
    model = ReferenceModel(np.zeros(3), LEVEL, lim)
    x, v, a, _, _ = _fly(model, [0.3, 0.0, 0.0], LEVEL, 15.0)
    w, z = lim.omega_n, lim.zeta
    t = np.arange(1, len(x) + 1) * DT
    system = signal.lti([w ** 3], np.polymul([1.0, w], [1.0, 2 * z * w, w ** 2]))
    _, y = signal.step(system, T=t)
    np.testing.assert_allclose(x[:, 0], 0.3 * y, atol=2e-4)  # first-order integration at 1 ms
    assert np.all(x[:, 1:] == 0.0)


def test_x_d_v_d_and_a_d_are_a_chain_of_integrals():
    model = ReferenceModel(np.zeros(3), LEVEL)
    x, v, a, _, _ = _fly(model, [6.0, -3.0, 2.0], LEVEL, 30.0, 0.01)
    np.testing.assert_allclose(np.diff(x, axis=0) / 0.01, v[1:], atol=1e-9)
    np.testing.assert_allclose(np.diff(v, axis=0) / 0.01, a[1:], atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(target=st.tuples(*[st.floats(-30.0, 30.0)] * 3), v_max=st.floats(0.1, 2.0), a_max=st.floats(0.05, 1.0))
def test_the_reference_never_exceeds_its_speed_or_acceleration(target, v_max, a_max):
    model = ReferenceModel(np.zeros(3), LEVEL, ReferenceLimits(v_max=v_max, a_max=a_max))
    for _ in range(1500):
        r = model.step(target, LEVEL, 0.02)
        assert np.linalg.norm(r.v_d) <= v_max * (1 + 1e-12)
        assert np.linalg.norm(r.a_d) <= a_max * (1 + 1e-9)


@pytest.mark.parametrize("direction", [(1, 0, 0), (1, 1, 0), (0.6, -0.3, 0.2)])
def test_a_10_m_go_to_arrives_at_the_speed_limit_without_overshoot(direction):
    """The issue's go-to: overshoot <= 1 %, arrival (within 1 % of the
    distance) within 10 % of the time the speed limit allows: the
    distance at v_max, plus the time to speed up and to slow down."""
    lim = ReferenceLimits(v_max=0.5, a_max=0.2)
    d = 10.0 * np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    model = ReferenceModel(np.zeros(3), LEVEL, lim)
    dt = 0.025  # the control rate's period
    x, v, _, _, _ = _fly(model, d, LEVEL, 60.0, dt)
    along = x @ d / 10.0  # progress along the go-to, m
    assert along.max() <= 10.0 * 1.01
    np.testing.assert_allclose(x[-1], d, atol=1e-3)
    t_arrive = (np.flatnonzero(np.abs(along - 10.0) > 0.1)[-1] + 1) * dt
    t_allowed = 10.0 / lim.v_max + lim.v_max / lim.a_max  # cruise, plus half of each ramp twice
    assert t_arrive <= 1.1 * t_allowed, (t_arrive, t_allowed)
    assert np.linalg.norm(v, axis=1).max() == pytest.approx(lim.v_max, rel=1e-6)  # it cruises at the limit
    # Straight: never off the line from the start to the target.
    off = x - np.outer(along / 10.0, d)
    assert np.abs(off).max() < 1e-9


def test_the_attitude_turns_the_short_way_at_its_rate_limit_and_stays_unit():
    lim = ReferenceLimits(w_max=math.radians(20.0), alpha_max=math.radians(40.0))
    model = ReferenceModel(np.zeros(3), LEVEL, lim)
    q_t = quat.from_euler(0.0, 0.0, math.radians(-135.0))  # the short way is negative yaw
    _, _, _, q, w = _fly(model, np.zeros(3), q_t, 20.0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.linalg.norm(w, axis=1).max() <= lim.w_max * (1 + 1e-12)
    assert w[:, 2].min() < -0.99 * lim.w_max and w[:, 2].max() <= 1e-12  # yaw rate only negative
    assert np.degrees(quat.error_angle(q_t, q[-1])) < 0.05
    # q_d' = T(q_d) w_d (eq. 2.4): the recorded rates integrate to the recorded attitude.
    q_dot = np.diff(q, axis=0) / DT
    expect = np.einsum("nij,nj->ni", quat.T(q[:-1]), w[1:])
    np.testing.assert_allclose(q_dot, expect, atol=1e-3)


def test_bad_input_is_refused():
    model = ReferenceModel(np.zeros(3), LEVEL)
    with pytest.raises(ValueError):
        model.step([np.nan, 0, 0], LEVEL, DT)
    with pytest.raises(ValueError):
        model.step(np.zeros(3), LEVEL, 0.0)
    with pytest.raises(ValueError):
        ReferenceLimits(v_max=-1.0)
    assert np.all(np.asarray(model.reference.x_d) == 0.0)  # nothing moved
    with pytest.raises(ValueError):
        model.step(np.zeros(3), [0.0, 0.0, 0.0, 0.0], DT)  # a zero quaternion is no attitude


def test_body_feedforward_rotates_into_the_vehicles_frame():
    model = ReferenceModel(np.zeros(3), LEVEL, ReferenceLimits(v_max=1.0, a_max=1.0))
    for _ in range(500):
        ref = model.step([10.0, 0.0, 0.0], quat.from_euler(0, 0, 0.5), DT)
    q = quat.from_euler(0.0, 0.0, math.pi / 2)  # the vehicle faces east
    nu_d, nu_dot_d = body_feedforward(ref, q)
    # North in the world is -y (port) in a body that faces east.
    assert nu_d[1] == pytest.approx(-ref.v_d[0]) and abs(nu_d[0]) < 1e-12
    assert nu_dot_d[1] == pytest.approx(-ref.a_d[0])
    np.testing.assert_allclose(quat.R(q) @ nu_d[3:], quat.R(np.array(ref.q_d)) @ np.array(ref.w_d),
                               atol=1e-12)  # the same rate in the world


# -- the law's feed-forward ----------------------------------------------------------
GAINS = Gains(Kx=[10.0, 20.0, 30.0], c=[20.0, 15.0, 10.0], Kd=[5.0, 6.0, 7.0, 1.0, 2.0, 3.0])


def _tracking_law(x, q, nu, x_d, q_d, nu_d, tau_ff, g, mask):
    """tau = -Kd (nu - nu_d) - Kp z + g + M nu_dot_d, written out (eq. 2.11 with
    Kp = blkdiag(R^T Kx, c I)), open linear DOFs taking no part."""
    m = np.concatenate([mask, np.ones(3)])
    q_err = quat.error(q_d, q)
    z = np.concatenate([mask * (x - x_d), np.sign(q_err[0]) * q_err[1:]])
    Kp_z = np.concatenate([quat.R(q).T @ (np.asarray(GAINS.Kx) * z[:3]), np.asarray(GAINS.c) * z[3:]])
    return -np.asarray(GAINS.Kd) * m * (nu - nu_d) - Kp_z + g + m * tau_ff


@pytest.mark.parametrize("mode, mask", [(FULL, [1, 1, 1]), (DEPTH, [0, 0, 1]), (ATTITUDE, [0, 0, 0])])
def test_the_tracking_law_is_its_equation(mode, mask):
    rng = np.random.default_rng(7)
    for _ in range(20):
        x, x_d = rng.normal(size=3), rng.normal(size=3)
        q, q_d = quat.normalize(rng.normal(size=4)), quat.normalize(rng.normal(size=4))
        nu, nu_d, tau_ff, g = (rng.normal(size=6) for _ in range(4))
        tau, _ = pd_law(x, q, nu, x_d, q_d, GAINS, g, mode, nu_d=nu_d, tau_ff=tau_ff)
        np.testing.assert_allclose(tau, _tracking_law(x, q, nu, x_d, q_d, nu_d, tau_ff, g, np.array(mask, float)),
                                   atol=1e-12)
        # Without a reference: eq. 2.11 itself, the same as zero feed-forward.
        plain, _ = pd_law(x, q, nu, x_d, q_d, GAINS, g, mode)
        np.testing.assert_allclose(plain, _tracking_law(x, q, nu, x_d, q_d, np.zeros(6), np.zeros(6), g,
                                                        np.array(mask, float)), atol=1e-12)


def test_on_the_reference_the_law_gives_the_model_its_inverse_dynamics():
    """A vehicle exactly on its reference (z = 0, nu = nu_d) gets g + M nu_dot_d."""
    x, q = np.array([1.0, 2.0, 3.0]), quat.from_euler(0.1, -0.2, 0.3)
    nu_d, tau_ff, g = np.arange(6.0), np.linspace(-1, 1, 6), np.array([0, 0, 1.5, 0.2, -0.1, 0])
    tau, z = pd_law(x, q, nu_d, x, q, GAINS, g, FULL, nu_d=nu_d, tau_ff=tau_ff)
    np.testing.assert_allclose(z, 0.0, atol=1e-15)
    np.testing.assert_allclose(tau, g + tau_ff, atol=1e-12)


def test_the_tracking_law_runs_on_a_batch():
    rng = np.random.default_rng(3)
    n = 5
    x, x_d = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    q, q_d = quat.normalize(rng.normal(size=(n, 4))), quat.normalize(rng.normal(size=(n, 4)))
    nu, nu_d, tau_ff, g = (rng.normal(size=(n, 6)) for _ in range(4))
    tau, _ = pd_law(x, q, nu, x_d, q_d, GAINS, g, FULL, nu_d=nu_d, tau_ff=tau_ff)
    for i in range(n):
        one, _ = pd_law(x[i], q[i], nu[i], x_d[i], q_d[i], GAINS, g[i], FULL, nu_d=nu_d[i], tau_ff=tau_ff[i])
        np.testing.assert_allclose(tau[i], one, atol=1e-12)
