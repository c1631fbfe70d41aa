"""twin/control/nonc.py: one Non-C step is Eq. 52."""

from __future__ import annotations

import numpy as np

from tests.control.laws import fd_jacobian
from twin.control.gains import GAIN_PRESETS
from twin.control.nonc import NonCFollower
from twin.kinematics.serial import arm_fk
from twin.model.cell import Cell
from twin.model.frames import T_from_pose, pose_from_T
from twin.model.pose_error import pose_error

G = GAIN_PRESETS["sim"]


def test_nonc_step_is_eq_52(cell: Cell) -> None:
    """u = J_rob^-1 (k_s3 e + k_s4 (e - e_prev)), e from the encoders' FK against the set-point."""
    q = np.array(cell.arm.home_q)
    T = arm_fk(cell.arm, cell.head, q)
    T_d = T @ T_from_pose([0.003, -0.002, 0.001, 0.01, -0.005, 0.002])
    f = NonCFollower(cell, G)
    c1 = f.step(q, T_d)
    c2 = f.step(q + 0.001, T_d)
    J_fd = fd_jacobian(lambda qq: pose_from_T(arm_fk(cell.arm, cell.head, qq)), q)
    e1 = pose_error(pose_from_T(T_d), pose_from_T(T))
    np.testing.assert_allclose(c1.u, np.linalg.solve(J_fd, G.k_s3 * e1), atol=1e-6)
    e2 = pose_error(pose_from_T(T_d), pose_from_T(arm_fk(cell.arm, cell.head, q + 0.001)))
    J2 = fd_jacobian(lambda qq: pose_from_T(arm_fk(cell.arm, cell.head, qq)), q + 0.001)
    np.testing.assert_allclose(
        c2.u, np.linalg.solve(J2, G.k_s3 * e2 + G.k_s4 * (e2 - e1)), atol=1e-6
    )
