"""twin/control/leader.py: the leader PD is Eq. 26-28, on the measured pose or the encoders."""

from __future__ import annotations

import numpy as np
import pytest

from twin.control.gains import GAIN_PRESETS
from twin.control.leader import LeaderPD
from twin.kinematics.rss import rss_ik
from twin.model.cell import Cell

G = GAIN_PRESETS["sim"]


def test_leader_pd_is_eq_28(cell: Cell) -> None:
    """u_p = k_p1 e + k_p2 (e - e_prev) with e = InvK(p_d) - InvK(p_measured); the stage likewise."""
    lr = cell.leader
    pd = LeaderPD(lr, G)
    p_d = lr.home_pose + [0, 0, 0.01, 0, 0.05, 0]
    p1 = lr.home_pose + [0.001, 0, 0, 0, 0, 0]
    p2 = lr.home_pose + [0.0005, 0, 0.002, 0, 0.01, 0]
    c1 = pd.step(p_d, 0.5, p1, np.zeros(6), 0.4)
    c2 = pd.step(p_d, 0.5, p2, np.zeros(6), 0.45)
    e1 = rss_ik(lr, p_d) - rss_ik(lr, p1)
    e2 = rss_ik(lr, p_d) - rss_ik(lr, p2)
    np.testing.assert_allclose(c1.u_cranks, G.k_p1 * e1, atol=1e-12)
    np.testing.assert_allclose(c2.u_cranks, G.k_p1 * e2 + G.k_p2 * (e2 - e1), atol=1e-12)
    assert c2.u_stage == pytest.approx(G.k_p1 * 0.05 + G.k_p2 * (0.05 - 0.1))


def test_leader_uses_encoders_before_the_first_measurement(cell: Cell) -> None:
    """Without a measured pose the crank encoders stand in for Eq. 27."""
    lr = cell.leader
    q_enc = rss_ik(lr, lr.home_pose) + 0.01
    c = LeaderPD(lr, G).step(lr.home_pose, 0.0, None, q_enc, 0.0)
    np.testing.assert_allclose(c.u_cranks, G.k_p1 * (rss_ik(lr, lr.home_pose) - q_enc), atol=1e-12)


def test_an_unreachable_set_point_holds_the_last_reachable_one(cell: Cell) -> None:
    """A set-point 0.3 m above home, out of the workspace (a diverging SOTS asks for such), is not an error:
    the PD keeps aiming at the last reachable set-point."""
    lr = cell.leader
    pd = LeaderPD(lr, G)
    p_ok = lr.home_pose + [0, 0, 0.01, 0, 0, 0]
    q = rss_ik(lr, lr.home_pose)
    pd.step(p_ok, 0.0, lr.home_pose, q, 0.0)
    c = pd.step(lr.home_pose + [0, 0, 0.3, 0, 0, 0], 0.0, lr.home_pose, q, 0.0)
    e = rss_ik(lr, p_ok) - q
    np.testing.assert_allclose(c.u_cranks, G.k_p1 * e, atol=1e-12)
