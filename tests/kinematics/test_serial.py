"""twin/serial_kinematics.py: FK and Jacobian against finite differences and pybullet; IK."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

import numpy as np
import pybullet
import pytest

from twin.kinematics import serial
from twin.kinematics.serial import arm_fk, arm_ik, arm_jacobian, check_joint_limits, manipulability
from twin.model.cell import Cell
from twin.model.errors import JointLimitError, WorkspaceError
from twin.model.frames import R_to_rotvec, rotvec_to_R, se3
from twin.native import kernel
from twin.plant.plant import Plant


def _random_q(cell: Cell, rng: np.random.Generator) -> np.ndarray:
    lo, hi = cell.arm.lower, cell.arm.upper
    return rng.uniform(np.maximum(lo, -2.0), np.minimum(hi, 2.0))


def test_jacobian_matches_finite_differences(cell: Cell) -> None:
    """Each Jacobian column equals the central difference of the tip's position and rotation."""
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(20):
        q = _random_q(cell, rng)
        J = arm_jacobian(cell.arm, cell.head, q)
        T0 = arm_fk(cell.arm, cell.head, q)
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            Tp = arm_fk(cell.arm, cell.head, q + dq)
            Tm = arm_fk(cell.arm, cell.head, q - dq)
            v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            w = (
                R_to_rotvec(Tp[:3, :3] @ T0[:3, :3].T) - R_to_rotvec(Tm[:3, :3] @ T0[:3, :3].T)
            ) / (2 * h)
            np.testing.assert_allclose(J[:3, i], v, atol=1e-7)
            np.testing.assert_allclose(J[3:, i], w, atol=1e-7)


def test_fk_and_jacobian_match_pybullet(plant: Plant, cell: Cell) -> None:
    """Our FK and Jacobian of the head tip equal pybullet's over seeded random configurations."""
    rng = np.random.default_rng(2)
    cid = plant._cid
    R_pb_sb = cell.T_pb_sb[:3, :3]
    for _ in range(20):
        q = _random_q(cell, rng)
        for i in range(6):
            pybullet.resetJointState(plant.arm, i, float(q[i]), 0.0, physicsClientId=cid)
        T_model = cell.T_pb_sb @ arm_fk(cell.arm, cell.head, q)
        # pybullet's link poses are rounded to ~1e-7 (single precision): compare at 1e-6.
        np.testing.assert_allclose(plant.tip_link_T(), T_model, atol=1e-6)
        lin, ang = pybullet.calculateJacobian(
            plant.arm,
            plant._arm_tip_link,
            [0, 0, 0],
            q.tolist(),
            [0.0] * 6,
            [0.0] * 6,
            physicsClientId=cid,
        )
        J_pb = np.vstack([np.array(lin), np.array(ang)])
        J = arm_jacobian(cell.arm, cell.head, q)
        # pybullet gives a fixed-base arm's Jacobian in the base frame (here F_sb), not in world:
        # with F_sb turned by pi about z, a world-frame comparison would flip x and y.
        np.testing.assert_allclose(J_pb, J, atol=1e-7)
        assert not np.allclose(R_pb_sb @ J[:3], J[:3])


def test_ik_round_trip_from_nearby_guess(cell: Cell) -> None:
    """IK from a perturbed guess returns a configuration whose FK is the target."""
    rng = np.random.default_rng(3)
    q_home = np.array(cell.arm.home_q)
    for _ in range(10):
        q = q_home + rng.normal(0, 0.2, 6)
        T = arm_fk(cell.arm, cell.head, q)
        res = arm_ik(cell.arm, cell.head, T, q + rng.normal(0, 0.05, 6))
        np.testing.assert_allclose(arm_fk(cell.arm, cell.head, res.q), T, atol=1e-8)
        assert res.manipulability > 0


def test_ik_out_of_reach_raises_workspace_error(cell: Cell) -> None:
    """A target 3 m away raises WorkspaceError, never NaN."""
    T = se3(np.eye(3), [3.0, 0.0, 0.5])
    with pytest.raises(WorkspaceError, match="out of the arm's reach"):
        arm_ik(cell.arm, cell.head, T, cell.arm.home_q)


def test_joint_limit_error_names_the_joint(cell: Cell) -> None:
    """A configuration past J5's range raises JointLimitError naming J5 and its range."""
    q = np.array(cell.arm.home_q)
    q[4] = np.radians(150)
    with pytest.raises(JointLimitError, match=r"J5: 150\.00 deg .*\[-140\.0, 140\.0\]"):
        check_joint_limits(cell.arm, q)


def test_manipulability_vanishes_at_wrist_singularity(cell: Cell) -> None:
    """With J5 = 0 (J4 and J6 aligned) the Jacobian loses rank; at home it is well conditioned."""
    q = np.array(cell.arm.home_q)
    assert manipulability(arm_jacobian(cell.arm, cell.head, q)) > 0.05
    q[4] = 0.0
    J = arm_jacobian(cell.arm, cell.head, q)
    assert manipulability(J) < 1e-6  # sqrt(det) of a rank-5 matrix: rounding leaves ~1e-9
    assert np.linalg.svd(J, compute_uv=False)[-1] < 1e-12


def test_a_joint_about_a_tilted_axis_composes_as_the_rotation_about_it(cell: Cell) -> None:
    """An arm whose J2 turns about a tilted axis: FK is the product of every joint's origin and
    its rotation about its axis (scipy's), and the Jacobian still matches finite differences."""
    from dataclasses import replace

    from scipy.spatial.transform import Rotation

    joints = list(cell.arm.joints)
    joints[1] = replace(joints[1], axis=(0.0, 0.6, 0.8))
    arm = replace(cell.arm, joints=tuple(joints))
    q = np.array([0.3, -0.4, 0.2, 0.5, -0.6, 0.7])
    T = np.eye(4)
    for j, qi in zip(arm.joints, q, strict=True):
        R = np.eye(4)
        R[:3, :3] = Rotation.from_rotvec(np.asarray(j.axis) * qi).as_matrix()
        T = T @ j.T_parent_joint @ R
    np.testing.assert_allclose(arm_fk(arm, cell.head, q), T @ cell.head.T_l6_se, atol=1e-12)
    J = arm_jacobian(arm, cell.head, q)
    h = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        Tp, Tm = arm_fk(arm, cell.head, q + dq), arm_fk(arm, cell.head, q - dq)
        np.testing.assert_allclose((Tp[:3, 3] - Tm[:3, 3]) / (2 * h), J[:3, i], atol=1e-6)
        w = R_to_rotvec(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
        np.testing.assert_allclose(w, J[3:, i], atol=1e-6)


@pytest.mark.skipif(kernel("serial").compiled is None, reason="the compiled module was not built")
def test_the_compiled_chain_and_ik_are_the_python_references(cell: Cell) -> None:
    """Over 200 random configurations (and an arm with a tilted joint axis), the compiled tip
    pose, Jacobian and links' frames (from any base) are the Python ones to 1e-14, and the IK from a nearby start reaches the
    same solution (to 1e-12 rad) in the same number of iterations; an unreachable target fails in
    both with the same message."""
    import dataclasses

    rng = np.random.default_rng(9)
    arm, head = cell.arm, cell.head
    tilted = dataclasses.replace(
        arm,
        joints=(
            *arm.joints[:3],
            dataclasses.replace(arm.joints[3], axis=(0.6, 0.0, 0.8)),
            *arm.joints[4:],
        ),
    )

    def both(f: Callable[[], Any]) -> tuple[Any, Any]:
        """f with the compiled chain, then with the Python one."""
        fast = f()
        with kernel("serial").reference():
            return fast, f()

    home = np.array(arm.home_q)
    for a in (arm, tilted):
        for _ in range(100):
            q = home + rng.normal(0.0, 0.4, 6)
            (T1, J1), (T2, J2) = both(lambda a=a, q=q: serial.arm_fk_and_jacobian(a, head, q))
            np.testing.assert_allclose(T1, T2, rtol=0, atol=1e-14)
            np.testing.assert_allclose(J1, J2, rtol=0, atol=1e-14)
            np.testing.assert_allclose(*both(lambda a=a, q=q: arm_fk(a, head, q)), atol=1e-14)
            base = se3(rotvec_to_R(rng.normal(0.0, 1.0, 3)), rng.normal(0.0, 1.0, 3))

            def links(a: Any = a, q: np.ndarray = q, base: np.ndarray = base) -> np.ndarray:
                out = np.empty((6, 12))
                serial.link_frames_into(a, q, base, out)
                return out

            fast, ref = both(links)
            np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-14)
            want = np.array([base @ T for T in serial.link_frames(a, q)])[:, :3]
            np.testing.assert_allclose(fast.reshape(6, 3, 4), want, rtol=0, atol=1e-14)
    for _ in range(50):
        q = home + rng.normal(0.0, 0.2, 6)
        target = arm_fk(arm, head, q)
        start = q + rng.normal(0.0, 0.02, 6)
        r1, r2 = both(lambda t=target, s=start: arm_ik(arm, head, t, s, min_manipulability=0.0))
        np.testing.assert_allclose(r1.q, r2.q, rtol=0, atol=1e-12)
        assert r1.iterations == r2.iterations
        assert r1.manipulability == pytest.approx(r2.manipulability, rel=1e-9)
    far = se3(np.eye(3), [5.0, 0.0, 0.5])
    messages = []
    for chosen in (contextlib.nullcontext(), kernel("serial").reference()):
        with chosen, pytest.raises(WorkspaceError) as e:
            arm_ik(arm, head, far, home)
        messages.append(str(e.value))
    assert messages[0] == messages[1]
