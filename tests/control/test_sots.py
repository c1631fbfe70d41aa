"""twin/control/sots.py: the reconstruction splits the measured error between the set-points."""

from __future__ import annotations

import math

import numpy as np

from twin.control.gains import GAIN_PRESETS, Gains
from twin.control.sots import sots_offsets
from twin.model.cell import Cell
from twin.model.cell_frames import follower_setpoint
from twin.model.frames import T_from_pose

G = GAIN_PRESETS["sim"]


def test_sots_splits_the_measured_error(cell: Cell) -> None:
    """The follower's set-point moves by w_f e and the leader's by -w_l e (positions, in F_ref axes)."""
    g = Gains()
    p_dp = cell.leader.home_pose
    T_ref = T_from_pose([0.1, 0.0, 0.25, 0.0, math.pi / 2, 0.0])
    T_sb = follower_setpoint(cell, p_dp, 0.0, T_ref)
    e = np.array([0.01, -0.02, 0.0, 0.0, 0.0, 0.0])
    off = sots_offsets(cell, g, T_sb, p_dp, 0.0, e)
    shift_pb = (cell.T_pb_sb @ off.T_sb_se_d)[:3, 3] - (cell.T_pb_sb @ T_sb)[:3, 3]
    np.testing.assert_allclose(
        shift_pb, g.sots_w_f * e[:3], atol=1e-12
    )  # F_ref = F_pb axes at theta 0
    np.testing.assert_allclose(off.p_dp[:3] - p_dp[:3], -g.sots_w_l * e[:3], atol=1e-12)
    none = sots_offsets(cell, g, T_sb, p_dp, 0.0, None)
    np.testing.assert_array_equal(none.T_sb_se_d, T_sb)
