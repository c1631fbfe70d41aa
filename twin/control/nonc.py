"""Non-Coordination, Non-C (Eq. 52): the follower tracks an offline plan with its own encoders.

No link between the robots. The follower's set-point in F_sb is planned offline from the relative
trajectory, the leader's *desired* trajectory and the *nominal* calibration
(``twin.model.cell_frames.follower_setpoint``); feedback from the arm's encoders (FK):
e_s = p_d,s - p_s, u_s2 = inv(J_rob) (k_s3 e_s(k) + k_s4 (e_s(k) - e_s(k-1)))  (Eq. 52),
with J_rob the Euler-rate Jacobian of the head tip in F_sb. As printed, Eq. 52 has no feedforward.
The law's gains (``NONC_GAINS``), its form in the delay check's linear loop (``nonc_loop``) and the
method's registry entry (``NONC_INFO``) are declared here.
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
from twin.model.cell_frames import follower_setpoint
from twin.model.frames import T_ra, damped_inverse, pose_from_T
from twin.model.lapack import solve
from twin.model.pose_error import pose_error
from twin.sensing.observer import Observation

__all__ = ["J_rob", "NonCFollower", "NonC", "NONC_GAINS", "NONC_MEMORY", "nonc_loop", "NONC_INFO"]

Vec = NDArray[np.float64]

NONC_GAINS = (
    GainSpec("k_s3", "Non-C follower proportional gain (Eq. 52).", {"sim": 0.30, "exp": 0.37}),
    GainSpec("k_s4", "Non-C follower derivative gain (Eq. 52).", {"sim": 0.05, "exp": 0.06}),
)
"""The Non-C follower's gains (the paper's Sec. 4 values), read by Non-C and SOTS."""
NONC_MEMORY = "e_s_prev"
"""The Non-C law's memory in the linear loop: e_s(k-1)."""


def J_rob(Jg: Vec, p_s: Vec) -> Vec:
    """(6, 6) joint rates -> [p_dot in F_sb; ZYX angle rates of the tip in F_sb], from J_g,s."""
    J = Jg.copy()
    J[3:] = solve(T_ra(p_s[3], p_s[4]), Jg[3:])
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


class NonC:
    """Non-C: leader PD towards its plan, follower towards its offline plan; no sensor link."""

    def __init__(self, cell: Cell, gains: Gains, timing: LoopTiming | None = None) -> None:
        """timing: the loop's configured delays; as printed, this method compensates none."""
        self.cell = cell
        self.leader = LeaderPD(cell.leader, gains)
        self.follower = NonCFollower(cell, gains)

    def step(self, obs: Observation, sp: SetPoint) -> Command:
        """Both robots' commands for one sample."""
        T_sb_se_d = follower_setpoint(self.cell, sp.p_dp, sp.theta_d, sp.T_ref_se_d)
        lead = self.leader.step(sp.p_dp, sp.theta_d, obs.p_p, obs.q_cranks, obs.theta)
        fol = self.follower.step(obs.q_arm, T_sb_se_d)
        return Command(fol.u, lead.u_cranks, lead.u_stage, sp.p_dp, fol.damped)


def nonc_loop(view: LoopView, e: Vec) -> Vec:
    """Eq. 52 on one axis of the delay check's linear loop, for the error e the law acts on
    (J_rob cancels): u = k_s3 e + k_s4 (e - e_prev)."""
    g = view.gains
    u = g.k_s3 * e + g.k_s4 * (e - view.recall(NONC_MEMORY))  # Eq. 52
    view.store(NONC_MEMORY, e)
    return u


def _nonc_loop(view: LoopView) -> tuple[Vec, Vec]:
    """Non-C in the linear loop: the leader's PD on what the sensor saw, the follower on its own
    encoders (no latency)."""
    u_l = leader_pd_loop(view, -view.leader_seen)
    return nonc_loop(view, -view.encoders("arm")), u_l


NONC_INFO = MethodInfo(
    "nonc",
    "Non-C",
    "#2ca02c",
    "no coordination: offline follower plan through the nominal calibration (Eq. 52)",
    NonC,
    LEADER_GAINS + NONC_GAINS,
    LoopModel(_nonc_loop, memory=(NONC_MEMORY, LEADER_PD_MEMORY)),
)
"""Non-C's registry entry."""
