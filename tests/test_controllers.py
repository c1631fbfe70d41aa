"""One step of each control law against values computed independently in the test."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.control.gains import GAIN_PRESETS, Gains
from twin.control.leader import LeaderPD
from twin.control.nonc import NonCFollower, nonc_setpoint, sots_offsets
from twin.control.pblf import J_w, PBLFFollower, frame_increment, pose_error
from twin.kinematics.rss import rss_ik
from twin.kinematics.serial import arm_fk
from twin.model.cell import Cell
from twin.model.frames import T_from_pose, pose_from_T, rot_z, se3
from twin.sensing.observer import T_pe_ref

G = GAIN_PRESETS["sim"]


def _fd_jacobian(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Central differences of a pose-vector function (angles wrapped) w.r.t. q."""
    cols = []
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = h
        cols.append(pose_error(f(q + dq), f(q - dq)) / (2 * h))
    return np.column_stack(cols)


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


def _relative_setup(cell: Cell) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A measured relative pose at home and the fixed T_ref_sb it implies."""
    q = np.array(cell.arm.home_q)
    T_ref_sb = se3(rot_z(0.7), [-1.1, 0.3, -0.25])  # any fixed frame offset (the measurement's)
    T_ref_se = T_ref_sb @ arm_fk(cell.arm, cell.head, q)
    return q, T_ref_sb, T_ref_se


def test_j_w_is_the_derivative_of_the_relative_pose(cell: Cell) -> None:
    """Eq. 32-34: J_w equals d p_r,s / d q_s by finite differences, F_ref held still."""
    q, T_ref_sb, T_ref_se = _relative_setup(cell)
    J = J_w(cell, q, T_ref_se[:3, :3], pose_from_T(T_ref_se))
    J_fd = _fd_jacobian(lambda qq: pose_from_T(T_ref_sb @ arm_fk(cell.arm, cell.head, qq)), q)
    np.testing.assert_allclose(J, J_fd, atol=1e-6)


def test_pblf_step_is_eq_36_and_37(cell: Cell) -> None:
    """Two steps of PBPT equal k_s1 J^-1 (lambda e + e - e_prev) + J^-1 (k_s2 e + p_d(k+1) - p_d(k))."""
    q, T_ref_sb, T_ref_se = _relative_setup(cell)
    p = pose_from_T(T_ref_se)
    f = PBLFFollower(cell, G)
    p_d = p + [0.002, -0.001, 0.0005, 0.01, 0.0, -0.005]
    p_d_next = p_d + [0.0006, 0, 0, 0.001, 0, 0]
    c1 = f.step(q, T_ref_se, p, p_d, p_d_next)
    p_b = p + [0.0005, 0.0, 0.0, 0.0, 0.0, 0.0]
    T_b = T_from_pose(p_b)
    c2 = f.step(q, T_b, p_b, p_d, p_d_next)
    J_fd = _fd_jacobian(lambda qq: pose_from_T(T_ref_sb @ arm_fk(cell.arm, cell.head, qq)), q)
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
    c = PBLFFollower(cell, G).step(q, T, p, p + 0.001, p + 0.001)
    assert c.damped and np.all(np.isfinite(c.u))


def test_frame_increment_of_a_stage_turn_is_rz_minus_dtheta(cell: Cell) -> None:
    """With the platform still, a stage command of d theta turns F_ref by Rz(-d theta) (Eq. 17)."""
    lr = cell.leader
    D = frame_increment(cell, lr.home_pose, rss_ik(lr, lr.home_pose), np.zeros(6), 0.3, 0.02)
    np.testing.assert_allclose(D[:3, :3], rot_z(-0.02), atol=1e-12)
    np.testing.assert_allclose(D[:3, 3], 0.0, atol=1e-12)


def test_pblf_ff_subtracts_the_frame_motion(cell: Cell) -> None:
    """PBLF-FF's command differs from PBLF's by inv(J_w) times the relative motion D causes."""
    q, _, T_ref_se = _relative_setup(cell)
    p = pose_from_T(T_ref_se)
    D = T_pe_ref(0.0) @ np.linalg.inv(T_pe_ref(0.0)) @ se3(rot_z(-0.01), [0, 0, 0])
    a = PBLFFollower(cell, G).step(q, T_ref_se, p, p, p)
    b = PBLFFollower(cell, G, feedforward_frame=True, midpoint=False).step(q, T_ref_se, p, p, p, D)
    delta = pose_error(pose_from_T(np.linalg.inv(D) @ T_ref_se), p)
    Ji = np.linalg.inv(J_w(cell, q, T_ref_se[:3, :3], p))
    np.testing.assert_allclose(b.u - a.u, -Ji @ delta, atol=1e-12)
    # A stage turning by 0.01 rad moves a point 1 m out by 10 mm relative to F_ref.
    assert np.linalg.norm(delta[:3]) == pytest.approx(
        0.01 * np.linalg.norm(T_ref_se[:2, 3]), rel=1e-3
    )


def test_nonc_step_is_eq_52(cell: Cell) -> None:
    """u = J_rob^-1 (k_s3 e + k_s4 (e - e_prev)), e from the encoders' FK against the set-point."""
    q = np.array(cell.arm.home_q)
    T = arm_fk(cell.arm, cell.head, q)
    T_d = T @ T_from_pose([0.003, -0.002, 0.001, 0.01, -0.005, 0.002])
    f = NonCFollower(cell, G)
    c1 = f.step(q, T_d)
    c2 = f.step(q + 0.001, T_d)
    J_fd = _fd_jacobian(lambda qq: pose_from_T(arm_fk(cell.arm, cell.head, qq)), q)
    e1 = pose_error(pose_from_T(T_d), pose_from_T(T))
    np.testing.assert_allclose(c1.u, np.linalg.solve(J_fd, G.k_s3 * e1), atol=1e-6)
    e2 = pose_error(pose_from_T(T_d), pose_from_T(arm_fk(cell.arm, cell.head, q + 0.001)))
    J2 = _fd_jacobian(lambda qq: pose_from_T(arm_fk(cell.arm, cell.head, qq)), q + 0.001)
    np.testing.assert_allclose(
        c2.u, np.linalg.solve(J2, G.k_s3 * e2 + G.k_s4 * (e2 - e1)), atol=1e-6
    )


def test_nonc_setpoint_uses_the_nominal_chain(cell: Cell) -> None:
    """T_sb_se,d = inv(T_pb_sb) T_pb_pe(p_d,p) T_pe_ref(theta_d) T_ref_se(p^d)."""
    p_dp = cell.leader.home_pose
    T_ref = T_from_pose([0.1, 0.0, 0.25, 0.0, math.pi / 2, 0.0])
    T = nonc_setpoint(cell, p_dp, 0.4, T_ref)
    np.testing.assert_allclose(
        cell.T_pb_sb @ T, T_from_pose(p_dp) @ T_pe_ref(0.4) @ T_ref, atol=1e-12
    )


def test_sots_splits_the_measured_error(cell: Cell) -> None:
    """The follower's set-point moves by w_f e and the leader's by -w_l e (positions, in F_ref axes)."""
    g = Gains()
    p_dp = cell.leader.home_pose
    T_ref = T_from_pose([0.1, 0.0, 0.25, 0.0, math.pi / 2, 0.0])
    T_sb = nonc_setpoint(cell, p_dp, 0.0, T_ref)
    e = np.array([0.01, -0.02, 0.0, 0.0, 0.0, 0.0])
    off = sots_offsets(cell, g, T_sb, p_dp, 0.0, e)
    shift_pb = (cell.T_pb_sb @ off.T_sb_se_d)[:3, 3] - (cell.T_pb_sb @ T_sb)[:3, 3]
    np.testing.assert_allclose(
        shift_pb, g.sots_w_f * e[:3], atol=1e-12
    )  # F_ref = F_pb axes at theta 0
    np.testing.assert_allclose(off.p_dp[:3] - p_dp[:3], -g.sots_w_l * e[:3], atol=1e-12)
    none = sots_offsets(cell, g, T_sb, p_dp, 0.0, None)
    np.testing.assert_array_equal(none.T_sb_se_d, T_sb)
