"""twin/frames.py against scipy's Rotation and against its own inverses."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from twin.model import frames as fr

angles = st.floats(-np.pi, np.pi, allow_nan=False)


@given(angles, st.floats(-1.55, 1.55), angles)
def test_rot_zyx_matches_scipy_intrinsic_zyx(g: float, b: float, a: float) -> None:
    """R = Rz(gamma) Ry(beta) Rx(alpha) equals scipy's intrinsic 'ZYX' and the explicit product."""
    R = fr.rot_zyx(g, b, a)
    ref = Rotation.from_euler("ZYX", [g, b, a]).as_matrix()
    np.testing.assert_allclose(R, ref, atol=1e-12)
    np.testing.assert_allclose(R, fr.rot_z(g) @ fr.rot_y(b) @ fr.rot_x(a), atol=1e-12)


@given(angles, st.floats(-1.5, 1.5), angles)
def test_zyx_round_trip(g: float, b: float, a: float) -> None:
    """zyx_from_rot inverts rot_zyx away from the gimbal lock."""
    np.testing.assert_allclose(fr.zyx_from_rot(fr.rot_zyx(g, b, a)), [g, b, a], atol=1e-9)


def test_zyx_at_gimbal_lock_rebuilds_the_rotation() -> None:
    """At beta = +-pi/2 the returned angles still rebuild the same rotation."""
    for b in (np.pi / 2, -np.pi / 2):
        R = fr.rot_zyx(0.7, b, -0.4)
        g2, b2, a2 = fr.zyx_from_rot(R)
        np.testing.assert_allclose(fr.rot_zyx(g2, b2, a2), R, atol=1e-9)


@settings(max_examples=50)
@given(st.integers(0, 2**31 - 1))
def test_quaternions_both_orders_match_scipy(seed: int) -> None:
    """xyzw (pybullet) and wxyz (viser) quaternions agree with scipy and round-trip."""
    R = Rotation.random(random_state=seed).as_matrix()
    q = fr.quat_xyzw_from_R(R)
    ref = Rotation.from_matrix(R).as_quat()
    assert np.allclose(q, ref, atol=1e-9) or np.allclose(q, -ref, atol=1e-9)
    w = fr.quat_wxyz_from_R(R)
    np.testing.assert_allclose(w, [q[3], q[0], q[1], q[2]])
    np.testing.assert_allclose(fr.R_from_quat_xyzw(q), R, atol=1e-9)
    np.testing.assert_allclose(fr.R_from_quat_wxyz(w), R, atol=1e-9)
    # The scalar version the plant uses takes rows of floats and gives the same quaternion.
    np.testing.assert_allclose(fr.quat_xyzw_from_rows(R.tolist()), q, atol=1e-15)


@settings(max_examples=50)
@given(st.integers(0, 2**31 - 1))
def test_se3_inverse_and_composition(seed: int) -> None:
    """inv(T_a_b) T_a_b = I, and T_a_c = T_a_b T_b_c maps points like two transforms in a row."""
    rng = np.random.default_rng(seed)
    T_a_b = fr.se3(Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3))
    T_b_c = fr.se3(Rotation.random(random_state=seed + 1).as_matrix(), rng.normal(size=3))
    np.testing.assert_allclose(fr.se3_inv(T_a_b) @ T_a_b, np.eye(4), atol=1e-12)
    pts_c = rng.normal(size=(5, 3))
    np.testing.assert_allclose(
        fr.transform_points(T_a_b @ T_b_c, pts_c),
        fr.transform_points(T_a_b, fr.transform_points(T_b_c, pts_c)),
        atol=1e-12,
    )


def test_scalar_transforms_are_the_array_forms() -> None:
    """T_from_pose and se3_inv, written in Python floats, give exactly the numbers of their array
    forms (se3 of rot_zyx; R^T and -R^T p) over 2,000 random poses, and rot_zyx_many those of
    rot_zyx row by row."""
    rng = np.random.default_rng(3)
    for _ in range(2000):
        pose = rng.normal(0.0, 2.0, 6)
        T = fr.se3(fr.rot_zyx(*pose[3:]), pose[:3])
        assert np.array_equal(fr.T_from_pose(pose), T)
        R_t = T[:3, :3].T
        assert np.array_equal(fr.se3_inv(T), fr.se3(R_t, -R_t @ T[:3, 3]))
    angles = rng.normal(0.0, 2.0, (50, 3))
    assert np.array_equal(fr.rot_zyx_many(angles), np.array([fr.rot_zyx(*a) for a in angles]))


@given(st.lists(st.floats(-2, 2), min_size=3, max_size=3), st.floats(-1.5, 1.5))
def test_pose_vector_round_trip(xyz: list[float], b: float) -> None:
    """pose_from_T inverts T_from_pose."""
    pose = np.array([*xyz, 0.3, b, -1.1])
    np.testing.assert_allclose(fr.pose_from_T(fr.T_from_pose(pose)), pose, atol=1e-9)


@pytest.mark.parametrize("angle", [0.0, 1e-8, 0.5, 3.0, np.pi - 1e-7])
def test_rotvec_round_trip_matches_scipy(angle: float) -> None:
    """Rodrigues and its inverse agree with scipy from tiny angles to almost pi."""
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    R = fr.rotvec_to_R(axis * angle)
    np.testing.assert_allclose(R, Rotation.from_rotvec(axis * angle).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(fr.R_to_rotvec(R), axis * angle, atol=1e-6)


def test_wrap_angle_range() -> None:
    """wrap_angle maps to [-pi, pi) and keeps the angle modulo 2 pi."""
    a = np.linspace(-20, 20, 1001)
    w = fr.wrap_angle(a)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)


def test_the_damped_inverse_damps_exactly_beyond_its_condition_limit() -> None:
    """Over matrices of condition 1 to 1e8 the damped inverse is damped exactly where the
    condition number exceeds the limit; undamped it is the inverse (to 1e-12 relative, whichever
    of its two ways computed it), damped it stays finite and bounded."""
    rng = np.random.default_rng(4)
    for _ in range(300):
        cond = 10.0 ** rng.uniform(0.0, 8.0)
        U = np.linalg.qr(rng.normal(size=(6, 6)))[0]
        V = np.linalg.qr(rng.normal(size=(6, 6)))[0]
        s = np.geomspace(1.0, 1.0 / cond, 6) * 10.0 ** rng.uniform(-2, 2)
        J = (U * s) @ V.T
        J_inv, damped = fr.damped_inverse(J, 1e4)
        true_cond = np.linalg.cond(J)
        if abs(true_cond / 1e4 - 1.0) < 1e-6:
            continue  # too close to the limit to tell by rounding
        assert damped == (true_cond > 1e4)
        if damped:
            assert np.all(np.isfinite(J_inv)) and np.abs(J_inv).max() <= 1e4 / (2 * s[0]) * 1.0001
        else:
            np.testing.assert_allclose(J_inv @ J, np.eye(6), atol=1e-12 * true_cond)
            ref = np.linalg.inv(J)
            assert np.abs(J_inv - ref).max() <= 1e-12 * true_cond * np.abs(ref).max()
    J_sing = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 0.0])  # exactly singular: the SVD damps it
    J_inv, damped = fr.damped_inverse(J_sing)
    assert damped and np.all(np.isfinite(J_inv))
