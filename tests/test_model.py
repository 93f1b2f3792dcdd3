"""The Fossen model terms against independent physics, and profile validation."""

import copy

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from uuvctl.base import quaternion as quat
from uuvctl.model.vehicle import ProfileError, Vehicle, load_vehicle, profile_names

VEHICLES = [load_vehicle(n) for n in profile_names()]

vel = st.floats(-3, 3, allow_nan=False)
nu6 = st.tuples(*(vel,) * 6).map(np.array)
ang = st.floats(-np.pi, np.pi, allow_nan=False)


def offset_vehicle():
    """A vehicle with CG and CB off every axis and a full inertia tensor, to
    exercise the general forms."""
    data = load_vehicle("bluerov2_heavy").to_dict()
    data.update(
        center_of_gravity=[0.01, -0.02, 0.03],
        center_of_buoyancy=[-0.005, 0.01, -0.02],
        inertia=[[0.2, 0.01, -0.02], [0.01, 0.25, 0.015], [-0.02, 0.015, 0.3]],
    )
    return Vehicle.from_dict(data, name="offset")


ALL = VEHICLES + [offset_vehicle()]


def test_shipped_profiles_carry_the_published_numbers():
    wu = load_vehicle("bluerov2_heavy")
    assert (wu.m, wu.W, wu.B) == (11.5, 112.8, 114.8)
    np.testing.assert_allclose(wu.r_g, [0, 0, 0.02])  # not Table A.1's misprinted 0.2
    np.testing.assert_allclose(np.diag(wu.M), [11.5 + 5.5, 11.5 + 12.7, 11.5 + 14.57, 0.28, 0.28, 0.28])
    vb = load_vehicle("bluerov2_heavy_vonbenzon")
    assert vb.W == pytest.approx(13.5 * 9.82)
    assert vb.B == pytest.approx(1000 * 9.82 * 0.0134)
    np.testing.assert_allclose(vb.r_b, [0, 0, -0.01])


def test_M_of_the_shipped_profiles_worked_by_hand():
    """Eq. 2.6 with the numbers of the profile files (tables A.1-A.2), added up
    by hand: m - X_udot on the diagonal, I - K_pdot ..., and m z_g coupling
    surge with pitch and sway with roll (z_g = 0.02 m: 11.5 * 0.02 = 0.23)."""
    wu = load_vehicle("bluerov2_heavy")
    expected = np.array(
        [
            [17.0, 0, 0, 0, 0.23, 0],
            [0, 24.2, 0, -0.23, 0, 0],
            [0, 0, 26.07, 0, 0, 0],
            [0, -0.23, 0, 0.28, 0, 0],
            [0.23, 0, 0, 0, 0.28, 0],
            [0, 0, 0, 0, 0, 0.28],
        ]
    )
    np.testing.assert_allclose(wu.M, expected, atol=1e-12)
    vb = load_vehicle("bluerov2_heavy_vonbenzon")  # origin at the CG: no coupling
    np.testing.assert_allclose(vb.M, np.diag([19.86, 20.62, 32.18, 0.449, 0.365, 0.592]), atol=1e-12)
    np.testing.assert_allclose(wu.M_inv @ expected, np.eye(6), atol=1e-12)


def test_M_with_the_cg_off_every_axis_worked_by_hand():
    """M_RB of Fossen (2021) eq. 3.44 written out entry by entry for
    r_g = (0.1, -0.2, 0.05) m, m = 10 kg, a full inertia tensor, plus a full
    added-mass matrix (symmetric, given with the SNAME sign)."""
    I = [[0.5, 0.01, -0.02], [0.01, 0.6, 0.03], [-0.02, 0.03, 0.7]]
    A = np.diag([-2.0, -3.0, -4.0, -0.1, -0.2, -0.3])
    A[0, 4] = A[4, 0] = -0.05
    v = Vehicle.from_dict(dict(BASE, mass=10.0, center_of_gravity=[0.1, -0.2, 0.05], inertia=I,
                               added_mass=A.tolist()))
    mxg, myg, mzg = 1.0, -2.0, 0.5
    expected = np.array(
        [
            [10 + 2.0, 0, 0, 0, mzg + 0.05, -myg],
            [0, 10 + 3.0, 0, -mzg, 0, mxg],
            [0, 0, 10 + 4.0, myg, -mxg, 0],
            [0, -mzg, myg, 0.5 + 0.1, 0.01, -0.02],
            [mzg + 0.05, 0, -mxg, 0.01, 0.6 + 0.2, 0.03],
            [-myg, mxg, 0, -0.02, 0.03, 0.7 + 0.3],
        ]
    )
    np.testing.assert_allclose(v.M, expected, atol=1e-12)
    np.testing.assert_allclose(v.M_RB, expected + A, atol=1e-12)


@given(nu=nu6)
def test_rigid_body_kinetic_energy_is_that_of_the_cg(nu):
    """nu^T M_RB nu / 2 = m |v + w x r_g|^2 / 2 + w^T I_cg w / 2, with the CG
    velocity and the inertia about the CG (parallel axes): the kinetic energy
    of a rigid body, independent of eq. 2.6."""
    v = offset_vehicle()
    lin, w = nu[:3], nu[3:]
    rg, m = v.r_g, v.m
    I_cg = v.I_b - m * (rg @ rg * np.eye(3) - np.outer(rg, rg))
    v_cg = lin + np.cross(w, rg)
    expected = 0.5 * m * v_cg @ v_cg + 0.5 * w @ I_cg @ w
    assert 0.5 * nu @ v.M_RB @ nu == pytest.approx(expected, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("v", ALL, ids=lambda v: v.name)
@given(roll=ang, pitch=st.floats(-1.5, 1.5), yaw=ang)
def test_g_equals_fossens_euler_angle_form(v, roll, pitch, yaw):
    """Fossen (2021) eq. 4.6, written in Euler angles, is independent of R(q)."""
    W, B = v.W, v.B
    xg, yg, zg = v.r_g
    xb, yb, zb = v.r_b
    sphi, cphi, sth, cth = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    expected = np.array(
        [
            (W - B) * sth,
            -(W - B) * cth * sphi,
            -(W - B) * cth * cphi,
            -(yg * W - yb * B) * cth * cphi + (zg * W - zb * B) * cth * sphi,
            (zg * W - zb * B) * sth + (xg * W - xb * B) * cth * cphi,
            -(xg * W - xb * B) * cth * sphi - (yg * W - yb * B) * sth,
        ]
    )
    np.testing.assert_allclose(v.g(quat.from_euler(roll, pitch, yaw)), expected, atol=1e-10)


@pytest.mark.parametrize("v", ALL, ids=lambda v: v.name)
@given(nu=nu6)
def test_coriolis_does_no_work_and_C_is_skew(v, nu):
    C = v.C(nu)
    assert nu @ C @ nu == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(C, -C.T, atol=1e-12)
    np.testing.assert_allclose(C @ nu, v.coriolis(nu), atol=1e-10)


@given(nu=nu6)
def test_rigid_body_coriolis_matches_newton_euler(nu):
    """With no added mass, C(nu) nu must equal the Newton-Euler terms about a
    body origin offset from the CG: m(w x v + w x (w x r_g)) and
    w x (I_b w) + m r_g x (w x v)."""
    data = offset_vehicle().to_dict()
    data["added_mass"] = [0.0] * 6
    v = Vehicle.from_dict(data)
    lin, w = nu[:3], nu[3:]
    m, rg, I = v.m, v.r_g, v.I_b
    force = m * (np.cross(w, lin) + np.cross(w, np.cross(w, rg)))
    moment = np.cross(w, I @ w) + m * np.cross(rg, np.cross(w, lin))
    np.testing.assert_allclose(v.coriolis(nu), np.concatenate([force, moment]), atol=1e-10)


def fossen_diagonal_C(v, nu):
    """Fossen's C_RB + C_A written out for r_g = 0, diagonal inertia and
    diagonal added mass (Fossen 2021, eq. 3.63 and 6.43)."""
    u, vv, w, p, q, r = nu
    m = v.m
    Ix, Iy, Iz = v.I_b.diagonal()
    Xu, Yv, Zw, Kp, Mq, Nr = -v.M_A.diagonal()
    C_RB = np.array(
        [
            [0, 0, 0, 0, m * w, -m * vv],
            [0, 0, 0, -m * w, 0, m * u],
            [0, 0, 0, m * vv, -m * u, 0],
            [0, m * w, -m * vv, 0, Iz * r, -Iy * q],
            [-m * w, 0, m * u, -Iz * r, 0, Ix * p],
            [m * vv, -m * u, 0, Iy * q, -Ix * p, 0],
        ]
    )
    C_A = np.array(
        [
            [0, 0, 0, 0, -Zw * w, Yv * vv],
            [0, 0, 0, Zw * w, 0, -Xu * u],
            [0, 0, 0, -Yv * vv, Xu * u, 0],
            [0, -Zw * w, Yv * vv, 0, -Nr * r, Mq * q],
            [Zw * w, 0, -Xu * u, Nr * r, 0, -Kp * p],
            [-Yv * vv, Xu * u, 0, -Mq * q, Kp * p, 0],
        ]
    )
    return C_RB + C_A


def thesis_eq_2_7(v, nu):
    """Eq. 2.7 exactly as printed in the thesis."""
    u, vv, w, p, q, r = nu
    m = v.m
    Ix, Iy, Iz = v.I_b.diagonal()
    Xu, Yv, Zw, Kp, Mq, Nr = -v.M_A.diagonal()
    return np.array(
        [
            [0, 0, 0, 0, m * w + Zw * w, 0],
            [0, 0, 0, -m * w - Zw * w, 0, -Xu * u],
            [0, 0, 0, m * vv - Yv * vv, -m * u + Xu * u, 0],
            [0, m * w - Zw * w, -m * vv + Yv * vv, 0, Iz * r - Nr * r, -Iy * q + Mq * q],
            [-m * w + Zw * w, 0, -m * u + Xu * u, -Iz * r + Nr * r, 0, Ix * p - Kp * p],
            [m * vv - Yv * vv, -m * u + Xu * u, 0, Iy * q - Mq * q, -Ix * p + Kp * p, 0],
        ]
    )


@given(nu=nu6)
def test_C_reduces_to_fossens_diagonal_form(nu):
    data = load_vehicle("bluerov2_heavy").to_dict()
    data["center_of_gravity"] = [0.0, 0.0, 0.0]
    v = Vehicle.from_dict(data)
    np.testing.assert_allclose(v.C(nu), fossen_diagonal_C(v, nu), atol=1e-12)


# Where eq. 2.7 as printed differs from Fossen's form (row, column): the Z_wdot
# terms of rows 1-2 (X: M, Y: K) have the wrong sign, row 1's yaw entry
# -(m - Y_vdot) v is missing, row 2's yaw entry lacks m u, and row 5's heave
# entry (M: Z) has the sign of both terms flipped. Each makes nu^T C nu != 0:
# the printed matrix would create energy.
EQ_2_7_MISPRINTS = {(0, 4), (0, 5), (1, 3), (1, 5), (4, 2)}


@given(nu=st.tuples(*(st.floats(0.05, 3.0),) * 6).map(np.array).flatmap(
    lambda mag: st.tuples(*(st.sampled_from([-1.0, 1.0]),) * 6).map(lambda sign: mag * np.array(sign))))
def test_C_is_eq_2_7_as_printed_except_at_its_misprints(nu):
    """Physics wins over the print: C(nu) equals the thesis' eq. 2.7 entry for
    entry, except exactly at the misprinted entries, where it follows Fossen."""
    data = load_vehicle("bluerov2_heavy").to_dict()
    data["center_of_gravity"] = [0.0, 0.0, 0.0]
    v = Vehicle.from_dict(data)
    C = v.C(nu)
    differ = {tuple(ij) for ij in np.argwhere(np.abs(C - thesis_eq_2_7(v, nu)) > 1e-9)}
    assert differ == EQ_2_7_MISPRINTS
    fossen = fossen_diagonal_C(v, nu)
    for i, j in EQ_2_7_MISPRINTS:
        assert C[i, j] == pytest.approx(fossen[i, j], abs=1e-12)


@pytest.mark.parametrize("v", ALL, ids=lambda v: v.name)
@given(nu=nu6)
def test_damping_dissipates(v, nu):
    D = v.D(nu)
    assert nu @ D @ nu >= 0
    np.testing.assert_allclose(np.diag(D), -(v.D_lin + v.D_quad * np.abs(nu)))


# --- profile validation -------------------------------------------------------

BASE = yaml.safe_load(
    """
mass: 10.0
weight: 98.0
buoyancy: 100.0
center_of_gravity: [0, 0, 0.02]
center_of_buoyancy: [0, 0, 0]
inertia: [0.2, 0.2, 0.2]
added_mass: [-5, -5, -5, -0.1, -0.1, -0.1]
linear_damping: [-4, -4, -4, -0.1, -0.1, -0.1]
quadratic_damping: [-10, -10, -10, -1, -1, -1]
"""
)


def bad(**changes):
    data = copy.deepcopy(BASE)
    for key, value in changes.items():
        if value is None:
            del data[key]
        else:
            data[key] = value
    return data


@pytest.mark.parametrize(
    "data, field",
    [
        (bad(mass=None), "mass"),
        (bad(linear_damping=None), "linear_damping"),
        (bad(center_of_gravity=[0, 0]), "center_of_gravity"),
        (bad(added_mass=[-5, -5, -5]), "added_mass"),
        (bad(inertia=[[1, 0], [0, 1]]), "inertia"),
        (bad(mass=0.0), "mass"),
        (bad(mass=-3.0), "mass"),
        (bad(mass="heavy"), "mass"),
        (bad(mass=float("nan")), "mass"),
        (bad(added_mass=[20, -5, -5, -0.1, -0.1, -0.1]), "added_mass"),  # m - X_udot < 0
        (bad(inertia=[0.2, -0.2, 0.2]), "inertia"),
        (bad(linear_damping=[4, -4, -4, -0.1, -0.1, -0.1]), "linear_damping"),
        (bad(center_of_gravity=[0, "x", 0]), "center_of_gravity"),
        (bad(weight=None), "weight"),
        (dict(BASE, quadratic_dampng=[0] * 6), "quadratic_dampng"),
        (dict(BASE, hull=[0.3, 0.3, 0.1]), "hull"),
        (dict(BASE, hull={"shape": "sphere", "size": [0.3, 0.3, 0.1]}), "hull"),
        (dict(BASE, hull={"shape": "box", "size": [0.3, 0.3]}), "hull.size"),
        (dict(BASE, hull={"shape": "box", "size": [0.3, 0.0, 0.1]}), "hull.size"),
        (dict(BASE, hull={"shape": "box", "size": [0.3, 0.3, 0.1], "colour": "blue"}), "hull"),
    ],
)
def test_bad_profiles_are_refused_naming_the_field(data, field):
    with pytest.raises(ProfileError) as info:
        Vehicle.from_dict(data)
    assert info.value.field == field
    assert field in str(info.value)


def test_non_positive_definite_M_from_large_cg_offset():
    # A CG far from the origin with small inertia makes M_RB indefinite.
    with pytest.raises(ProfileError, match="positive definite"):
        Vehicle.from_dict(bad(center_of_gravity=[0, 0, 2.0]))


def test_user_profile_from_a_file(tmp_path):
    path = tmp_path / "my_rov.yaml"
    path.write_text(yaml.safe_dump(BASE))
    v = load_vehicle(str(path))
    assert v.name == "my_rov" and v.m == 10.0


def test_missing_file_and_unknown_name_and_broken_yaml(tmp_path):
    with pytest.raises(ProfileError, match="not found"):
        load_vehicle(str(tmp_path / "absent.yaml"))
    with pytest.raises(ProfileError, match="unknown vehicle"):
        load_vehicle("no_such_vehicle")
    broken = tmp_path / "broken.yaml"
    broken.write_text("mass: [1, 2\n")
    with pytest.raises(ProfileError, match="YAML"):
        load_vehicle(str(broken))
    listy = tmp_path / "listy.yaml"
    listy.write_text("- 1\n- 2\n")
    with pytest.raises(ProfileError, match="mapping"):
        load_vehicle(str(listy))


def test_overrides_apply_and_validate():
    v = load_vehicle("bluerov2_heavy")
    w = v.with_overrides(weight=120.0, center_of_gravity=[0, 0, 0.05])
    assert w.W == 120.0 and w.r_g[2] == 0.05 and w.B == v.B
    with pytest.raises(ProfileError) as info:
        v.with_overrides(center_of_gravity=[0.0, 0.0])
    assert info.value.field == "center_of_gravity"
