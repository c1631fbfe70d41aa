"""Rotations of many samples at once: ZYX angles <-> matrices, quaternions, slerp, step angles.

The planner handles whole courses (thousands of orientations) as arrays. These are the array
forms of ``twin.model.frames``' single-rotation helpers, with the same conventions (design.md §2):
``R = Rz(gamma) @ Ry(beta) @ Rx(alpha)`` from angle rows ``[gamma, beta, alpha]`` [rad], and
quaternions here in the order [w, x, y, z] (internal to this module; nothing leaves it as a
quaternion). They replace scipy's ``Rotation`` and ``Slerp`` on the run's path because importing
``scipy.spatial`` costs about a third of a second of a headless run's start-up; the tests use
scipy as the reference.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "matrices_from_zyx",
    "zyx_from_matrices",
    "quats_from_matrices",
    "matrices_from_quats",
    "slerp_matrices",
    "step_angles",
]

Arr = NDArray[np.float64]


def matrices_from_zyx(angles: ArrayLike) -> Arr:
    """(N, 3, 3) rotations of angle rows (N, 3) [gamma, beta, alpha] [rad]: ``rot_zyx`` per row."""
    a = np.asarray(angles, dtype=float).reshape(-1, 3)
    cg, sg = np.cos(a[:, 0]), np.sin(a[:, 0])
    cb, sb = np.cos(a[:, 1]), np.sin(a[:, 1])
    ca, sa = np.cos(a[:, 2]), np.sin(a[:, 2])
    R = np.empty((len(a), 3, 3))
    R[:, 0, 0] = cg * cb
    R[:, 0, 1] = cg * sb * sa - sg * ca
    R[:, 0, 2] = cg * sb * ca + sg * sa
    R[:, 1, 0] = sg * cb
    R[:, 1, 1] = sg * sb * sa + cg * ca
    R[:, 1, 2] = sg * sb * ca - cg * sa
    R[:, 2, 0] = -sb
    R[:, 2, 1] = cb * sa
    R[:, 2, 2] = cb * ca
    return R


def zyx_from_matrices(R: ArrayLike) -> Arr:
    """(N, 3) angles [gamma, beta, alpha] [rad] of rotations (N, 3, 3); beta in [-pi/2, pi/2],
    gamma and alpha in (-pi, pi]. At the gimbal lock alpha is 0 and gamma carries the turn about
    the vertical (as ``frames.zyx_from_rot``), so the angles still rebuild R."""
    m = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    s_beta = np.clip(-m[:, 2, 0], -1.0, 1.0)
    lock = np.abs(s_beta) >= 1.0 - 1e-12
    out = np.empty((len(m), 3))
    out[:, 1] = np.arcsin(s_beta)
    out[:, 0] = np.where(
        lock, np.arctan2(-m[:, 0, 1], m[:, 1, 1]), np.arctan2(m[:, 1, 0], m[:, 0, 0])
    )
    out[:, 2] = np.where(lock, 0.0, np.arctan2(m[:, 2, 1], m[:, 2, 2]))
    return out


def quats_from_matrices(R: ArrayLike) -> Arr:
    """(N, 4) unit quaternions [w, x, y, z] of rotations (N, 3, 3), w >= 0.

    Of the four algebraically equal formulas, each row takes the one whose divisor is largest
    (the largest of w, x, y, z), so no row divides by a small number.
    """
    m = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    # 4 w^2, 4 x^2, 4 y^2, 4 z^2 from the diagonal.
    sq = np.stack(
        [
            1.0 + m00 + m11 + m22,
            1.0 + m00 - m11 - m22,
            1.0 - m00 + m11 - m22,
            1.0 - m00 - m11 + m22,
        ],
        axis=1,
    )
    k = np.argmax(sq, axis=1)
    s = 2.0 * np.sqrt(np.maximum(sq[np.arange(len(m)), k], 0.0))  # 4 * (the largest component)
    d21, d02, d10 = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    a01, a02, a12 = m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    q = np.empty((len(m), 4))
    choices = (
        (0.25 * s, d21 / s, d02 / s, d10 / s),
        (d21 / s, 0.25 * s, a01 / s, a02 / s),
        (d02 / s, a01 / s, 0.25 * s, a12 / s),
        (d10 / s, a02 / s, a12 / s, 0.25 * s),
    )
    for i, comps in enumerate(choices):
        rows = k == i
        for c in range(4):
            q[rows, c] = comps[c][rows]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0.0] *= -1.0
    return q


def matrices_from_quats(q: ArrayLike) -> Arr:
    """(N, 3, 3) rotations of quaternions (N, 4) [w, x, y, z] (normalised here)."""
    qa = np.asarray(q, dtype=float).reshape(-1, 4)
    qa = qa / np.linalg.norm(qa, axis=1, keepdims=True)
    w, x, y, z = qa[:, 0], qa[:, 1], qa[:, 2], qa[:, 3]
    R = np.empty((len(qa), 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def _mul(a: Arr, b: Arr) -> Arr:
    """(N, 4) products a * b of quaternion rows [w, x, y, z]."""
    aw, ax, ay, az = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
    bw, bx, by, bz = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=1,
    )


def step_angles(R: ArrayLike) -> Arr:
    """(N-1,) angle [rad] of the turn between consecutive rotations (N, 3, 3), in [0, pi]."""
    q = quats_from_matrices(R)
    rel = _mul(q[:-1] * _CONJ, q[1:])
    return 2.0 * np.arctan2(np.linalg.norm(rel[:, 1:], axis=1), np.abs(rel[:, 0]))


def slerp_matrices(t: ArrayLike, R: ArrayLike, tq: ArrayLike) -> Arr:
    """(M, 3, 3) rotations at times tq [s] by spherical linear interpolation of key rotations R
    (N, 3, 3) at increasing times t (N,) [s]: constant angular rate between neighbouring keys,
    along the shorter way. tq must lie within [t[0], t[-1]]."""
    tk = np.asarray(t, dtype=float)
    tt = np.asarray(tq, dtype=float)
    q = quats_from_matrices(R)
    i = np.clip(np.searchsorted(tk, tt, side="right") - 1, 0, len(tk) - 2)
    f = (tt - tk[i]) / (tk[i + 1] - tk[i])
    q0, q1 = q[i], q[i + 1]
    q1 = np.where((np.sum(q0 * q1, axis=1) < 0.0)[:, None], -q1, q1)  # the shorter way
    rel = _mul(q0 * _CONJ, q1)  # the turn from key i to key i + 1
    half = np.arctan2(np.linalg.norm(rel[:, 1:], axis=1), rel[:, 0])  # half its angle
    # sin(f h) / sin(h) -> f as h -> 0: the axis part of rel^f without dividing by a small sine.
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(half > 1e-12, np.sin(f * half) / np.sin(half), f)
    part = np.column_stack([np.cos(f * half), ratio[:, None] * rel[:, 1:]])
    return matrices_from_quats(_mul(q0, part))
