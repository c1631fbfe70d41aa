"""Kinematics of the serial arm (the follower): FK, geometric Jacobian of the head tip, IK.

Pure functions of the cell (nominal or true); no pybullet. Frames: F_sb is the arm base, link i
is the frame of joint i after its rotation, F_se is the head tip (``Head.T_l6_se``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.model.cell import Head, SerialArm
from twin.model.errors import JointLimitError, SingularityError, WorkspaceError
from twin.model.frames import R_to_rotvec, rot_x, rot_y, rot_z, rotvec_to_R
from twin.model.lapack import solve

__all__ = [
    "link_frames",
    "arm_fk",
    "arm_jacobian",
    "arm_fk_and_jacobian",
    "manipulability",
    "check_joint_limits",
    "ArmIkResult",
    "arm_ik",
]

Vec = NDArray[np.float64]
_I4 = np.eye(4)
_I4.flags.writeable = False
"""The base of the chain, made once (never written: the first product makes a new array)."""


def link_frames(arm: SerialArm, q: ArrayLike) -> list[Vec]:
    """Poses T_sb_li (4, 4) of links 1..6 for joint angles q (6,) [rad]."""
    qv = np.asarray(q, dtype=float).reshape(6)
    T = _I4
    out = []
    for joint, qi in zip(arm.joints, qv, strict=True):
        T = T @ joint.T_parent_joint
        T[:3, :3] = T[:3, :3] @ _axis_rotation(joint.axis, float(qi))
        out.append(T)
    return out


def _axis_rotation(axis: tuple[float, float, float], q: float) -> Vec:
    """Rotation (3, 3) by q [rad] about a unit axis; closed forms for the signed basis axes."""
    ax, ay, az = axis
    if ay == 0.0 and az == 0.0:
        return rot_x(q * ax)
    if ax == 0.0 and az == 0.0:
        return rot_y(q * ay)
    if ax == 0.0 and ay == 0.0:
        return rot_z(q * az)
    return rotvec_to_R(np.asarray(axis) * q)


def arm_fk(arm: SerialArm, head: Head, q: ArrayLike) -> Vec:
    """Head tip pose T_sb_se (4, 4) for joint angles q (6,) [rad]."""
    return link_frames(arm, q)[-1] @ head.T_l6_se


def arm_jacobian(arm: SerialArm, head: Head, q: ArrayLike) -> Vec:
    """Geometric Jacobian J_g,s (6, 6) of the head tip in F_sb: [v; w] = J qdot (Eq. 1).

    Column i: [a_i x (p_tip - o_i); a_i] with a_i the joint axis and o_i the joint origin in F_sb.
    """
    return arm_fk_and_jacobian(arm, head, q)[1]


def arm_fk_and_jacobian(arm: SerialArm, head: Head, q: ArrayLike) -> tuple[Vec, Vec]:
    """T_sb_se (4, 4) and J_g,s (6, 6) from one pass over the links (the control path needs both)."""
    frames = link_frames(arm, q)
    T_tip = frames[-1] @ head.T_l6_se
    p_tip = T_tip[:3, 3]
    J = np.empty((6, 6))
    for i, (joint, T) in enumerate(zip(arm.joints, frames, strict=True)):
        a = T[:3, :3] @ np.asarray(joint.axis)
        r = p_tip - T[:3, 3]
        # a x r, written out (np.cross costs ~20 us per call here).
        J[0, i] = a[1] * r[2] - a[2] * r[1]
        J[1, i] = a[2] * r[0] - a[0] * r[2]
        J[2, i] = a[0] * r[1] - a[1] * r[0]
        J[3:, i] = a
    return T_tip, J


def manipulability(J: ArrayLike) -> float:
    """Yoshikawa manipulability sqrt(det(J J^T)) of a (6, 6) Jacobian [m^3], 0 at a singularity."""
    m = np.asarray(J, dtype=float)
    return float(math.sqrt(max(np.linalg.det(m @ m.T), 0.0)))


def check_joint_limits(arm: SerialArm, q: ArrayLike) -> Vec:
    """Return q (6,) [rad] if every joint is inside its range, else raise ``JointLimitError``."""
    qv = np.asarray(q, dtype=float).reshape(6)
    for joint, qi in zip(arm.joints, qv, strict=True):
        if not joint.lower <= qi <= joint.upper:
            raise JointLimitError(
                f"arm joint {joint.name}: {math.degrees(qi):.2f} deg is outside its range "
                f"[{math.degrees(joint.lower):.1f}, {math.degrees(joint.upper):.1f}] deg"
            )
    return qv


class ArmIkResult(NamedTuple):
    """Result of ``arm_ik``."""

    q: Vec
    """Joint angles (6,) [rad]."""
    iterations: int
    """Newton iterations used."""
    manipulability: float
    """sqrt(det(J J^T)) at the solution [m^3]."""


def arm_ik(
    arm: SerialArm,
    head: Head,
    T_sb_se: ArrayLike,
    q0: ArrayLike,
    *,
    tol_m: float = 1e-9,
    tol_rad: float = 1e-9,
    max_iter: int = 100,
    min_manipulability: float = 1e-4,
) -> ArmIkResult:
    """Joint angles that put the head tip at T_sb_se (4, 4), by damped Newton from q0 (6,) [rad].

    Raises ``WorkspaceError`` when no solution is found near q0 (out of reach),
    ``JointLimitError`` naming the joint when the solution leaves a joint range, and
    ``SingularityError`` when the solution's manipulability is below ``min_manipulability``.
    """
    target = np.asarray(T_sb_se, dtype=float)
    q = np.asarray(q0, dtype=float).reshape(6).copy()
    err_norm = math.inf
    for it in range(1, max_iter + 1):
        # Pose and Jacobian from one pass over the links (the same numbers as arm_fk and
        # arm_jacobian apart; the feasibility sweep runs this for every sample of a course).
        T, J = arm_fk_and_jacobian(arm, head, q)
        e = np.concatenate([target[:3, 3] - T[:3, 3], R_to_rotvec(target[:3, :3] @ T[:3, :3].T)])
        if np.linalg.norm(e[:3]) < tol_m and np.linalg.norm(e[3:]) < tol_rad:
            w = manipulability(J)
            if w < min_manipulability:
                raise SingularityError(
                    f"arm IK: solution is near a singularity (manipulability {w:.2e} m^3 < "
                    f"{min_manipulability:.0e}); move the target away from full stretch or from "
                    "the wrist alignment J4/J6"
                )
            check_joint_limits(arm, q)
            return ArmIkResult(q, it, w)
        # Levenberg-Marquardt step: dq = J^T (J J^T + mu^2 I)^-1 e, robust near singularities.
        err_norm = float(np.linalg.norm(e))
        mu2 = min(1e-2, err_norm) ** 2 * 1e-2
        dq = J.T @ solve(J @ J.T + mu2 * np.eye(6), e)
        step = float(np.linalg.norm(dq))
        if step > 0.3:
            dq *= 0.3 / step
        q += dq
    raise WorkspaceError(
        f"arm IK: head tip target at {np.round(target[:3, 3], 4).tolist()} m in F_sb not reached "
        f"(residual {err_norm:.2e}) within {max_iter} iterations; it is out of the arm's reach "
        "from this configuration"
    )
