"""The true cell's poses: every frame of design.md §2, and every visible part's for a viewer.

Truth in double precision (design.md §5): pybullet's link poses come back rounded to about 1e-7
(single precision), so the truth is composed in numpy: the head tip is the true T_pb_sb times the
true arm's FK at the joint angles, and T_pb_ref = T_pb_pe Rz(theta)^T with the stage joint's
angle. pybullet's own link poses (``stage_link_T``, ``tip_link_T``) serve as cross-checks. The
metrics and a viewer read the truth; nothing on the control path does (design.md §4).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.kinematics.serial import arm_fk
from twin.model.cell_frames import T_pe_ref
from twin.model.frames import R_from_quat_xyzw, se3
from twin.plant.bullet import pybullet
from twin.plant.joint_motion import JointMotion

__all__ = ["TruthFrames", "PartPoses", "Truth"]

Vec = NDArray[np.float64]


class TruthFrames(NamedTuple):
    """Ground-truth poses of every frame of design.md §2, in F_pb (4, 4) each."""

    T_pb_ps: Vec
    """Photogrammetry sensor."""
    T_pb_sb: Vec
    """Serial base (true, with its calibration error)."""
    T_pb_pe: Vec
    """Platform centre."""
    T_pb_ref: Vec
    """Reference frame on the rotary stage."""
    T_pb_se: Vec
    """Head tip."""


class PartPoses(NamedTuple):
    """World poses (4, 4) in F_pb of every visible part, for a viewer (the web twin's scene)."""

    arm_base: Vec
    """(4, 4) the arm's base (true)."""
    arm_links: Vec
    """(7, 4, 4) arm links 1 to 6, then the head (link frames, as in the URDF)."""
    cranks: Vec
    """(6, 4, 4) the leader's cranks."""
    rods: Vec
    """(6, 4, 4) the leader's rods (z along the rod, from crank tip to platform joint)."""
    platform: Vec
    """(4, 4) the platform, F_pe."""
    stage: Vec
    """(4, 4) the stage, F_ref."""


class Truth(JointMotion):
    """The plant's true poses, read at the last step (a base of ``Plant``)."""

    _tip_cache: tuple[Vec, Vec] | None
    """(arm reading, T_pb_se) of the last query (None at first: the plant's construction)."""

    def _link_T(self, body: int, link: int) -> Vec:
        self._ensure_placed()
        s = pybullet.getLinkState(
            body, link, computeForwardKinematics=True, physicsClientId=self._cid
        )
        return se3(R_from_quat_xyzw(s[5]), s[4])

    def T_pb_pe(self) -> Vec:
        """True platform pose (4, 4) in F_pb."""
        return self._T_pb_pe.copy()

    def T_pb_ref(self) -> Vec:
        """True F_ref pose (4, 4) in F_pb: Eq. 17, T_pb_ref = T_pb_pe Rz(theta)^T.

        Composed here in double precision; pybullet's own stage link pose (``stage_link_T``) agrees
        to ~1e-7, the precision of its link states, see tests/test_plant.py.
        """
        return self._T_pb_pe @ T_pe_ref(self.stage_theta())

    def stage_link_T(self) -> Vec:
        """pybullet's own pose (4, 4) of the stage link (a cross-check of ``T_pb_ref``)."""
        self._ensure_placed()
        return self._link_T(self.platform, self._stage_joint)

    def T_pb_se(self) -> Vec:
        """True head tip pose (4, 4) in F_pb: the true cell's FK at pybullet's joint angles.

        pybullet's joint positions are doubles, but its link poses come back rounded to about
        1e-7 (single precision); composing the true kinematics here keeps the truth exact.
        ``tip_link_T`` is pybullet's own answer, and the tests hold the two together.
        """
        if self._arm_read is None:
            self.arm_q()
        q = self._arm_read
        assert q is not None  # read just now
        cached = self._tip_cache
        # The same reading (one per physics state, ``_forget_joints``): the same tip.
        if cached is not None and cached[0] is q:
            return cached[1].copy()
        T = self.cell.T_pb_sb @ arm_fk(self.cell.arm, self.cell.head, q)
        self._tip_cache = (q, T)
        return T.copy()

    def tip_link_T(self) -> Vec:
        """pybullet's own pose (4, 4) of the tip link (a cross-check of ``T_pb_se``)."""
        return self._link_T(self.arm, self._arm_tip_link)

    def truth(self) -> TruthFrames:
        """Ground-truth poses of every design.md §2 frame."""
        return TruthFrames(
            self.cell.sensor.T_pb_ps.copy(),
            self.cell.T_pb_sb.copy(),
            self.T_pb_pe(),
            self.T_pb_ref(),
            self.T_pb_se(),
        )

    def part_poses(self) -> PartPoses:
        """World poses of every visible part (true), for a viewer."""
        c = self._cid
        self._ensure_placed()

        def stack(states: list[tuple[object, ...]]) -> Vec:
            return np.array([se3(R_from_quat_xyzw(st[5]), st[4]) for st in states])  # type: ignore[arg-type]

        links = pybullet.getLinkStates(
            self.arm, list(range(7)), computeForwardKinematics=True, physicsClientId=c
        )
        cranks = pybullet.getLinkStates(
            self.rss_base, self._crank_joints, computeForwardKinematics=True, physicsClientId=c
        )
        rods = []
        for rod in self.rods:
            p, q = pybullet.getBasePositionAndOrientation(rod, physicsClientId=c)
            rods.append(se3(R_from_quat_xyzw(q), p))
        return PartPoses(
            self.cell.T_pb_sb.copy(),
            stack(links),
            stack(cranks),
            np.array(rods),
            self.T_pb_pe(),
            self.T_pb_ref(),
        )
