"""A toy method, declared the way a plug-in declares one: the published leader PD and a follower
that tracks Non-C's offline set-point with its own encoders, proportional only, with one gain of
its own (``k_toy``, range [0, 1.5]). Nothing is registered on import: ``registered_method(TOY)``
registers it for a block (the tests of the registry, and of the faces that list methods)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains, GainSpec
from twin.control.leader import LEADER_GAINS, LEADER_PD_MEMORY, LeaderPD, leader_pd_loop
from twin.control.loop_model import LoopModel, LoopView
from twin.control.method import Command, FollowerCommand, LoopTiming, MethodInfo, SetPoint
from twin.control.nonc import J_rob
from twin.kinematics.serial import arm_fk_and_jacobian
from twin.model.cell import Cell
from twin.model.cell_frames import follower_setpoint
from twin.model.frames import damped_inverse, pose_from_T
from twin.model.pose_error import pose_error
from twin.model.ranges import NumberRange
from twin.sensing.observer import Observation

Vec = NDArray[np.float64]

K_TOY = GainSpec(
    "k_toy",
    "Toy follower proportional gain: u = k_toy inv(J_rob) e_s.",
    {"sim": 0.5, "exp": 0.6},
    NumberRange(0.0, 1.5),
)
"""The toy's own gain; its range is narrower than the others' [0, 2]."""


class ToyMethod:
    """Leader PD (Eq. 26-28) and a proportional follower towards the offline plan in F_sb."""

    def __init__(self, cell: Cell, gains: Gains, timing: LoopTiming | None = None) -> None:
        self.cell = cell
        self.gains = gains
        self.leader = LeaderPD(cell.leader, gains)

    def step(self, obs: Observation, sp: SetPoint) -> Command:
        """Both robots' commands for one sample."""
        T_sb_se_d = follower_setpoint(self.cell, sp.p_dp, sp.theta_d, sp.T_ref_se_d)
        lead = self.leader.step(sp.p_dp, sp.theta_d, obs.p_p, obs.q_cranks, obs.theta)
        T_sb_se, Jg = arm_fk_and_jacobian(self.cell.arm, self.cell.head, obs.q_arm)
        p_s = pose_from_T(T_sb_se)
        e = pose_error(pose_from_T(T_sb_se_d), p_s)
        Jinv, damped = damped_inverse(J_rob(Jg, p_s), 1e4)
        fol = FollowerCommand(self.gains.k_toy * (Jinv @ e), e, damped)
        return Command(fol.u, lead.u_cranks, lead.u_stage, sp.p_dp, fol.damped)


def toy_loop(view: LoopView) -> tuple[Vec, Vec]:
    """The toy in the delay check's linear loop: the leader's PD on what the sensor saw, the
    follower proportional on its own encoders (the plan at 0)."""
    u_l = leader_pd_loop(view, -view.leader_seen)
    return view.gains.k_toy * -view.encoders("arm"), u_l


TOY = MethodInfo(
    "toy",
    "Toy",
    "#9467bd",
    "a test's method: leader PD, follower proportional on its encoders",
    ToyMethod,
    LEADER_GAINS + (K_TOY,),
    LoopModel(toy_loop, memory=(LEADER_PD_MEMORY,)),
)
"""The toy's registry entry."""
