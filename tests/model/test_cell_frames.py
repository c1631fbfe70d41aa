"""twin/model/cell_frames.py: the follower set-point goes through the nominal chain."""

from __future__ import annotations

import math

import numpy as np

from twin.control.gains import GAIN_PRESETS
from twin.model.cell import Cell
from twin.model.cell_frames import T_pe_ref, follower_setpoint
from twin.model.frames import T_from_pose

G = GAIN_PRESETS["sim"]


def test_follower_setpoint_uses_the_nominal_chain(cell: Cell) -> None:
    """T_sb_se,d = inv(T_pb_sb) T_pb_pe(p_d,p) T_pe_ref(theta_d) T_ref_se(p^d)."""
    p_dp = cell.leader.home_pose
    T_ref = T_from_pose([0.1, 0.0, 0.25, 0.0, math.pi / 2, 0.0])
    T = follower_setpoint(cell, p_dp, 0.4, T_ref)
    np.testing.assert_allclose(
        cell.T_pb_sb @ T, T_from_pose(p_dp) @ T_pe_ref(0.4) @ T_ref, atol=1e-12
    )
