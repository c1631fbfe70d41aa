"""SOTS, semi-offline trajectory synchronisation: **our reconstruction** (design.md §9, §11).

The method's own paper (Zhang, Xie & Hoa 2018) is not available to us; this builds what the PBLF
paper says of it: the offline plans of both robots as in Non-C, plus an online synchronisation
that measures the relative error with the sensor and splits a proportional correction (no
integral action) between the two set-points: the follower's moves by w_f e_rel, the leader's by
-w_l e_rel (position), so the residual settles near e_cal / (1 + w_f + w_l). The two weights
(``SOTS_GAINS``) and the method's registry entry (``SOTS_INFO``) are declared here.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains, GainSpec
from twin.control.leader import LEADER_GAINS, LEADER_PD_MEMORY, LeaderPD, leader_pd_loop
from twin.control.loop_model import LoopModel, LoopView
from twin.control.method import Command, LoopTiming, MethodInfo, SetPoint
from twin.control.nonc import NONC_GAINS, NONC_MEMORY, NonCFollower, nonc_loop
from twin.model.cell import Cell
from twin.model.cell_frames import T_pe_ref, follower_setpoint
from twin.model.frames import T_from_pose, T_ra, pose_from_T, rotvec_to_R, se3, se3_inv
from twin.model.pose_error import pose_error
from twin.sensing.observer import Observation

__all__ = ["SotsOffsets", "sots_offsets", "Sots", "SOTS_GAINS", "SOTS_INFO"]

Vec = NDArray[np.float64]

SOTS_GAINS = (
    GainSpec(
        "sots_w_f",
        "SOTS reconstruction: share of the measured relative error moved into the follower's "
        "set-point.",
        {"sim": 0.8, "exp": 0.8},
    ),
    GainSpec(
        "sots_w_l",
        "SOTS reconstruction: share moved (opposite way) into the leader's set-point.",
        {"sim": 0.3, "exp": 0.3},
    ),
)
"""SOTS's two weights (ours: the paper gives none), the same in both presets."""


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


class Sots:
    """SOTS (reconstruction): Non-C's plans, both set-points shifted by the measured error."""

    def __init__(self, cell: Cell, gains: Gains, timing: LoopTiming | None = None) -> None:
        """timing: the loop's configured delays; as printed, this method compensates none."""
        self.cell = cell
        self.gains = gains
        self.leader = LeaderPD(cell.leader, gains)
        self.follower = NonCFollower(cell, gains)

    def step(self, obs: Observation, sp: SetPoint) -> Command:
        """Both robots' commands for one sample."""
        T_sb_se_d = follower_setpoint(self.cell, sp.p_dp, sp.theta_d, sp.T_ref_se_d)
        e_rel = pose_error(sp.p_rs_d, obs.p_rs) if obs.p_rs is not None else None
        off = sots_offsets(self.cell, self.gains, T_sb_se_d, sp.p_dp, sp.theta_d, e_rel)
        lead = self.leader.step(off.p_dp, sp.theta_d, obs.p_p, obs.q_cranks, obs.theta)
        fol = self.follower.step(obs.q_arm, off.T_sb_se_d)
        return Command(fol.u, lead.u_cranks, lead.u_stage, off.p_dp, fol.damped)


def _sots_loop(view: LoopView) -> tuple[Vec, Vec]:
    """SOTS in the linear loop: both set-points shifted by the measured relative error, the
    leader's in position only."""
    g = view.gains
    w_l = 0.0 if view.angular else g.sots_w_l
    e_rel = -view.relative_seen
    u_l = leader_pd_loop(view, w_l * e_rel - view.leader_seen)
    return nonc_loop(view, g.sots_w_f * e_rel - view.encoders("arm")), u_l


SOTS_INFO = MethodInfo(
    "sots",
    "SOTS (reconstruction)",
    "#d62728",
    "our reconstruction of semi-offline synchronisation: Non-C plus a split sensor correction",
    Sots,
    LEADER_GAINS + NONC_GAINS + SOTS_GAINS,
    LoopModel(_sots_loop, memory=(NONC_MEMORY, LEADER_PD_MEMORY)),
)
"""SOTS's registry entry."""
