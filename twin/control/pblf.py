"""PBLF as published: the leader's PD plus photogrammetry-based pose tracking, PBPT (Eq. 32-37).

Per sample, from the measurement only (never the serial base calibration; design.md §9):

* Eq. 32-34: J_w = blockdiag(I3, inv(T_ra)) blockdiag(R_ref_sb, R_ref_sb) J_g,s(q_s), with
  R_ref_sb = R_ref_se(measured) R_sb_se(q_s)^T (FK of the encoders) and T_ra the Euler-rate
  matrix (Eq. 33) at the measured relative angles. The paper prints R^ref_se; the rotation that
  maps F_sb's Jacobian into F_ref is R_ref_sb, and taking it from the measurement keeps the
  follower free of the base calibration (design.md §11).
* Eq. 35: e_r(k) = p^d_r,s(k) - p_r,s(k), angle errors wrapped.
* Eq. 36: s(k) = inv(J_w) (lambda e_r(k) + e_r(k) - e_r(k-1)).
* Eq. 37: u_s(k) = k_s1 s(k) + inv(J_w) (k_s2 e_r(k) + p^d(k+1) - p^d(k)).

``PBPTFollower`` holds the law; its two options are what PBLF-FF (``twin.control.pblf_ff``) adds.
Near a singular J_w a damped inverse is used and reported; the law never emits NaN. The law's gains
(``PBPT_GAINS``) and its form in the delay check's linear loop (``pbpt_loop``) are declared here,
with the method's registry entry (``PBLF_INFO``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains, GainSpec
from twin.control.leader import LEADER_GAINS, LEADER_PD_MEMORY, LeaderPD, leader_pd_loop
from twin.control.loop_model import LoopModel, LoopView
from twin.control.method import Command, FollowerCommand, LoopTiming, MethodInfo, SetPoint
from twin.kinematics.serial import arm_fk_and_jacobian
from twin.model.cell import Cell
from twin.model.frames import T_ra, damped_inverse, pose_from_T, se3_inv
from twin.model.lapack import solve
from twin.model.pose_error import pose_error
from twin.sensing.observer import Observation

__all__ = ["J_w", "PBPTFollower", "Pblf", "PBPT_GAINS", "PBPT_MEMORY", "pbpt_loop", "PBLF_INFO"]

Vec = NDArray[np.float64]

PBPT_GAINS = (
    GainSpec(
        "k_s1", "Follower PBPT gain on the sliding variable s (Eq. 37).", {"sim": 0.23, "exp": 0.37}
    ),
    GainSpec("k_s2", "Follower PBPT proportional gain (Eq. 37).", {"sim": 0.05, "exp": 0.05}),
    GainSpec(
        "lam",
        "lambda of the sliding variable s = J^-1 (lambda e + e - e_prev) (Eq. 36).",
        {"sim": 0.10, "exp": 0.12},
    ),
)
"""The PBPT follower's gains (the paper's Sec. 4 values), read by PBLF and PBLF-FF."""
PBPT_MEMORY = "e_r_prev"
"""The PBPT law's memory in the linear loop: e_r(k-1)."""


def J_w(cell: Cell, q_s: Vec, R_ref_se: Vec, p_rs: Vec) -> Vec:
    """Eq. 32-34: the task Jacobian (6, 6) from joint rates to [p_dot in F_ref; ZYX angle rates]."""
    T_sb_se, Jg = arm_fk_and_jacobian(cell.arm, cell.head, q_s)
    R_ref_sb = R_ref_se @ T_sb_se[:3, :3].T
    J = np.empty((6, 6))
    J[:3] = R_ref_sb @ Jg[:3]
    J[3:] = solve(T_ra(p_rs[3], p_rs[4]), R_ref_sb @ Jg[3:])
    return J


class PBPTFollower:
    """Eq. 32-37 as published (default), or with PBLF-FF's two additions.

    feedforward_frame: subtract from the feedforward the relative motion that F_ref's own motion
    (the increment D passed to ``step``) causes over the next sample. midpoint: evaluate J_w a
    second time at the middle of the interval (q_s + u / 2).
    """

    def __init__(
        self,
        cell: Cell,
        gains: Gains,
        *,
        feedforward_frame: bool = False,
        midpoint: bool = False,
        max_cond: float = 1e4,
    ) -> None:
        self.cell = cell
        self.gains = gains
        self.feedforward_frame = feedforward_frame
        self.midpoint = midpoint
        self.max_cond = max_cond
        self._e_prev: Vec | None = None

    def step(
        self,
        q_s: Vec,
        T_ref_se: Vec | None,
        p_rs: Vec | None,
        p_d: Vec,
        p_d_next: Vec,
        D: Vec | None = None,
    ) -> FollowerCommand:
        """One sample: encoders q_s (6,), measured relative pose (4, 4 and its vector), desired at k, k+1.

        D: (4, 4) F_ref at k+1 expressed in F_ref at k (PBLF-FF only; None: F_ref assumed still).
        """
        if T_ref_se is None or p_rs is None:
            return FollowerCommand(np.zeros(6), np.zeros(6), False)
        g = self.gains
        Jinv, damped = damped_inverse(J_w(self.cell, q_s, T_ref_se[:3, :3], p_rs), self.max_cond)
        e = pose_error(p_d, p_rs)  # Eq. 35
        e_prev = e if self._e_prev is None else self._e_prev
        self._e_prev = e
        s = Jinv @ (g.lam * e + e - e_prev)  # Eq. 36
        # p^d(k+1) - p^d(k): the plan's angles are continuous, so no wrapping here.
        ff = np.asarray(p_d_next, float) - np.asarray(p_d, float)
        if self.feedforward_frame and D is not None:
            # PBLF-FF: the relative motion F_ref's own motion causes if the head stood still.
            ff = ff - pose_error(pose_from_T(se3_inv(D) @ T_ref_se), p_rs)
        u = g.k_s1 * s + Jinv @ (g.k_s2 * e + ff)  # Eq. 37
        if self.midpoint:
            # The joints move at a constant rate for the whole interval: where the head turns fast
            # (about 2 deg per sample at the semicircle's fillets) the start-of-interval Jacobian
            # leaves ~0.1 mm per sample unaccounted. The measured relative orientation stands in
            # for the mid-interval one.
            J_mid, damped_mid = damped_inverse(
                J_w(self.cell, q_s + 0.5 * u, T_ref_se[:3, :3], p_rs), self.max_cond
            )
            u = g.k_s1 * (J_mid @ (g.lam * e + e - e_prev)) + J_mid @ (g.k_s2 * e + ff)
            damped = damped or damped_mid
        return FollowerCommand(u, e, damped)


class Pblf:
    """PBLF (Zhang et al. 2023): leader PD (Eq. 26-28) + the PBPT follower as published."""

    def __init__(self, cell: Cell, gains: Gains, timing: LoopTiming | None = None) -> None:
        """timing: the loop's configured delays; as printed, this method compensates none."""
        self.leader = LeaderPD(cell.leader, gains)
        self.follower = PBPTFollower(cell, gains)

    def step(self, obs: Observation, sp: SetPoint) -> Command:
        """Both robots' commands for one sample."""
        lead = self.leader.step(sp.p_dp, sp.theta_d, obs.p_p, obs.q_cranks, obs.theta)
        fol = self.follower.step(obs.q_arm, obs.T_ref_se, obs.p_rs, sp.p_rs_d, sp.p_rs_d_next)
        return Command(fol.u, lead.u_cranks, lead.u_stage, sp.p_dp, fol.damped)


def pbpt_loop(view: LoopView, e: Vec) -> Vec:
    """Eq. 36-37 on one axis of the delay check's linear loop, for the relative error e the law
    acts on: J_w cancels (every task term goes through its inverse) and the plan's feedforward is
    0 about a still plan, so u = k_s1 (lambda e + e - e_prev) + k_s2 e."""
    g = view.gains
    s = g.lam * e + e - view.recall(PBPT_MEMORY)  # Eq. 36
    view.store(PBPT_MEMORY, e)
    return g.k_s1 * s + g.k_s2 * e  # Eq. 37


def _pblf_loop(view: LoopView) -> tuple[Vec, Vec]:
    """PBLF in the linear loop: the leader's PD and PBPT on what the sensor saw (Eq. 28, 35-37)."""
    u_l = leader_pd_loop(view, -view.leader_seen)
    return pbpt_loop(view, -view.relative_seen), u_l  # Eq. 35: e_r = 0 - p_r,s


PBLF_INFO = MethodInfo(
    "pblf",
    "PBLF",
    "#1f77b4",
    "the published law: leader PD, follower tracks the measured relative pose (Eq. 26-37)",
    Pblf,
    LEADER_GAINS + PBPT_GAINS,
    LoopModel(_pblf_loop, memory=(PBPT_MEMORY, LEADER_PD_MEMORY)),
    pbpt_follower=True,
)
"""PBLF's registry entry."""
