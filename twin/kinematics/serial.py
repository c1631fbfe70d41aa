"""Kinematics of the serial arm (the follower): FK, geometric Jacobian of the head tip, IK.

Pure functions of the cell (nominal or true); no pybullet. Frames: F_sb is the arm base, link i
is the frame of joint i after its rotation, F_se is the head tip (``Head.T_l6_se``).
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.model.cell import Head, SerialArm
from twin.model.errors import JointLimitError, SingularityError, WorkspaceError
from twin.model.frames import R_to_rotvec, rotvec_to_R
from twin.model.identity_cache import IdentityCache
from twin.model.lapack import solve
from twin.native import kernel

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
_KERNEL = kernel("serial")
"""The chain and IK iteration: the compiled ones (twin/kinematics/_serial.c) or, where they were
not built or ``AFP_TWIN_REFERENCE`` chooses them, the Python references of this file
(twin.native); they agree to rounding (tested)."""
_PACKED: IdentityCache[tuple[Vec, Vec]] = IdentityCache(kept=8)
"""Arms' and heads' packed arrays for the compiled chain (a study's worker meets a new true arm
per point)."""
_JOINTS: IdentityCache[Vec] = IdentityCache(kept=8)
"""Arms' packed joint arrays alone, for their links' frames."""
Rows = list[list[float]]
"""A pose as the top three rows of its (4, 4) matrix, in Python floats (the last row is 0 0 0 1)."""

# The chain is six small affine products a sample (and per Newton step of the IK): in scalar
# arithmetic that is a few microseconds each, where numpy's per-call cost made it about 25 us.
# The joints' and the head's rows of floats are cached on the cell's (frozen) parts.


def _compose(A: Rows, B: Rows) -> Rows:
    """The rows of A @ B for two poses given as rows."""
    (a00, a01, a02, a03), (a10, a11, a12, a13), (a20, a21, a22, a23) = A
    (b00, b01, b02, b03), (b10, b11, b12, b13), (b20, b21, b22, b23) = B
    return [
        [
            a00 * b00 + a01 * b10 + a02 * b20,
            a00 * b01 + a01 * b11 + a02 * b21,
            a00 * b02 + a01 * b12 + a02 * b22,
            a00 * b03 + a01 * b13 + a02 * b23 + a03,
        ],
        [
            a10 * b00 + a11 * b10 + a12 * b20,
            a10 * b01 + a11 * b11 + a12 * b21,
            a10 * b02 + a11 * b12 + a12 * b22,
            a10 * b03 + a11 * b13 + a12 * b23 + a13,
        ],
        [
            a20 * b00 + a21 * b10 + a22 * b20,
            a20 * b01 + a21 * b11 + a22 * b21,
            a20 * b02 + a21 * b12 + a22 * b22,
            a20 * b03 + a21 * b13 + a22 * b23 + a23,
        ],
    ]


def _turn(T: Rows, k: int, angle: float) -> None:
    """T := T @ Rot(e_k, angle) in place (only the two columns other than k change)."""
    c, s = math.cos(angle), math.sin(angle)
    # Rot(e_k) mixes the columns i, j that follow k cyclically: i' = c i + s j, j' = c j - s i.
    i, j = (k + 1) % 3, (k + 2) % 3
    for row in T:
        ri, rj = row[i], row[j]
        row[i] = c * ri + s * rj
        row[j] = c * rj - s * ri


def _chain(arm: SerialArm, q: ArrayLike) -> list[Rows]:
    """Rows of T_sb_li for links 1..6 at joint angles q (6,) [rad]."""
    qv = np.asarray(q, dtype=float).reshape(6).tolist()
    T: Rows = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
    out = []
    for joint, qi in zip(arm.joints, qv, strict=True):
        T = _compose(T, joint.origin_rows)
        k, sign = joint.basis_axis
        if k >= 0:
            _turn(T, k, sign * qi)
        else:
            R = rotvec_to_R(np.asarray(joint.axis) * qi)
            T = _compose(T, [[*R[0].tolist(), 0.0], [*R[1].tolist(), 0.0], [*R[2].tolist(), 0.0]])
        out.append(T)
    return out


def _matrix(T: Rows) -> Vec:
    return np.array([*T, [0.0, 0.0, 0.0, 1.0]])


def link_frames(arm: SerialArm, q: ArrayLike) -> list[Vec]:
    """Poses T_sb_li (4, 4) of links 1..6 for joint angles q (6,) [rad]."""
    return [_matrix(T) for T in _chain(arm, q)]


def link_frames_into(arm: SerialArm, q: ArrayLike, T_base: Vec, out: Vec) -> None:
    """out (6, 12) := the top three rows of T_base @ T_sb_li for links 1..6 at joint angles
    q (6,) [rad] (T_base (3, 4) or (4, 4): T_pb_sb gives the links in F_pb)."""
    compiled = _KERNEL.module
    if compiled is not None:
        joints = _JOINTS.get(_packed_rows, arm)
        base = np.ascontiguousarray(np.asarray(T_base, dtype=float)[:3])
        compiled.links(joints, np.ascontiguousarray(q, dtype=float).reshape(6), base, out)
        return
    B = np.asarray(T_base, dtype=float)[:3].tolist()
    for i, T in enumerate(_chain(arm, q)):
        out[i] = np.array(_compose(B, T)).ravel()


def _packed_rows(arm: SerialArm) -> Vec:
    """The compiled chain's joint array (layout: twin/kinematics/_serial.c)."""
    return np.array(
        [[*sum(j.origin_rows, []), *j.basis_axis, *(float(a) for a in j.axis)] for j in arm.joints]
    )


def _packed(arm: SerialArm, head: Head) -> tuple[Vec, Vec]:
    """The compiled chain's joint and head arrays (layout: twin/kinematics/_serial.c)."""
    return _packed_rows(arm), np.array(head.tip_rows)


def _compiled_fk(
    compiled: ModuleType, arm: SerialArm, head: Head, q: ArrayLike, J: Vec | None
) -> Vec:
    """T_sb_se (4, 4) from the compiled chain, and J_g,s written into J (6, 6) when given."""
    joints, tip = _PACKED.get(_packed, arm, head)
    T = np.empty((4, 4))
    T[3] = (0.0, 0.0, 0.0, 1.0)
    compiled.fk_jacobian(joints, tip, np.ascontiguousarray(q, dtype=float).reshape(6), T, J)
    return T


def arm_fk(arm: SerialArm, head: Head, q: ArrayLike) -> Vec:
    """Head tip pose T_sb_se (4, 4) for joint angles q (6,) [rad]."""
    compiled = _KERNEL.module
    if compiled is not None:
        return _compiled_fk(compiled, arm, head, q, None)
    return _matrix(_compose(_chain(arm, q)[-1], head.tip_rows))


def arm_jacobian(arm: SerialArm, head: Head, q: ArrayLike) -> Vec:
    """Geometric Jacobian J_g,s (6, 6) of the head tip in F_sb: [v; w] = J qdot (Eq. 1).

    Column i: [a_i x (p_tip - o_i); a_i] with a_i the joint axis and o_i the joint origin in F_sb.
    """
    return arm_fk_and_jacobian(arm, head, q)[1]


def arm_fk_and_jacobian(arm: SerialArm, head: Head, q: ArrayLike) -> tuple[Vec, Vec]:
    """T_sb_se (4, 4) and J_g,s (6, 6) from one pass over the links (the control path needs both)."""
    compiled = _KERNEL.module
    if compiled is not None:
        J = np.empty((6, 6))
        return _compiled_fk(compiled, arm, head, q, J), J
    frames = _chain(arm, q)
    T_tip = _compose(frames[-1], head.tip_rows)
    px, py, pz = T_tip[0][3], T_tip[1][3], T_tip[2][3]
    cols = []
    for joint, T in zip(arm.joints, frames, strict=True):
        k, sign = joint.basis_axis
        if k >= 0:  # the axis in F_sb: column k of the link's rotation
            ax, ay, az = sign * T[0][k], sign * T[1][k], sign * T[2][k]
        else:
            ax, ay, az = (np.array([r[:3] for r in T]) @ np.asarray(joint.axis)).tolist()
        rx, ry, rz = px - T[0][3], py - T[1][3], pz - T[2][3]
        cols.append((ay * rz - az * ry, az * rx - ax * rz, ax * ry - ay * rx, ax, ay, az))
    return _matrix(T_tip), np.array(cols).T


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
    compiled = _KERNEL.module
    if compiled is not None:
        joints, tip = _PACKED.get(_packed, arm, head)
        J = np.empty((6, 6))
        status, it, err_norm = compiled.ik(
            joints, tip, np.ascontiguousarray(target[:3]), q, tol_m, tol_rad, max_iter, J
        )
        if status == 1:
            raise np.linalg.LinAlgError("Singular matrix")
        if status == 0:
            return _ik_solution(arm, q, it, J, min_manipulability)
        raise _ik_failure(target, err_norm, max_iter)
    err_norm = math.inf
    for it in range(1, max_iter + 1):
        # Pose and Jacobian from one pass over the links (the same numbers as arm_fk and
        # arm_jacobian apart; the feasibility sweep runs this for every sample of a course).
        T, J = arm_fk_and_jacobian(arm, head, q)
        e = np.concatenate([target[:3, 3] - T[:3, 3], R_to_rotvec(target[:3, :3] @ T[:3, :3].T)])
        if np.linalg.norm(e[:3]) < tol_m and np.linalg.norm(e[3:]) < tol_rad:
            return _ik_solution(arm, q, it, J, min_manipulability)
        # Levenberg-Marquardt step: dq = J^T (J J^T + mu^2 I)^-1 e, robust near singularities.
        err_norm = float(np.linalg.norm(e))
        mu2 = min(1e-2, err_norm) ** 2 * 1e-2
        dq = J.T @ solve(J @ J.T + mu2 * np.eye(6), e)
        step = float(np.linalg.norm(dq))
        if step > 0.3:
            dq *= 0.3 / step
        q += dq
    raise _ik_failure(target, err_norm, max_iter)


def _ik_solution(
    arm: SerialArm, q: Vec, iterations: int, J: Vec, min_manipulability: float
) -> ArmIkResult:
    """The IK's answer at a converged q, checked for manipulability and the joint ranges."""
    w = manipulability(J)
    if w < min_manipulability:
        raise SingularityError(
            f"arm IK: solution is near a singularity (manipulability {w:.2e} m^3 < "
            f"{min_manipulability:.0e}); move the target away from full stretch or from "
            "the wrist alignment J4/J6"
        )
    check_joint_limits(arm, q)
    return ArmIkResult(q, iterations, w)


def _ik_failure(target: Vec, err_norm: float, max_iter: int) -> WorkspaceError:
    return WorkspaceError(
        f"arm IK: head tip target at {np.round(target[:3, 3], 4).tolist()} m in F_sb not reached "
        f"(residual {err_norm:.2e}) within {max_iter} iterations; it is out of the arm's reach "
        "from this configuration"
    )
