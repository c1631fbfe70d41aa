"""twin/control/pblf.py: J_w is Eq. 32-34 and one PBPT step is Eq. 35-37, never NaN."""

from __future__ import annotations

import numpy as np

from tests.control.laws import fd_jacobian, relative_setup
from twin.control.gains import GAIN_PRESETS
from twin.control.pblf import J_w, PBPTFollower
from twin.kinematics.serial import arm_fk
from twin.model.cell import Cell
from twin.model.frames import T_from_pose, pose_from_T

G = GAIN_PRESETS["sim"]


def test_j_w_is_the_derivative_of_the_relative_pose(cell: Cell) -> None:
    """Eq. 32-34: J_w equals d p_r,s / d q_s by finite differences, F_ref held still."""
    q, T_ref_sb, T_ref_se = relative_setup(cell)
    J = J_w(cell, q, T_ref_se[:3, :3], pose_from_T(T_ref_se))
    J_fd = fd_jacobian(lambda qq: pose_from_T(T_ref_sb @ arm_fk(cell.arm, cell.head, qq)), q)
    np.testing.assert_allclose(J, J_fd, atol=1e-6)


def test_pblf_step_is_eq_36_and_37(cell: Cell) -> None:
    """Two steps of PBPT equal k_s1 J^-1 (lambda e + e - e_prev) + J^-1 (k_s2 e + p_d(k+1) - p_d(k))."""
    q, T_ref_sb, T_ref_se = relative_setup(cell)
    p = pose_from_T(T_ref_se)
    f = PBPTFollower(cell, G)
    p_d = p + [0.002, -0.001, 0.0005, 0.01, 0.0, -0.005]
    p_d_next = p_d + [0.0006, 0, 0, 0.001, 0, 0]
    c1 = f.step(q, T_ref_se, p, p_d, p_d_next)
    p_b = p + [0.0005, 0.0, 0.0, 0.0, 0.0, 0.0]
    T_b = T_from_pose(p_b)
    c2 = f.step(q, T_b, p_b, p_d, p_d_next)
    J_fd = fd_jacobian(lambda qq: pose_from_T(T_ref_sb @ arm_fk(cell.arm, cell.head, qq)), q)
    e1, e2 = p_d - p, p_d - p_b
    Ji = np.linalg.inv(J_fd)
    np.testing.assert_allclose(
        c1.u, G.k_s1 * Ji @ (G.lam * e1) + Ji @ (G.k_s2 * e1 + (p_d_next - p_d)), atol=1e-6
    )
    J_b = J_w(cell, q, T_b[:3, :3], p_b)
    Jbi = np.linalg.inv(J_b)
    np.testing.assert_allclose(
        c2.u,
        G.k_s1 * Jbi @ (G.lam * e2 + e2 - e1) + Jbi @ (G.k_s2 * e2 + (p_d_next - p_d)),
        atol=1e-9,
    )
    assert not c1.damped and not c2.damped


def test_pblf_never_emits_nan_at_a_singularity(cell: Cell) -> None:
    """At the wrist singularity (J5 = 0) the damped inverse keeps the command finite, and says so."""
    q = np.array(cell.arm.home_q)
    q[4] = 0.0
    T = arm_fk(cell.arm, cell.head, q)
    p = pose_from_T(T)
    c = PBPTFollower(cell, G).step(q, T, p, p + 0.001, p + 0.001)
    assert c.damped and np.all(np.isfinite(c.u))
