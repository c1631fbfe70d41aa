"""Kinematics of the 6-RSS parallel robot (the leader): closed-form leg IK, Newton FK.

Leg i: an actuated revolute joint on the base at B_i (on the base circle), a crank of length
``crank_m`` turning about the radial axis through B_i, so its tip

    C_i(q) = B_i + crank_m (cos q u_i + sin q z),        u_i = s_i * (tangent of the base circle)

moves in the vertical plane tangent to the base circle; a rod of length ``rod_m`` between
spherical joints at C_i and at the platform point P_i = p + R d_i. The loop closes when
|P_i - C_i| = rod_m.

IK per leg (closed form): with v = P_i - B_i,
    |v|^2 + l_c^2 - 2 l_c (cos q (v.u_i) + sin q (v.z)) = l_r^2
    => A cos q + B sin q = C,  A = v.u_i, B = v.z, C = (|v|^2 + l_c^2 - l_r^2) / (2 l_c)
    => q = atan2(B, A) + branch * acos(C / sqrt(A^2 + B^2)).
|C| > sqrt(A^2 + B^2) means the rod cannot reach: the pose is outside the workspace of that leg.

FK: Newton on the six loop equations f_i = (|P_i - C_i|^2 - l_r^2) / 2 over the platform twist,
starting from the previous solution; the Jacobian row of leg i is [(P_i - C_i)^T, ((R d_i) x
(P_i - C_i))^T] (the rod direction and its moment), which is also the leg's constraint wrench.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import NamedTuple, NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.model.cell import ParallelRobot
from twin.model.errors import JointLimitError, SingularityError, WorkspaceError
from twin.model.frames import T_from_pose, pose_from_T, quat_xyzw_from_rows, rotvec_to_R, se3
from twin.model.identity_cache import IdentityCache
from twin.model.lapack import solve
from twin.native import kernel

__all__ = [
    "LegPoints",
    "leg_points",
    "rss_ik",
    "rss_fk",
    "rss_fk_pose",
    "crank_tips",
    "rod_frames",
    "rss_jacobian_cond",
]

Vec = NDArray[np.float64]
_E_Z = np.array([0.0, 0.0, 1.0])
_E_Z.flags.writeable = False
"""The crank plane's vertical, F_pb's z axis."""
_KERNEL = kernel("rss")
"""The arithmetic of ``rss_fk``, ``rss_ik`` and ``rod_frames``: the compiled one
(twin/kinematics/_rss.c) or, where it was not built or ``AFP_TWIN_REFERENCE`` chooses it, the
Python reference of this file (twin.native); they agree to rounding (tested)."""
_GEOMETRY: IdentityCache[Vec] = IdentityCache(kept=8)
"""Leaders' packed geometry for the compiled kinematics (a study's worker meets a new true leader
per point)."""


class LegPoints(NamedTuple):
    """Points of the six legs in F_pb [m]."""

    B: Vec
    """Base pivots, (6, 3)."""
    C: Vec
    """Crank tips (lower spherical joints), (6, 3)."""
    P: Vec
    """Platform joints (upper spherical joints), (6, 3)."""


def _platform_points(robot: ParallelRobot, T_pb_pe: Vec) -> Vec:
    """Platform joints P_i in F_pb [m]: (6, 3)."""
    return robot.platform_points_pe @ T_pb_pe[:3, :3].T + T_pb_pe[:3, 3]


def crank_tips(robot: ParallelRobot, q: ArrayLike) -> Vec:
    """Crank tips C_i(q_i) in F_pb [m]: (6, 3) for crank angles q (6,) [rad]."""
    qv = np.asarray(q, dtype=float).reshape(6)
    c = np.cos(qv)[:, None]
    s = np.sin(qv)[:, None]
    return robot.base_points_pb + robot.crank_m * (c * robot.crank_dirs_pb + s * _E_Z)


def leg_points(robot: ParallelRobot, q: ArrayLike, T_pb_pe: ArrayLike) -> LegPoints:
    """All joint centres of the six legs for crank angles q [rad] and platform pose T_pb_pe."""
    T = np.asarray(T_pb_pe, dtype=float)
    return LegPoints(robot.base_points_pb.copy(), crank_tips(robot, q), _platform_points(robot, T))


def rss_ik(robot: ParallelRobot, p_p: ArrayLike, *, check_limits: bool = True) -> Vec:
    """Crank angles q (6,) [rad] that put F_pe at pose p_p = [x, y, z, gamma, beta, alpha] in F_pb.

    Eq. 2: q_p = InvK(p_p). Raises ``WorkspaceError`` naming the first leg whose rod cannot reach
    (or whose rod would pass too close to the crank line, a near-singular leg), and
    ``JointLimitError`` naming the leg and the limit when ``check_limits``.
    """
    compiled = _KERNEL.module
    if compiled is not None:
        pose = np.ascontiguousarray(p_p, dtype=float).reshape(6)
        q = np.empty(6)
        lo, hi = robot.crank_limits_rad
        geo = _GEOMETRY.get(_packed_geometry, robot)
        margin = robot.singular_margin
        if compiled.ik(geo, pose, robot.branch, margin, lo, hi, check_limits, q) == 0:
            return q
        # A leg failed: the Python path below names it in its error.
    T_pb_pe = T_from_pose(p_p)
    P = _platform_points(robot, T_pb_pe)
    v = P - robot.base_points_pb
    A = np.einsum("ij,ij->i", v, robot.crank_dirs_pb)
    B = v[:, 2]
    C = (np.einsum("ij,ij->i", v, v) + robot.crank_m**2 - robot.rod_m**2) / (2.0 * robot.crank_m)
    rho = np.hypot(A, B)
    ratio = C / np.maximum(rho, 1e-15)
    if not np.all(np.abs(ratio) <= 1.0 - robot.singular_margin):  # NaN fails too
        _leg_failure(robot, p_p, P, ratio)
    # Eq. 2 for all six legs at once (the loop of checks above runs only to name a failure).
    q = np.arctan2(B, A) + robot.branch * np.arccos(ratio)
    q = (q + math.pi) % (2.0 * math.pi) - math.pi
    if check_limits:
        lo, hi = robot.crank_limits_rad
        if not np.all((lo <= q) & (q <= hi)):
            for i in range(6):
                if not lo <= q[i] <= hi:
                    raise JointLimitError(
                        f"6-RSS crank {i + 1}: {math.degrees(q[i]):.2f} deg is outside its range "
                        f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg for platform pose "
                        f"{np.round(np.asarray(p_p, float), 4).tolist()}"
                    )
    return q


def rod_frames(robot: ParallelRobot, q: ArrayLike, T_pb_pe: ArrayLike) -> Vec:
    """Each rod's frame in F_pb for crank angles q (6,) [rad] and platform pose T_pb_pe: (6, 7),
    its origin at the crank tip [m], then its orientation quaternion [x, y, z, w].

    The rod's z axis points from its crank tip to its platform joint; x = (e_y or, for a rod
    within 26 deg of e_y, e_x) x z, normalised; y = z x x. The plant places the rods' bodies so.
    """
    T = np.asarray(T_pb_pe, dtype=float)
    compiled = _KERNEL.module
    if compiled is not None:
        out = np.empty((6, 7))
        qv = np.ascontiguousarray(q, dtype=float).reshape(6)
        compiled.rods(_GEOMETRY.get(_packed_geometry, robot), qv, np.ascontiguousarray(T[:3]), out)
        return out
    out = np.empty((6, 7))
    for i, (tip, top) in enumerate(
        zip(crank_tips(robot, q).tolist(), _platform_points(robot, T).tolist(), strict=True)
    ):
        z0, z1, z2 = top[0] - tip[0], top[1] - tip[1], top[2] - tip[2]
        n = math.sqrt(z0 * z0 + z1 * z1 + z2 * z2)
        z0, z1, z2 = z0 / n, z1 / n, z2 / n
        x0, x1, x2 = (z2, 0.0, -z0) if abs(z1) < 0.9 else (0.0, -z2, z1)
        n = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        x0, x1, x2 = x0 / n, x1 / n, x2 / n
        y0, y1, y2 = z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0
        out[i, :3] = tip
        out[i, 3:] = quat_xyzw_from_rows([[x0, y0, z0], [x1, y1, z1], [x2, y2, z2]])
    return out


def _leg_failure(robot: ParallelRobot, p_p: ArrayLike, P: Vec, ratio: Vec) -> NoReturn:
    """Raise ``WorkspaceError`` for the first leg that cannot close (or is nearly singular)."""
    for i in range(6):
        if not math.isfinite(ratio[i]) or abs(ratio[i]) > 1.0:
            raise WorkspaceError(
                f"6-RSS leg {i + 1}: platform pose {np.round(np.asarray(p_p, float), 4).tolist()} "
                f"needs a rod of {math.dist(P[i], robot.base_points_pb[i]):.4f} m from the base "
                f"pivot, beyond what crank {robot.crank_m} m + rod {robot.rod_m} m can close; "
                "bring the pose back towards home"
            )
        # acos(+-1) is the stretched/folded leg: the rod is aligned with the crank (a singular leg).
        if abs(ratio[i]) > 1.0 - robot.singular_margin:
            raise WorkspaceError(
                f"6-RSS leg {i + 1}: rod nearly aligned with the crank (|cos| = {abs(ratio[i]):.5f}"
                f" > {1.0 - robot.singular_margin:.5f}), a singular leg; bring the pose back "
                "towards home"
            )
    raise AssertionError("unreachable: a leg failed the check")  # pragma: no cover


def _residual_and_jacobian(robot: ParallelRobot, C: Vec, T_pb_pe: Vec) -> tuple[Vec, Vec]:
    """Loop residuals f (6,) [m^2] and their Jacobian (6, 6) w.r.t. the platform twist [v; w]."""
    J = np.empty((6, 6))
    return _residual_into(robot, C, T_pb_pe[:3, :3], T_pb_pe[:3, 3], J), J


def _residual_into(robot: ParallelRobot, C: Vec, R: Vec, t: Vec, J: Vec) -> Vec:
    """The loop residuals f (6,) [m^2] at the platform pose (R, t); their Jacobian w.r.t. the
    platform twist [v; w] is written into J (6, 6): rows [r_i, (R d_i) x r_i]."""
    Rd = robot.platform_points_pe @ R.T
    r = Rd + t - C
    # The cross products written into J directly: np.cross and np.hstack cost more than the
    # arithmetic in this hot loop.
    J[:, :3] = r
    J[:, 3] = Rd[:, 1] * r[:, 2] - Rd[:, 2] * r[:, 1]
    J[:, 4] = Rd[:, 2] * r[:, 0] - Rd[:, 0] * r[:, 2]
    J[:, 5] = Rd[:, 0] * r[:, 1] - Rd[:, 1] * r[:, 0]
    return 0.5 * (np.einsum("ij,ij->i", r, r) - robot.rod_m**2)


def rss_fk(
    robot: ParallelRobot,
    q: ArrayLike,
    T_guess_pb_pe: ArrayLike | None = None,
    *,
    tol_m: float = 1e-11,
    max_iter: int = 30,
) -> Vec:
    """Platform pose T_pb_pe (4, 4) for crank angles q (6,) [rad], by Newton from a guess.

    The guess is the last solution (or home). Converges quadratically near a regular pose; raises
    ``SingularityError`` if the loop Jacobian is singular and ``WorkspaceError`` if Newton does
    not converge (no assembly near the guess). tol_m: residual tolerance on |P_i - C_i| - rod [m].
    """
    T = (
        T_from_pose([0.0, 0.0, robot.home_height_m, 0.0, 0.0, 0.0])
        if T_guess_pb_pe is None
        else np.asarray(T_guess_pb_pe, dtype=float)
    )
    compiled = _KERNEL.module
    if compiled is not None:
        return _rss_fk_compiled(compiled, robot, q, T, tol_m, max_iter)
    Cq = crank_tips(robot, q)
    R, t = T[:3, :3], T[:3, 3]
    J = np.empty((6, 6))
    rod = robot.rod_m
    for _ in range(max_iter):
        f = _residual_into(robot, Cq, R, t, J)
        # f_i = (|r|^2 - l^2)/2 ~ l * (|r| - l): divide by rod length to compare with tol in metres.
        if float(abs(f).max()) / rod < tol_m:
            return se3(R, t)
        try:
            dx = solve(J, -f)
        except np.linalg.LinAlgError:
            raise _fk_failure(_FK_SINGULAR, q) from None
        d = dx.tolist()
        step = math.sqrt(sum(v * v for v in d))  # |dx|
        if not math.isfinite(step):
            raise _fk_failure(_FK_NOT_FINITE, q)
        if step > 0.05:  # keep Newton in its basin: at most 5 cm / 0.05 rad per iteration
            d = [v * (0.05 / step) for v in d]
        R = rotvec_to_R(d[3:]) @ R
        t = t + d[:3]
        # Newton converges quadratically: after a step below 1e-7 the residual is ~1e-14 m, far
        # below tol_m, so the check of one more iteration can be skipped.
        if step < 1e-7 and tol_m >= 1e-12:
            return se3(R, t)
    raise _fk_failure(_FK_NO_CONVERGENCE, q)


_FK_SINGULAR, _FK_NOT_FINITE, _FK_NO_CONVERGENCE = 1, 2, 3
"""How the iteration failed (the compiled one returns these codes)."""


def _fk_failure(status: int, q: ArrayLike) -> SingularityError | WorkspaceError:
    """The error for a failed forward kinematics at crank angles q [rad]."""
    deg = np.round(np.degrees(np.asarray(q, float)), 3).tolist()
    if status == _FK_SINGULAR:
        return SingularityError(
            f"6-RSS forward kinematics: loop Jacobian singular at crank angles {deg} deg"
        )
    if status == _FK_NOT_FINITE:
        return SingularityError("6-RSS forward kinematics: non-finite Newton step (singular)")
    return WorkspaceError(
        f"6-RSS forward kinematics did not converge for crank angles {deg} deg (no assembly "
        "near the previous platform pose)"
    )


def _packed_geometry(robot: ParallelRobot) -> Vec:
    """The compiled kinematics' geometry array (layout: twin/kinematics/_rss.c)."""
    return np.concatenate(
        [
            robot.base_points_pb.ravel(),
            robot.crank_dirs_pb.ravel(),
            robot.platform_points_pe.ravel(),
            [robot.crank_m, robot.rod_m],
        ]
    )


def _rss_fk_compiled(
    compiled: ModuleType, robot: ParallelRobot, q: ArrayLike, T: Vec, tol_m: float, max_iter: int
) -> Vec:
    """``rss_fk``'s iteration in the compiled module, with the same errors."""
    geo = _GEOMETRY.get(_packed_geometry, robot)
    qv = np.ascontiguousarray(q, dtype=float).reshape(6)
    out = np.empty((4, 4))
    out[3] = (0.0, 0.0, 0.0, 1.0)
    status = compiled.fk(geo, qv, np.ascontiguousarray(T[:3]), tol_m, max_iter, out)
    if status != 0:
        raise _fk_failure(status, qv)
    return out


def rss_jacobian_cond(robot: ParallelRobot, q: ArrayLike, T_pb_pe: ArrayLike) -> float:
    """Condition number of the loop Jacobian at a pose: large means near a parallel singularity."""
    _, J = _residual_and_jacobian(robot, crank_tips(robot, q), np.asarray(T_pb_pe, dtype=float))
    return float(np.linalg.cond(J))


def rss_fk_pose(robot: ParallelRobot, q: ArrayLike, T_guess_pb_pe: ArrayLike | None = None) -> Vec:
    """Platform pose vector p_p (6,) [m, rad] for crank angles q: ``pose_from_T(rss_fk(...))``."""
    return pose_from_T(rss_fk(robot, q, T_guess_pb_pe))
