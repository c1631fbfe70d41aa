"""PBLF-FF (ours): the published PBLF plus a calibration-free feedforward of F_ref's motion.

Eq. 34 treats F_ref as standing still, but OTP moves it so that the course comes to the head; the
published law then lags by about v dt / (k_s1 lambda + k_s2) (design.md §9). PBLF-FF subtracts from
the feedforward the relative motion that F_ref's own motion will cause over the next sample,
delta_frame = pose(inv(D) T_ref_se) - p_r,s, with D the increment of F_ref. D comes from the
leader's own commands for that sample, expressed through the measured frames:

    D = inv(FK(q_c) T_pe_ref(theta_f)) FK(q_c + u_p) T_pe_ref(theta_f + u_theta)

where q_c are the crank angles of the measured platform pose (Eq. 27) and u_p, u_theta the
leader's commands. No term involves T_pb_sb. PBLF-FF also takes the follower's Jacobian at the
middle of the interval (``PBPTFollower(midpoint=True)``): at the semicircle's fillets the
start-of-interval Jacobian alone leaves a 1.5 mm lag (measured; see the README).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains
from twin.control.leader import LeaderPD
from twin.control.method import Command, SetPoint
from twin.control.pblf import PBPTFollower
from twin.kinematics.rss import rss_fk
from twin.model.cell import Cell
from twin.model.cell_frames import T_pe_ref
from twin.model.errors import KinematicsError
from twin.model.frames import T_from_pose, se3_inv
from twin.sensing.observer import Observation

__all__ = ["frame_increment", "PblfFF"]

Vec = NDArray[np.float64]


def frame_increment(
    cell: Cell, p_p_measured: Vec, q_c: Vec, u_p: Vec, theta_f: float, u_theta: float
) -> Vec:
    """D (4, 4): F_ref at k+1 in F_ref at k, as the leader's commands for this sample will move it."""
    T_now = T_from_pose(p_p_measured)
    try:
        T_next = rss_fk(cell.leader, q_c + u_p, T_now)
    except KinematicsError:
        # The cranks would jam: the frame will not move as commanded; assume it holds.
        T_next = T_now
    # FK(q_c) equals the measured pose (q_c is its IK), so the platform part is T_now^-1 T_next.
    return se3_inv(T_now @ T_pe_ref(theta_f)) @ T_next @ T_pe_ref(theta_f + u_theta)


class PblfFF:
    """PBLF-FF: leader PD + PBPT with F_ref's motion fed forward and a mid-interval Jacobian."""

    def __init__(self, cell: Cell, gains: Gains) -> None:
        self.cell = cell
        self.leader = LeaderPD(cell.leader, gains)
        self.follower = PBPTFollower(cell, gains, feedforward_frame=True, midpoint=True)

    def step(self, obs: Observation, sp: SetPoint) -> Command:
        """Both robots' commands for one sample."""
        lead = self.leader.step(sp.p_dp, sp.theta_d, obs.p_p, obs.q_cranks, obs.theta)
        D = None
        if obs.p_p is not None:
            D = frame_increment(
                self.cell, obs.p_p, lead.q_measured, lead.u_cranks, obs.theta, lead.u_stage
            )
        fol = self.follower.step(obs.q_arm, obs.T_ref_se, obs.p_rs, sp.p_rs_d, sp.p_rs_d_next, D)
        return Command(fol.u, lead.u_cranks, lead.u_stage, sp.p_dp, fol.damped)
