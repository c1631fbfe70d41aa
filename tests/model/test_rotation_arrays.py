"""twin/model/rotation_arrays.py against scipy's Rotation and Slerp, its reference."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from twin.model import frames as fr
from twin.model import rotation_arrays as ra


def _angles(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n)]
    )


def test_matrices_from_zyx_match_scipy_intrinsic_zyx_and_the_single_helper() -> None:
    """Each row's matrix is scipy's intrinsic 'ZYX' rotation and frames.rot_zyx of that row."""
    a = _angles(500)
    R = ra.matrices_from_zyx(a)
    np.testing.assert_allclose(R, Rotation.from_euler("ZYX", a).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(R[7], fr.rot_zyx(*a[7]), atol=1e-15)


def test_zyx_from_matrices_inverts_and_rebuilds_at_the_gimbal_lock() -> None:
    """The angles come back away from the lock, and at beta = +-pi/2 they still rebuild R."""
    a = _angles(500, seed=1)
    np.testing.assert_allclose(ra.zyx_from_matrices(ra.matrices_from_zyx(a)), a, atol=1e-10)
    lock = np.array([[0.7, np.pi / 2, -0.4], [-2.0, -np.pi / 2, 1.1]])
    R = ra.matrices_from_zyx(lock)
    np.testing.assert_allclose(ra.matrices_from_zyx(ra.zyx_from_matrices(R)), R, atol=1e-9)


def test_quaternions_round_trip_and_agree_with_scipy_up_to_sign() -> None:
    """Quaternions of all four branches (turns near 0 and near pi about each axis) rebuild their
    matrices, and equal scipy's [x, y, z, w] ones up to the sign."""
    R = np.concatenate(
        [
            ra.matrices_from_zyx(_angles(300, seed=2)),
            Rotation.from_rotvec(np.diag([3.1, 3.1, 3.1])).as_matrix(),  # x, y, z branches
            np.eye(3)[None],
        ]
    )
    q = ra.quats_from_matrices(R)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    assert np.all(q[:, 0] >= 0.0)
    np.testing.assert_allclose(ra.matrices_from_quats(q), R, atol=1e-14)
    ref = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
    np.testing.assert_allclose(np.abs(np.sum(q * ref, axis=1)), 1.0, atol=1e-14)


def test_slerp_matches_scipy_between_and_on_the_keys() -> None:
    """At 2000 times between 40 random keys (some a long turn apart) the rotations are scipy's
    Slerp's; on the keys they are the keys."""
    t = np.cumsum(np.random.default_rng(3).uniform(0.01, 0.2, 40))
    R = ra.matrices_from_zyx(_angles(40, seed=4))
    tq = np.linspace(t[0], t[-1], 2000)
    got = ra.slerp_matrices(t, R, tq)
    ref = Slerp(t, Rotation.from_matrix(R))(tq).as_matrix()
    np.testing.assert_allclose(got, ref, atol=1e-12)
    np.testing.assert_allclose(ra.slerp_matrices(t, R, t), R, atol=1e-14)


def test_slerp_of_nearly_equal_keys_has_no_division_by_a_small_sine() -> None:
    """Keys a 1e-14 rad turn apart interpolate to finite rotations between them."""
    R = ra.matrices_from_zyx([[0.3, 0.2, 0.1], [0.3, 0.2, 0.1 + 1e-14]])
    got = ra.slerp_matrices([0.0, 1.0], R, [0.0, 0.5, 1.0])
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, np.repeat(R[:1], 3, axis=0), atol=1e-13)


def test_step_angles_are_scipys_relative_magnitudes() -> None:
    """The turn between consecutive rotations is scipy's (R_i^-1 R_i+1).magnitude()."""
    R = ra.matrices_from_zyx(_angles(400, seed=5))
    rot = Rotation.from_matrix(R)
    ref = (rot[:-1].inv() * rot[1:]).magnitude()
    np.testing.assert_allclose(ra.step_angles(R), ref, atol=1e-12)
