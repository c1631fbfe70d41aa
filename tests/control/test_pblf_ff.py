"""twin/control/pblf_ff.py: the frame increment and what PBLF-FF subtracts with it."""

from __future__ import annotations

import numpy as np
import pytest

from tests.control.laws import relative_setup
from twin.control.gains import GAIN_PRESETS
from twin.control.pblf import J_w, PBPTFollower
from twin.control.pblf_ff import frame_increment
from twin.kinematics.rss import rss_ik
from twin.model.cell import Cell
from twin.model.cell_frames import T_pe_ref
from twin.model.frames import pose_from_T, rot_z, se3
from twin.model.pose_error import pose_error

G = GAIN_PRESETS["sim"]


def test_frame_increment_of_a_stage_turn_is_rz_minus_dtheta(cell: Cell) -> None:
    """With the platform still, a stage command of d theta turns F_ref by Rz(-d theta) (Eq. 17)."""
    lr = cell.leader
    D = frame_increment(cell, lr.home_pose, rss_ik(lr, lr.home_pose), np.zeros(6), 0.3, 0.02)
    np.testing.assert_allclose(D[:3, :3], rot_z(-0.02), atol=1e-12)
    np.testing.assert_allclose(D[:3, 3], 0.0, atol=1e-12)


def test_pblf_ff_subtracts_the_frame_motion(cell: Cell) -> None:
    """PBLF-FF's command differs from PBLF's by inv(J_w) times the relative motion D causes."""
    q, _, T_ref_se = relative_setup(cell)
    p = pose_from_T(T_ref_se)
    D = T_pe_ref(0.0) @ np.linalg.inv(T_pe_ref(0.0)) @ se3(rot_z(-0.01), [0, 0, 0])
    a = PBPTFollower(cell, G).step(q, T_ref_se, p, p, p)
    b = PBPTFollower(cell, G, feedforward_frame=True, midpoint=False).step(q, T_ref_se, p, p, p, D)
    delta = pose_error(pose_from_T(np.linalg.inv(D) @ T_ref_se), p)
    Ji = np.linalg.inv(J_w(cell, q, T_ref_se[:3, :3], p))
    np.testing.assert_allclose(b.u - a.u, -Ji @ delta, atol=1e-12)
    # A stage turning by 0.01 rad moves a point 1 m out by 10 mm relative to F_ref.
    assert np.linalg.norm(delta[:3]) == pytest.approx(
        0.01 * np.linalg.norm(T_ref_se[:2, 3]), rel=1e-3
    )
