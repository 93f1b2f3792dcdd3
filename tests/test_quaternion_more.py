"""The rest of the quaternion module against scipy and numpy: rotation
vectors, axis-angle, error angles, the down axis, cross products, the batch
forms, and the edges (sgn of arrays, the smallest norm, small angles)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from uuvctl.base import quaternion as quat

finite = st.floats(-1.0, 1.0, allow_nan=False)
raw_quat = st.tuples(finite, finite, finite, finite).filter(lambda v: np.linalg.norm(v) > 0.1)
vec3 = st.tuples(*(st.floats(-10, 10, allow_nan=False),) * 3).map(np.array)


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def scipy_rot(q):
    q = np.asarray(q)
    return Rotation.from_quat(np.stack([q[..., 1], q[..., 2], q[..., 3], q[..., 0]], axis=-1))


def batch(n=6, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@given(raw_quat)
def test_rotation_vector_is_scipys_shortest_rotvec(v):
    """At exactly 180 deg both directions are shortest: either sign will do."""
    q = unit(v)
    ref = scipy_rot(q).as_rotvec()
    for ours in (quat.rotation_vector(q), quat.rotation_vector(-q)):  # q and -q: one attitude
        if abs(np.linalg.norm(ref) - np.pi) < 1e-9 and np.allclose(ours, -ref, atol=1e-9):
            continue
        np.testing.assert_allclose(ours, ref, atol=1e-9)


def test_rotation_vector_of_tiny_and_zero_rotations():
    """Below the 1e-12 guard the small-angle limit 2 eps is used: exact to
    rounding (2 atan(s)/s = 2 - 2 s^2/3 + ...)."""
    for s in (0.0, 1e-13, 1e-9, 1e-6):
        q = np.array([np.sqrt(1 - s * s), s, -2 * s / 3, 0.0])
        q /= np.linalg.norm(q)
        np.testing.assert_allclose(quat.rotation_vector(q), scipy_rot(q).as_rotvec(), rtol=1e-9, atol=1e-300)
    # |eps| exactly at the guard: 2 atan(1e-12) / 1e-12 = 2 to rounding, either branch
    np.testing.assert_allclose(quat.rotation_vector([1.0, 1e-12, 0.0, 0.0]), [2e-12, 0, 0], rtol=1e-12)


def test_rotation_vector_of_a_batch():
    q = batch()
    q[2] = [1.0, 0, 0, 0]
    np.testing.assert_allclose(quat.rotation_vector(q), scipy_rot(q).as_rotvec(), atol=1e-9)


@given(vec3, st.floats(-6.0, 6.0, allow_nan=False))
def test_from_axis_angle_is_scipys(axis, angle):
    if np.linalg.norm(axis) < 1e-3:
        return
    a = unit(axis)
    q = quat.from_axis_angle(a, angle)
    np.testing.assert_allclose(quat.R(q), Rotation.from_rotvec(a * angle).as_matrix(), atol=1e-12)
    assert q[0] == pytest.approx(np.cos(angle / 2))


def test_from_axis_angle_of_a_batch():
    axes = np.eye(3)
    angles = np.array([0.1, -0.2, 3.0])
    q = quat.from_axis_angle(axes, angles)
    assert q.shape == (3, 4)
    np.testing.assert_allclose(quat.R(q), Rotation.from_rotvec(axes * angles[:, None]).as_matrix(), atol=1e-12)


@given(raw_quat, raw_quat)
def test_error_angle_is_the_geodesic_distance(a, b):
    q_d, q = unit(a), unit(b)
    assert quat.error_angle(q_d, q) == pytest.approx((scipy_rot(q_d).inv() * scipy_rot(q)).magnitude(), abs=1e-6)


def test_error_angle_by_hand_and_of_a_batch():
    """30 deg and 190 deg (= 170 deg the short way) of yaw; identical: 0 (|eta~|
    may round to just above 1, which the clip must absorb)."""
    q_d = quat.from_euler(0, 0, 0.0)
    yaws = np.radians([30.0, 190.0, 0.0])
    q = quat.from_euler(0 * yaws, 0 * yaws, yaws)
    np.testing.assert_allclose(quat.error_angle(q_d, q), np.radians([30.0, 170.0, 0.0]), atol=1e-7)
    p = unit([0.3, -0.5, 0.7, 0.2])
    assert quat.error_angle(p, p * (1 + 1e-16)) == 0.0


@given(raw_quat)
def test_down_in_body_is_the_world_down_axis_in_body(v):
    q = unit(v)
    np.testing.assert_allclose(quat.down_in_body(q), scipy_rot(q).inv().apply([0, 0, 1.0]), atol=1e-12)


def test_down_in_body_of_a_batch():
    q = batch()
    np.testing.assert_allclose(quat.down_in_body(q), scipy_rot(q).inv().apply([0, 0, 1.0]), atol=1e-12)


@given(vec3, vec3)
def test_cross_is_numpys(a, b):
    np.testing.assert_allclose(quat.cross(a, b), np.cross(a, b), atol=1e-9)


def test_batch_forms_equal_one_at_a_time():
    """multiply, conjugate, R, S, U, T, error and cross on a leading axis, row
    against row, and mixed with a single operand (broadcast)."""
    p, q = batch(5, 1), batch(5, 2)
    one = p[0]
    np.testing.assert_allclose(quat.multiply(p, q), [quat.multiply(a, b) for a, b in zip(p, q)], atol=1e-15)
    np.testing.assert_allclose(quat.multiply(one, q), [quat.multiply(one, b) for b in q], atol=1e-15)
    np.testing.assert_allclose(quat.conjugate(p), p * [1, -1, -1, -1])
    np.testing.assert_allclose(quat.R(p), scipy_rot(p).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(quat.error(p, q), [quat.error(a, b) for a, b in zip(p, q)], atol=1e-15)
    v = p[:, 1:] * 3
    np.testing.assert_allclose(quat.S(v) @ np.array([0.3, -1.0, 2.0]), np.cross(v, [0.3, -1.0, 2.0]), atol=1e-12)
    np.testing.assert_allclose(quat.cross(v, q[:, 1:]), np.cross(v, q[:, 1:]), atol=1e-12)
    U = quat.U(p)
    assert U.shape == (5, 4, 3)
    for k in range(5):
        eta, eps = p[k, 0], p[k, 1:]
        np.testing.assert_allclose(U[k], np.vstack([-eps, eta * np.eye(3) + quat.S(eps)]), atol=1e-15)
    np.testing.assert_allclose(quat.T(p), 0.5 * U)


def test_U_by_hand():
    """Eq. A.2 for q = [0.5, 0.5, -0.5, 0.5]."""
    U = quat.U([0.5, 0.5, -0.5, 0.5])
    np.testing.assert_allclose(U, [[-0.5, 0.5, -0.5], [0.5, -0.5, -0.5], [0.5, 0.5, -0.5], [0.5, 0.5, 0.5]])


def test_components_and_assemble_round_trip():
    a = np.arange(12.0).reshape(4, 3)
    single = quat.components(np.array([1.0, 2.0]))
    assert single == [1.0, 2.0] and all(type(c) is float for c in single)  # Python floats: the fast path
    deep = np.arange(24.0).reshape(2, 3, 4)  # a batch with two leading axes
    parts = quat.components(deep)
    assert len(parts) == 4 and parts[2].shape == (2, 3)
    np.testing.assert_array_equal(parts[2], deep[..., 2])
    np.testing.assert_array_equal(quat.assemble(parts), deep)
    parts = quat.components(a)
    np.testing.assert_array_equal(parts[1], a[:, 1])
    np.testing.assert_array_equal(quat.assemble(parts), a)
    np.testing.assert_array_equal(quat.assemble([1.0, np.array([2.0, 3.0])]), [[1.0, 2.0], [1.0, 3.0]])
    np.testing.assert_array_equal(quat.assemble(list(range(9)), (3, 3)), np.arange(9.0).reshape(3, 3))
    rows = np.arange(8.0).reshape(2, 4)  # two batch rows of four components
    np.testing.assert_array_equal(quat.assemble(list(rows.T), (2, 2)), rows.reshape(2, 2, 2))


def test_sgn_of_arrays_and_floats():
    np.testing.assert_array_equal(quat.sgn(np.array([-2.0, -1e-300, 0.0, -0.0, 1e-300, 3.0])),
                                  [-1, -1, 1, 1, 1, 1])
    assert quat.sgn(-1e-300) == -1.0 and quat.sgn(2.0) == 1.0
    assert quat.sgn(np.float64(-0.5)) == -1.0


def test_normalize_says_why():
    with pytest.raises(ValueError, match=r"^quaternion norm is zero; it describes no attitude$"):
        quat.normalize([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"^quaternion has non-finite components$"):
        quat.normalize([1.0, np.inf, 0.0, 0.0])


def test_normalize_at_the_smallest_norm_and_in_batches():
    tiny = np.array([quat.MIN_NORM, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(quat.normalize(tiny), [1.0, 0, 0, 0])
    with pytest.raises(ValueError, match="zero"):
        quat.normalize(tiny * 0.99)
    q = np.array([[2.0, 0, 0, 0], [0, 0, 3.0, 4.0]])
    np.testing.assert_allclose(quat.normalize(q), [[1.0, 0, 0, 0], [0, 0, 0.6, 0.8]])
    with pytest.raises(ValueError, match="zero"):
        quat.normalize(np.array([[1.0, 0, 0, 0], [0, 0, 0, 0]]))
    with pytest.raises(ValueError, match="non-finite"):
        quat.normalize(np.array([[1.0, 0, 0, 0], [np.inf, 0, 0, 0]]))


@settings(max_examples=30)
@given(st.floats(-np.pi, np.pi, allow_nan=False), st.sampled_from([np.pi / 2, -np.pi / 2]),
       st.floats(-np.pi, np.pi, allow_nan=False))
def test_to_euler_at_gimbal_lock_puts_the_free_angle_in_yaw(roll, pitch, yaw):
    """At pitch +-90 deg only yaw -/+ roll is defined: roll comes back 0 and
    the attitude is the same."""
    q = quat.from_euler(roll, pitch, yaw)
    r, p, y = quat.to_euler(q)
    assert r == 0.0 and p == pytest.approx(pitch, abs=1e-6)
    np.testing.assert_allclose(quat.R(quat.from_euler(r, p, y)), quat.R(q), atol=1e-6)


def test_to_euler_of_a_batch():
    angles = np.array([[0.1, 0.2, 0.3], [-1.0, 0.5, 2.5], [0.4, np.pi / 2, 0.2]])
    q = quat.from_euler(angles[:, 0], angles[:, 1], angles[:, 2])
    out = quat.to_euler(q)
    np.testing.assert_allclose(out[:2], angles[:2], atol=1e-12)
    assert out[2, 0] == 0.0 and out[2, 2] == pytest.approx(0.2 - 0.4, abs=1e-6)
