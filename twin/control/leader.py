"""The leader's PD law in joint space (Eq. 26-28), and the same PD on the rotary stage.

Eq. 26: q_d,p = InvK(p_d,p(k));  Eq. 27: q_p = InvK(p_p(k)) from the *measured* platform pose;
Eq. 28: e_p = q_d,p - q_p,  u_p = k_p1 e_p(k) + k_p2 (e_p(k) - e_p(k-1)).
The stage tracks theta_d with the same gains on the filtered encoder angle. The same leader runs
in every method (SOTS only shifts its set-point), so its gains are declared here
(``LEADER_GAINS``) and every method lists them, with the law's form in the delay check's linear
loop (``leader_pd_loop``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.control.gains import Gains, GainSpec
from twin.control.loop_model import LoopView
from twin.kinematics.rss import rss_ik
from twin.model.cell import ParallelRobot
from twin.model.errors import KinematicsError

__all__ = ["LeaderCommand", "LeaderPD", "LEADER_GAINS", "LEADER_PD_MEMORY", "leader_pd_loop"]

Vec = NDArray[np.float64]

LEADER_GAINS = (
    GainSpec("k_p1", "Leader PD proportional gain (Eq. 28).", {"sim": 0.35, "exp": 0.40}),
    GainSpec("k_p2", "Leader PD derivative gain (Eq. 28).", {"sim": 0.07, "exp": 0.06}),
)
"""The leader PD's gains, read by every method."""
LEADER_PD_MEMORY = "e_p_prev"
"""The leader PD's memory in the linear loop: e_p(k-1) (a method's ``LoopModel.memory`` lists
it when its law calls ``leader_pd_loop``)."""


class LeaderCommand(NamedTuple):
    """One sample's leader command."""

    u_cranks: Vec
    """(6,) crank displacement wanted over the next sample [rad] (Eq. 28)."""
    u_stage: float
    """Stage displacement wanted over the next sample [rad]."""
    q_measured: Vec
    """(6,) crank angles of the measured platform pose (Eq. 27) [rad] (encoders if unmeasured)."""


class LeaderPD:
    """Eq. 26-28 for the 6-RSS cranks, and the stage PD."""

    def __init__(self, robot: ParallelRobot, gains: Gains) -> None:
        self.robot = robot
        self.gains = gains
        self._e_prev: Vec | None = None
        self._e_stage_prev: float | None = None
        self._q_d_last: Vec | None = None

    def step(
        self,
        p_dp: ArrayLike,
        theta_d: float,
        p_p_measured: Vec | None,
        q_encoders: Vec,
        theta_f: float,
        q_measured: Vec | None = None,
    ) -> LeaderCommand:
        """Command for desired leader pose p_dp (6,) and stage angle theta_d [rad].

        p_p_measured: filtered platform pose (Eq. 15) or None before the first measurement, when
        the crank encoders stand in for Eq. 27. q_measured: the crank angles of the measured pose
        if the caller has them already (PBLF-FF's latency prediction); Eq. 27 is then skipped.
        """
        g = self.gains
        try:
            q_d = rss_ik(self.robot, p_dp, check_limits=False)  # Eq. 26
        except KinematicsError:
            # A set-point outside the workspace (SOTS moves it by the measured error, which a
            # diverging loop makes huge): hold the last reachable one, as a real cell's leader
            # would refuse the unreachable target; the run goes on and shows the divergence.
            if self._q_d_last is None:
                raise
            q_d = self._q_d_last
        self._q_d_last = q_d
        q_p = q_encoders
        if q_measured is not None:
            q_p = np.asarray(q_measured, dtype=float)
        elif p_p_measured is not None:
            try:
                q_p = rss_ik(self.robot, p_p_measured, check_limits=False)  # Eq. 27
            except KinematicsError:
                q_p = q_encoders  # a measurement outside the model's workspace: trust the encoders
        e = q_d - q_p
        de = np.zeros(6) if self._e_prev is None else e - self._e_prev
        u = g.k_p1 * e + g.k_p2 * de  # Eq. 28
        self._e_prev = e
        e_s = theta_d - theta_f
        de_s = 0.0 if self._e_stage_prev is None else e_s - self._e_stage_prev
        self._e_stage_prev = e_s
        return LeaderCommand(u, g.k_p1 * e_s + g.k_p2 * de_s, q_p)


def leader_pd_loop(view: LoopView, e: Vec) -> Vec:
    """Eq. 28 on one axis of the delay check's linear loop, for the leader's error e (set-point
    minus the pose the law takes as measured): the leader's command."""
    g = view.gains
    de = e - view.recall(LEADER_PD_MEMORY)
    view.store(LEADER_PD_MEMORY, e)
    return g.k_p1 * e + g.k_p2 * de  # Eq. 28
