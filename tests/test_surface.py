"""The water surface: buoyancy and its moment scale with the submerged part
of the profile's hull, checked against hand computations from the profile,
an independent point count of the box, and between the compiled kernel and
the reference equations."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uuvctl.base import quaternion as quat
from uuvctl.model.vehicle import load_vehicle
from uuvctl.sim import kernel
from uuvctl.sim.dynamics import pack, rk4_step
from uuvctl.sim.simulator import Simulator

ROV = load_vehicle("bluerov2_heavy")
HEAVY = load_vehicle("bluerov2_heavy_vonbenzon")  # W > B: it sinks
RHO = 1000.0  # kg/m^3, fresh water


def box_points(v, n=60):
    """A regular grid of n^3 points filling the hull box (body frame)."""
    u = (np.arange(n) + 0.5) / n - 0.5
    return np.stack(np.meshgrid(u, u, u, indexing="ij"), axis=-1).reshape(-1, 3) * v.hull + v.r_b


def test_the_kernel_cuts_the_hull_as_the_reference_does():
    from uuvctl.model import vehicle

    assert kernel.HULL_CELLS == vehicle.HULL_CELLS


def test_shipped_hulls_hold_the_displaced_volume():
    """B = rho g V: the Wu profile gives W, B and m (g = W / m), fresh water;
    the von Benzon profile gives V itself."""
    g = ROV.W / ROV.m
    assert np.prod(ROV.hull) == pytest.approx(ROV.B / (RHO * g), rel=2e-3)
    assert np.prod(HEAVY.hull) == pytest.approx(0.0134, rel=2e-3)


@pytest.mark.parametrize("z", [-0.2, -0.05, 0.0, 0.03, 0.0711, 0.2])
def test_a_level_box_is_submerged_by_its_depth(z):
    """Level, the box spans depths z - H/2 .. z + H/2 (r_b = 0): the part below
    the surface is a slab of height clip(z + H/2, 0, H), centred halfway down it."""
    H = ROV.hull[2]
    sub = np.clip(z + H / 2, 0.0, H)
    fraction, centroid = ROV.submerged(z, [1.0, 0, 0, 0])
    assert fraction == pytest.approx(sub / H, abs=1e-12)
    if sub > 0:
        np.testing.assert_allclose(centroid, [0.0, 0.0, H / 2 - sub / 2], atol=1e-12)


def test_a_tilted_box_against_a_count_of_its_points():
    """Any attitude: the fraction of the box below the surface and its centroid
    agree with a count of 216,000 points filling the box. The vehicle is
    loaded here, not at import, so that the test covers how it cuts its hull."""
    v = load_vehicle("bluerov2_heavy")
    rng = np.random.default_rng(3)
    points = box_points(v)
    for _ in range(60):
        q, z = quat.normalize(rng.normal(size=4)), rng.uniform(-0.15, 0.15)
        wet = z + points @ quat.down_in_body(q) > 0
        fraction, centroid = v.submerged(z, q)
        assert fraction == pytest.approx(wet.mean(), abs=0.006)
        if wet.mean() > 0.05:
            np.testing.assert_allclose(centroid, points[wet].mean(axis=0), atol=0.012)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), with_current=st.booleans())
def test_the_kernel_equals_the_reference_at_the_surface(seed, with_current):
    rng = np.random.default_rng(seed)
    s = pack([*rng.normal(size=2), rng.uniform(-0.35, 0.35)], quat.normalize(rng.normal(size=4)),
             rng.normal(size=6))
    tau, current = rng.normal(size=6) * 20, (rng.normal(size=3) if with_current else None)
    for v in (ROV, HEAVY):
        for surface in (0.0, 0.1, None):
            ref = rk4_step(v, s, tau, 1e-3, current, surface)
            ours = kernel.rk4_hold(s, tau, kernel.params(v), 1e-3, 1, current, surface)
            np.testing.assert_allclose(ours, ref, atol=1e-13)


def test_a_buoyant_vehicle_released_at_1_m_comes_to_rest_floating():
    """No thrust, released level at 1 m: it rises and floats with the
    submerged volume that carries its weight, V_s = m / rho, where rho =
    B m / (W V) follows from B = rho g V and W = m g. Level (r_g below r_b),
    the hull is then submerged to the draft V_s / (L W), so its centre r_b
    rests at draft - H / 2 below the surface."""
    L, Wd, H = ROV.hull
    rho = ROV.B * ROV.m / (ROV.W * np.prod(ROV.hull))
    V_s = ROV.m / rho
    z_rest = V_s / (L * Wd) - H / 2 - ROV.r_b[2]  # the box's bottom, r_b,z + H/2 below the origin, at the draft
    traj = Simulator(ROV, control_rate=10.0).run(lambda t, s: np.zeros(6), pack([0, 0, 1.0], [1, 0, 0, 0],
                                                                                 np.zeros(6)), 150.0,
                                                 record_every_step=False)
    s = traj.s[-1]
    assert s[2] == pytest.approx(z_rest, abs=2e-4)  # 0.0686 m: the top of the box 2.5 mm out of the water
    assert np.degrees(quat.error_angle([1.0, 0, 0, 0], s[3:7])) < 0.01
    assert np.abs(s[7:]).max() < 1e-4
    fraction, _ = ROV.submerged(s[2], s[3:7])
    assert fraction * np.prod(ROV.hull) == pytest.approx(V_s, rel=1e-3)
    assert traj.x[:, 2].min() > z_rest - 0.05  # it rose to the surface and stopped there, not out of the water
    assert ROV.floating_depth() == pytest.approx(z_rest, abs=1e-12) and HEAVY.floating_depth() is None


def test_a_heavy_vehicle_sinks_from_the_surface_and_a_tilted_float_rights_itself():
    s = kernel.rk4_hold(pack([0, 0, 0.0], [1, 0, 0, 0], np.zeros(6)), np.zeros(6), kernel.params(HEAVY), 1e-3,
                        20_000)
    assert s[2] > 0.5  # W > B: down it goes
    tilted = pack([0, 0, 0.0686], quat.from_euler(np.radians(30), np.radians(-20), 0.0), np.zeros(6))
    s = kernel.rk4_hold(tilted, np.zeros(6), kernel.params(ROV), 1e-3, 60_000)
    roll, pitch, _ = quat.to_euler(s[3:7])
    assert abs(np.degrees(roll)) < 0.5 and abs(np.degrees(pitch)) < 0.5 and s[2] == pytest.approx(0.0686, abs=1e-3)


def test_below_the_hull_the_surface_changes_nothing():
    """Deeper than the hull reaches, the model is g(q) of eq. 2.9-2.10 as in
    open water, to the last bit; so is a profile without a hull."""
    s = pack([0.3, -0.2, 2.0], quat.from_euler(0.4, -0.3, 1.0), [0.2, 0.1, -0.1, 0.3, -0.2, 0.1])
    tau = np.array([3.0, -2.0, 1.0, 0.2, -0.1, 0.3])
    P = kernel.params(ROV)
    np.testing.assert_array_equal(kernel.rk4_hold(s, tau, P, 1e-3, 100),
                                  kernel.rk4_hold(s, tau, P, 1e-3, 100, surface=None))
    data = ROV.to_dict()
    del data["hull"]
    no_hull = type(ROV).from_dict(data)
    at_surface = pack([0, 0, 0.0], [1, 0, 0, 0], np.zeros(6))
    np.testing.assert_allclose(no_hull.g_at(0.0, [1, 0, 0, 0]), no_hull.g([1, 0, 0, 0]))
    s1 = kernel.rk4_hold(at_surface, np.zeros(6), kernel.params(no_hull), 1e-3, 1000)
    assert s1[9] < 0  # no hull: fully buoyant at the surface, it rises through it


def test_g_at_level_by_hand_with_the_buoyancy_ahead_of_the_origin():
    """Level, with the profile's r_b moved 5 cm forward: the submerged slab of
    height s = clip(z + H/2, 0, H) carries B_s = B s / H, its centroid is 5 cm
    ahead, and g = [0, 0, B_s - W, 0, -0.05 B_s, 0] (r_g is straight above k,
    so W adds no moment). The surface is at z = 0 unless told, and a batch of
    depths gives one row per depth."""
    data = ROV.to_dict()
    data["center_of_buoyancy"] = [0.05, 0.0, 0.0]
    v = type(ROV).from_dict(data)
    B, W, H = 114.8, 112.8, 0.1422  # the profile's raw numbers (N, N, m)
    z = np.array([-0.1, -0.03, 0.0, 0.04, 0.3])
    B_s = B * np.clip(z + H / 2, 0.0, H) / H
    expected = np.zeros((5, 6))
    expected[:, 2] = B_s - W
    expected[:, 4] = -0.05 * B_s
    level = np.tile([1.0, 0, 0, 0], (5, 1))
    np.testing.assert_allclose(v.g_at(z, level), expected, atol=1e-9)
    np.testing.assert_allclose(v.g_at(z[1], [1.0, 0, 0, 0]), expected[1], atol=1e-9)
    # The surface raised by 0.5 m: the same cut 0.5 m higher.
    np.testing.assert_allclose(v.g_at(z - 0.5, level, surface=-0.5), expected, atol=1e-9)


def test_without_a_surface_every_depth_is_fully_submerged():
    """surface=None: the whole hull under water at any depth, buoyancy at r_b,
    one row per depth of a batch even for a single attitude."""
    z = np.array([-1.0, 0.0, 0.05, 2.0])
    fraction, centroid = ROV.submerged(z, [1.0, 0, 0, 0], surface=None)
    np.testing.assert_array_equal(fraction, np.ones(4))
    np.testing.assert_array_equal(centroid, np.zeros((4, 3)))  # r_b = 0 in the profile


def test_floating_depth_by_hand_with_the_buoyancy_below_the_origin():
    """Archimedes, level: the draft is W/B of the height H, and the box's bottom
    lies r_b,z + H/2 below the origin. With r_b,z = 0.01 m and the profile's
    W = 112.8 N, B = 114.8 N, H = 0.1422 m: z = 112.8/114.8 * 0.1422 - 0.0711
    - 0.01. A neutral vehicle (W = B) has no single resting depth: None."""
    data = ROV.to_dict()
    data["center_of_buoyancy"] = [0.0, 0.0, 0.01]
    v = type(ROV).from_dict(data)
    assert v.floating_depth() == pytest.approx(112.8 / 114.8 * 0.1422 - 0.0711 - 0.01, abs=1e-12)
    assert v.floating_depth(surface=-2.0) == pytest.approx(112.8 / 114.8 * 0.1422 - 0.0711 - 0.01 - 2.0, abs=1e-12)
    data["buoyancy"] = data["weight"]
    assert type(ROV).from_dict(data).floating_depth() is None


def test_a_hull_out_of_the_water_has_no_buoyancy_and_warns_nothing():
    """Lifted clear of the surface: nothing submerged, g is the weight alone,
    and the empty cut (0 / 0 for its centroid) raises no floating-point warning."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fraction, centroid = ROV.submerged(-1.0, [1.0, 0, 0, 0])
        g = ROV.g_at(-1.0, [1.0, 0, 0, 0])
    assert fraction == 0.0
    np.testing.assert_array_equal(centroid, ROV.r_b)
    np.testing.assert_allclose(g, [0, 0, -112.8, 0, 0, 0], atol=1e-12)  # -W k, r_g straight above k


def test_a_batch_of_attitudes_with_level_faces_by_hand():
    """Level, the box spans its height H = 0.1422 m; rolled 90 deg it lies on
    its side and spans its width 0.3218 m. At z = 0.02 m the submerged fraction
    is (z + H/2) / H and (z + 0.3218/2) / 0.3218; without a surface, one full
    row per attitude."""
    level, side = [1.0, 0, 0, 0], quat.from_euler(np.pi / 2, 0.0, 0.0)
    fraction, _ = ROV.submerged(0.02, np.array([level, side]))
    np.testing.assert_allclose(fraction, [(0.02 + 0.0711) / 0.1422, (0.02 + 0.1609) / 0.3218], atol=1e-9)
    fraction, centroid = ROV.submerged(0.02, np.array([level, side]), surface=None)
    assert fraction.shape == (2,) and centroid.shape == (2, 3)
