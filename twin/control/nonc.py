"""The Non-Coordination follower (Eq. 52) and the SOTS set-point synchronisation (reconstruction).

**Non-C**: no link between the robots. The follower's set-point in F_sb is planned offline from the
relative trajectory, the leader's *desired* trajectory and the *nominal* calibration:
T_sb_se,d = inv(T_pb_sb,nominal) T_pb_pe(p_d,p) T_pe_ref(theta_d) T_ref_se(p^d_r,s); feedback from
the arm's own encoders (FK): e_s = p_d,s - p_s,
u_s2 = inv(J_rob) (k_s3 e_s(k) + k_s4 (e_s(k) - e_s(k-1)))  (Eq. 52),
with J_rob the Euler-rate Jacobian of the head tip in F_sb. As printed, Eq. 52 has no feedforward.

**SOTS** (Zhang, Xie & Hoa 2018) is not available to us; this is our documented reconstruction of
what the CEP paper says of it: the offline plans of both robots as in Non-C, plus an online
synchronisation that measures the relative error with the sensor and splits a proportional
correction (no integral action) between the two set-points: the follower's moves by w_f e_rel, the
leader's by -w_l e_rel (position), so the residual settles near e_cal / (1 + w_f + w_l).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains
from twin.control.pblf import FollowerCommand, pose_error
from twin.kinematics.serial import arm_fk_and_jacobian
from twin.model.cell import Cell
from twin.model.frames import (
    T_from_pose,
    T_ra,
    damped_inverse,
    pose_from_T,
    rotvec_to_R,
    se3,
    se3_inv,
)
from twin.sensing.observer import T_pe_ref

__all__ = ["NonCFollower", "nonc_setpoint", "SotsOffsets", "sots_offsets", "J_rob"]

Vec = NDArray[np.float64]


def nonc_setpoint(cell: Cell, p_dp: Vec, theta_d: float, T_ref_se_d: Vec) -> Vec:
    """T_sb_se,d (4, 4) through the nominal calibration (Eq. 52's offline follower plan)."""
    return se3_inv(cell.T_pb_sb) @ T_from_pose(p_dp) @ T_pe_ref(theta_d) @ T_ref_se_d


def J_rob(Jg: Vec, p_s: Vec) -> Vec:
    """(6, 6) joint rates -> [p_dot in F_sb; ZYX angle rates of the tip in F_sb], from J_g,s."""
    J = Jg.copy()
    J[3:] = np.linalg.solve(T_ra(p_s[3], p_s[4]), Jg[3:])
    return J


class NonCFollower:
    """Eq. 52: encoder feedback towards an offline set-point in F_sb."""

    def __init__(self, cell: Cell, gains: Gains, max_cond: float = 1e4) -> None:
        self.cell = cell
        self.gains = gains
        self.max_cond = max_cond
        self._e_prev: Vec | None = None

    def step(self, q_s: Vec, T_sb_se_d: Vec) -> FollowerCommand:
        """One sample towards the set-point T_sb_se_d (4, 4) from the encoders q_s (6,)."""
        g = self.gains
        T_sb_se, Jg = arm_fk_and_jacobian(self.cell.arm, self.cell.head, q_s)
        p_s = pose_from_T(T_sb_se)
        e = pose_error(pose_from_T(T_sb_se_d), p_s)
        e_prev = e if self._e_prev is None else self._e_prev
        self._e_prev = e
        Jinv, damped = damped_inverse(J_rob(Jg, p_s), self.max_cond)
        u = Jinv @ (g.k_s3 * e + g.k_s4 * (e - e_prev))  # Eq. 52
        return FollowerCommand(u, e, damped)


class SotsOffsets(NamedTuple):
    """SOTS's set-point corrections for one sample."""

    T_sb_se_d: Vec
    """(4, 4) the follower's corrected set-point in F_sb."""
    p_dp: Vec
    """(6,) the leader's corrected set-point in F_pb [m, rad]."""


def sots_offsets(
    cell: Cell, gains: Gains, T_sb_se_d: Vec, p_dp: Vec, theta_d: float, e_rel: Vec | None
) -> SotsOffsets:
    """Split the measured relative error e_rel (6,) in F_ref between follower and leader set-points.

    Follower: its set-point moves by w_f e (position, and the small rotation of the angle error),
    mapped into F_sb through the nominal plan. Leader: its position set-point moves by -w_l e,
    mapped into F_pb through its plan (moving the mandrel towards the head).
    """
    if e_rel is None:
        return SotsOffsets(T_sb_se_d, np.asarray(p_dp, float))
    T_pb_ref = T_from_pose(p_dp) @ T_pe_ref(theta_d)
    R_sb_ref = se3_inv(cell.T_pb_sb)[:3, :3] @ T_pb_ref[:3, :3]
    dp_sb = gains.sots_w_f * (R_sb_ref @ e_rel[:3])
    # Angle error -> small rotation vector in F_ref (Eq. 33 at the set-point's angles), into F_sb.
    p_ref = pose_from_T(se3_inv(T_pb_ref) @ cell.T_pb_sb @ T_sb_se_d)
    w_sb = gains.sots_w_f * (R_sb_ref @ (T_ra(p_ref[3], p_ref[4]) @ e_rel[3:]))
    T = se3(rotvec_to_R(w_sb) @ T_sb_se_d[:3, :3], T_sb_se_d[:3, 3] + dp_sb)
    p_l = np.asarray(p_dp, float).copy()
    p_l[:3] -= gains.sots_w_l * (T_pb_ref[:3, :3] @ e_rel[:3])
    return SotsOffsets(T, p_l)
