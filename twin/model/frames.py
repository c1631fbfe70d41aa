"""SE(3) helpers: composition, inverse, ZYX Euler angles, pose vectors, quaternion order.

Conventions (design.md §2), stated once for the whole project:

* ``T_a_b`` is the pose of frame b expressed in frame a, a (4, 4) homogeneous matrix that maps
  points from b into a, so ``T_a_c = T_a_b @ T_b_c``.
* A pose vector is ``[x, y, z, gamma, beta, alpha]`` in [m, m, m, rad, rad, rad] with
  ``R = Rz(gamma) @ Ry(beta) @ Rx(alpha)`` (the paper's Eq. 30 text; scipy's intrinsic "ZYX").
* Quaternions: pybullet (and scipy) order is xyzw, viser order is wxyz. Only the two helpers
  ``quat_xyzw_from_R`` / ``quat_wxyz_from_R`` (and their inverses) know about the order.

Everything here is closed-form numpy with ``math`` on scalars: these run in the per-sample path,
where scipy's Rotation costs 20-80 us per call. The tests use scipy as the reference.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.model.lapack import inv, svd

__all__ = [
    "rot_x",
    "rot_y",
    "rot_z",
    "rot_zyx",
    "rot_zyx_many",
    "zyx_from_rot",
    "se3",
    "se3_inv",
    "T_from_pose",
    "pose_from_T",
    "transform_points",
    "wrap_angle",
    "quat_xyzw_from_R",
    "quat_xyzw_from_rows",
    "quat_wxyz_from_R",
    "R_from_quat_xyzw",
    "R_from_quat_wxyz",
    "rotvec_to_R",
    "R_to_rotvec",
    "skew",
    "T_ra",
    "damped_inverse",
]

Mat = NDArray[np.float64]
_I4 = np.eye(4)
_I4.flags.writeable = False
"""The 4 x 4 identity, made once (np.eye costs more than the arithmetic of the small helpers);
``_I4.copy()`` starts a transform."""


def rot_x(a: float) -> Mat:
    """Rotation about x by a [rad]: (3, 3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> Mat:
    """Rotation about y by a [rad]: (3, 3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> Mat:
    """Rotation about z by a [rad]: (3, 3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_zyx(gamma: float, beta: float, alpha: float) -> Mat:
    """R = Rz(gamma) Ry(beta) Rx(alpha), angles [rad]: (3, 3). Closed form of the product."""
    return np.array(_rot_zyx_rows(gamma, beta, alpha))


def rot_zyx_many(angles: ArrayLike) -> Mat:
    """``rot_zyx`` of each row [gamma, beta, alpha] of angles (N, 3) [rad]: (N, 3, 3), the very
    numbers of one call per row, in one array."""
    rows = np.asarray(angles, dtype=float).reshape(-1, 3).tolist()
    return np.array([_rot_zyx_rows(g, b, a) for g, b, a in rows]).reshape(-1, 3, 3)


def _rot_zyx_rows(gamma: float, beta: float, alpha: float) -> list[list[float]]:
    """``rot_zyx``'s rows as Python floats."""
    cg, sg = math.cos(gamma), math.sin(gamma)
    cb, sb = math.cos(beta), math.sin(beta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return [
        [cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa],
        [sg * cb, sg * sb * sa + cg * ca, sg * sb * ca - cg * sa],
        [-sb, cb * sa, cb * ca],
    ]


def zyx_from_rot(R: ArrayLike) -> tuple[float, float, float]:
    """(gamma, beta, alpha) [rad] with R = Rz(gamma) Ry(beta) Rx(alpha); beta in [-pi/2, pi/2].

    At the gimbal lock (|beta| = pi/2) alpha is set to 0 and gamma carries the whole rotation
    about the vertical, so the returned angles still rebuild R.
    """
    return _zyx_from_rows(np.asarray(R, dtype=float).tolist())


def _zyx_from_rows(m: list[list[float]]) -> tuple[float, float, float]:
    """``zyx_from_rot`` of a rotation's rows as Python floats (the first three entries of each)."""
    s_beta = -m[2][0]
    s_beta = 1.0 if s_beta > 1.0 else (-1.0 if s_beta < -1.0 else s_beta)
    beta = math.asin(s_beta)
    if abs(s_beta) < 1.0 - 1e-12:
        gamma = math.atan2(m[1][0], m[0][0])
        alpha = math.atan2(m[2][1], m[2][2])
    else:
        alpha = 0.0
        gamma = math.atan2(-m[0][1], m[1][1])
    return gamma, beta, alpha


def se3(R: ArrayLike, p: ArrayLike) -> Mat:
    """Homogeneous (4, 4) from rotation R (3, 3) and translation p (3,) [m]."""
    T = _I4.copy()
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def se3_inv(T: ArrayLike) -> Mat:
    """Inverse of a rigid transform (4, 4): inv(T_a_b) = T_b_a = [[R^T, -R^T p], [0, 1]], not a
    general inverse; in Python floats (a sample inverts some ten poses, and numpy's per-call cost
    was most of the work; the same numbers as the array form)."""
    (a, b, c, x), (d, e, f, y), (g, h, i, z) = np.asarray(T, dtype=float).tolist()[:3]
    return np.array(
        [
            [a, d, g, -(a * x + d * y + g * z)],
            [b, e, h, -(b * x + e * y + h * z)],
            [c, f, i, -(c * x + f * y + i * z)],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def T_from_pose(pose: ArrayLike) -> Mat:
    """(4, 4) from a pose vector [x, y, z, gamma, beta, alpha] in [m, rad]: ``rot_zyx``'s closed
    form with the position, built in one go (several times a sample)."""
    x, y, z, g, b, a = np.asarray(pose, dtype=float).reshape(6).tolist()
    r0, r1, r2 = _rot_zyx_rows(g, b, a)
    return np.array([[*r0, x], [*r1, y], [*r2, z], [0.0, 0.0, 0.0, 1.0]])


def pose_from_T(T: ArrayLike) -> Mat:
    """Pose vector [x, y, z, gamma, beta, alpha] in [m, rad] of a (4, 4) transform: (6,)."""
    m = np.asarray(T, dtype=float).tolist()
    g, b, a = _zyx_from_rows(m)
    return np.array([m[0][3], m[1][3], m[2][3], g, b, a])


def transform_points(T_a_b: ArrayLike, points_b: ArrayLike) -> Mat:
    """Points (N, 3) given in frame b, expressed in frame a: (N, 3)."""
    m = np.asarray(T_a_b, dtype=float)
    pts = np.asarray(points_b, dtype=float).reshape(-1, 3)
    return pts @ m[:3, :3].T + m[:3, 3]


def wrap_angle(a: ArrayLike) -> NDArray[np.float64]:
    """Angle(s) [rad] wrapped to [-pi, pi)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def skew(w: ArrayLike) -> Mat:
    """Cross-product matrix [w]x (3, 3) of a 3-vector."""
    x, y, z = (float(c) for c in np.asarray(w, dtype=float).reshape(3))
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotvec_to_R(w: ArrayLike) -> Mat:
    """Rodrigues: rotation (3, 3) of the rotation vector w [rad] (axis times angle).

    I + a K + b K^2 with K = [w]x and K^2 = w w^T - |w|^2 I, entry by entry in scalar arithmetic
    (the matrix expression costs ten numpy calls; the control path turns a rotation vector into
    a matrix some ten times per sample)."""
    x, y, z = np.asarray(w, dtype=float).reshape(3).tolist()
    th = math.sqrt(x * x + y * y + z * z)
    if th < 1e-9:
        # Second-order series keeps the result orthonormal to rounding for tiny angles.
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th**2
    xy, xz, yz = b * (x * y), b * (x * z), b * (y * z)
    return np.array(
        [
            [1.0 - b * (y * y + z * z), xy - a * z, xz + a * y],
            [xy + a * z, 1.0 - b * (x * x + z * z), yz - a * x],
            [xz - a * y, yz + a * x, 1.0 - b * (x * x + y * y)],
        ]
    )


def R_to_rotvec(R: ArrayLike) -> Mat:
    """Rotation vector [rad] (3,) of a rotation matrix; the inverse of ``rotvec_to_R``."""
    m = np.asarray(R, dtype=float)
    c = (np.trace(m) - 1.0) * 0.5
    c = 1.0 if c > 1.0 else (-1.0 if c < -1.0 else c)
    th = math.acos(c)
    v = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    if th < 1e-6:
        return 0.5 * v
    if th > math.pi - 1e-6:
        # Near pi the antisymmetric part vanishes: take the axis from the symmetric part.
        B = 0.5 * (m + np.eye(3))
        axis = B[int(np.argmax(np.diag(B)))]
        axis = axis / np.linalg.norm(axis)
        return th * axis
    return (th / (2.0 * math.sin(th))) * v


def quat_xyzw_from_R(R: ArrayLike) -> Mat:
    """Unit quaternion in pybullet/scipy order [x, y, z, w] of a rotation (3, 3); w >= 0."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        w = 0.25 * s
        x = (m[2, 1] - m[1, 2]) / s
        y = (m[0, 2] - m[2, 0]) / s
        z = (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        w = (m[2, 1] - m[1, 2]) / s
        x = 0.25 * s
        y = (m[0, 1] + m[1, 0]) / s
        z = (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        w = (m[0, 2] - m[2, 0]) / s
        x = (m[0, 1] + m[1, 0]) / s
        y = 0.25 * s
        z = (m[1, 2] + m[2, 1]) / s
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        w = (m[1, 0] - m[0, 1]) / s
        x = (m[0, 2] + m[2, 0]) / s
        y = (m[1, 2] + m[2, 1]) / s
        z = 0.25 * s
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def quat_xyzw_from_rows(m: list[list[float]]) -> list[float]:
    """``quat_xyzw_from_R`` of a rotation given as rows of Python floats (a 3 x 3 or 4 x 4 nested
    list; the top-left 3 x 3 is used), in scalar arithmetic: the plant places eight bodies per
    sample, and on numbers this few numpy's per-call cost is most of the work."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m[0][:3], m[1][:3], m[2][:3]
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        x, y, z, w = (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s
    elif m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2.0
        x, y, z, w = 0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s
    elif m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2.0
        x, y, z, w = (m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2.0
        x, y, z, w = (m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0.0:
        n = -n
    return [x / n, y / n, z / n, w / n]


def quat_wxyz_from_R(R: ArrayLike) -> Mat:
    """Unit quaternion in viser order [w, x, y, z] of a rotation (3, 3)."""
    x, y, z, w = quat_xyzw_from_R(R)
    return np.array([w, x, y, z])


def R_from_quat_xyzw(q: ArrayLike) -> Mat:
    """Rotation (3, 3) of a quaternion in pybullet/scipy order [x, y, z, w] (normalised here)."""
    x, y, z, w = (float(c) for c in np.asarray(q, dtype=float).reshape(4))
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def R_from_quat_wxyz(q: ArrayLike) -> Mat:
    """Rotation (3, 3) of a quaternion in viser order [w, x, y, z]."""
    w, x, y, z = (float(c) for c in np.asarray(q, dtype=float).reshape(4))
    return R_from_quat_xyzw([x, y, z, w])


def T_ra(gamma: float, beta: float) -> Mat:
    """Eq. 33: angular velocity w = T_ra [gammadot, betadot, alphadot] for R = Rz Ry Rx: (3, 3).

    Columns: the z axis, Rz(gamma)'s y axis, Rz(gamma) Ry(beta)'s x axis. Singular at beta = +-pi/2.
    """
    cg, sg = math.cos(gamma), math.sin(gamma)
    cb, sb = math.cos(beta), math.sin(beta)
    return np.array([[0.0, -sg, cg * cb], [0.0, cg, sg * cb], [1.0, 0.0, -sb]])


def damped_inverse(J: ArrayLike, max_cond: float = 1e4) -> tuple[Mat, bool]:
    """Inverse of a square J, damped when its condition number exceeds max_cond.

    Damped least squares through the SVD: 1/s_i becomes s_i / (s_i^2 + mu^2) with
    mu = s_max / max_cond, so no singular value is inverted to more than max_cond / (2 s_max) and
    the result never holds NaN. Where a cheap upper bound of the condition number is already
    within max_cond the plain LU inverse serves (the same decision, the same inverse to rounding).
    Returns (inverse, damped?).
    """
    m = np.asarray(J, dtype=float)
    # Most samples are far from singular: ||J||_F ||inv(J)||_F bounds the condition number from
    # above (by at most n times), so a bound within max_cond means no damping, and the LU inverse
    # is the SVD's to rounding, at a third of the cost. Otherwise the SVD decides.
    try:
        J_inv = inv(m)
    except np.linalg.LinAlgError:
        J_inv = None
    if J_inv is not None and math.sqrt(float(np.vdot(m, m) * np.vdot(J_inv, J_inv))) <= max_cond:
        return J_inv, False
    U, s, Vt = svd(m)
    if s[-1] > 0 and s[0] / s[-1] <= max_cond:
        return (Vt.T / s) @ U.T, False
    mu = s[0] / max_cond if s[0] > 0 else 1e-12
    return (Vt.T * (s / (s * s + mu * mu))) @ U.T, True
