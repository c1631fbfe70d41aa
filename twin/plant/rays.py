"""Rays through the true cell: pybullet's batched ray test and the sensor's lines of sight.

``ray_test`` casts segments against every body (``rayTestBatch``, in chunks under its batch
limit). ``lines_blocked``, what the sensor asks of some forty segments a sample, first lets the
collision pieces decide what their geometry can (twin/plant/sight.py, compiled in
twin/plant/_sight.c) and leaves only the rest to pybullet (design.md §5). The pieces' frames come
from the plant's own state: the arm's chain, the cranks' angles, the placed platform, stage and
rods.
"""

from __future__ import annotations

from operator import itemgetter
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.kinematics.serial import link_frames_into
from twin.model.cell import nominal_cell
from twin.model.errors import PlantError
from twin.model.triangles import Triangles
from twin.plant.bullet import pybullet
from twin.plant.description import (
    Hull,
    PartInfo,
    collision_hulls,
    collision_stems,
    crank_joint_frames,
)
from twin.plant.joint_motion import JointMotion
from twin.plant.sight import Piece, Sight, box_planes

__all__ = ["RayHits", "Rays"]

Vec = NDArray[np.float64]


class RayHits:
    """Result of a batched line-of-sight query (distances and names unpacked when asked: the
    sensor asks only which rays hit, about fifty a sample)."""

    def __init__(self, raw: list[tuple[Any, ...]], names: dict[int, str]) -> None:
        self._raw = raw
        self._names = names
        self._ids = np.fromiter(map(itemgetter(0), raw), np.int64, len(raw))
        self.hit: NDArray[np.bool_] = self._ids >= 0
        """(N,) True where something lies on the segment."""

    @property
    def fraction(self) -> Vec:
        """(N,) hit distance as a fraction of the segment (1 where nothing was hit)."""
        return np.array([r[2] if r[0] >= 0 else 1.0 for r in self._raw], float)

    @property
    def body(self) -> list[str]:
        """(N,) name of the body hit ('' where nothing)."""
        return [self._names.get(i, str(i)) if i >= 0 else "" for i in self._ids.tolist()]


# The lines of sight's frames (``Sight.frames``): the arm's base and links 1..6 (the head on
# link 6), the six cranks, the leader's base, the platform, the stage (F_ref, the mandrel's frame
# too) and the six rods.
_F_ARM, _F_CRANKS, _F_LEADER_BASE, _F_PLATFORM, _F_STAGE, _F_RODS, _N_FRAMES = (
    0,
    7,
    13,
    14,
    15,
    16,
    22,
)


class Rays(JointMotion):
    """The plant's ray tests and lines of sight (a base of ``Plant``)."""

    # Set by the plant's construction (twin/plant/plant.py).
    _names: dict[int, str]
    """Body id -> name."""
    _obstacles: set[int]
    """The obstacle boxes a study added: bodies the pieces do not know, so pybullet decides."""
    _infos: dict[str, PartInfo]
    """What the descriptions say of each part."""
    _hulls: dict[str, Hull] | None
    """The parts' collision hulls (made when first needed where not committed)."""

    def _init_sight(self) -> None:
        """The lines of sight's state before the pieces are built (twin/plant/sight.py): the
        pieces' constant frames and what moves them."""
        self._mandrel_box: Piece | None = None
        self._sight: Sight | None = None
        self._T_pb_sb_rows = np.ascontiguousarray(self.cell.T_pb_sb[:3])
        self._crank_origins = np.ascontiguousarray(
            crank_joint_frames(self.cell.leader)[:, :3].reshape(6, 12)
        )

    def _build_sight(self) -> None:
        """The lines of sight's pieces: every link's collision hulls on its frame, and a box
        around the mandrel (only a bound: the mesh may be concave); None where not compiled."""
        if not Sight.compiled():
            return
        if self._hulls is None:
            self._hulls = collision_hulls(nominal_cell())
        hulls, infos = self._hulls, self._infos

        def on(part: str, frame: int) -> list[Piece]:
            return [
                Piece(frame, hulls[st].planes, hulls[st].sphere, True)
                for st in collision_stems(infos[part])
            ]

        pieces = on("base", _F_ARM)
        for i in range(1, 7):
            pieces += on(f"link{i}", _F_ARM + i)
        pieces += on("head", _F_ARM + 6)  # fixed to link 6 at its frame
        pieces += on("rss_base", _F_LEADER_BASE)
        for i in range(6):
            pieces += on("crank", _F_CRANKS + i) + on("rod", _F_RODS + i)
        pieces += on("platform", _F_PLATFORM) + on("stage", _F_STAGE)
        if self._mandrel_box is not None:
            pieces.append(self._mandrel_box)
        sight = Sight(pieces, _N_FRAMES)
        sight.frames[_F_ARM] = self._T_pb_sb_rows.ravel()
        sight.frames[_F_LEADER_BASE] = np.eye(4)[:3].ravel()  # rss_base is loaded at F_pb
        self._sight = sight

    def _sight_mandrel(self, mesh: Triangles) -> None:
        """The pieces built again with a box around a new mandrel (mesh in F_ref [m])."""
        v = np.asarray(mesh.vertices, dtype=float)  # in F_ref, which the stage's frame is
        self._mandrel_box = Piece(_F_STAGE, *box_planes(v.min(axis=0), v.max(axis=0)), False)
        self._build_sight()

    def ray_test(self, from_pb: ArrayLike, to_pb: ArrayLike) -> RayHits:
        """Batched segment queries from_pb (N, 3) -> to_pb (N, 3) [m] against every body."""
        a = np.asarray(from_pb, dtype=float).reshape(-1, 3)
        b = np.asarray(to_pb, dtype=float).reshape(-1, 3)
        if a.shape != b.shape:
            raise PlantError(f"ray_test: from {a.shape} and to {b.shape} differ")
        self._ensure_placed()
        n = len(a)
        res: list[tuple[Any, ...]] = []
        chunk = 16000  # below pybullet's batch limit
        for k in range(0, n, chunk):
            # pybullet (built with numpy) reads float64 arrays as they are: the same rays as
            # nested lists give, without making hundreds of Python floats a sample (tested).
            res += pybullet.rayTestBatch(
                np.ascontiguousarray(a[k : k + chunk]),
                np.ascontiguousarray(b[k : k + chunk]),
                physicsClientId=self._cid,
            )
        return RayHits(res, self._names)

    def lines_blocked(self, from_pb: ArrayLike, to_pb: ArrayLike) -> NDArray[np.bool_]:
        """(N,) whether something lies on each segment from_pb (N, 3) -> to_pb (N, 3) [m] in F_pb.

        ``ray_test(from_pb, to_pb).hit``, with the segments the pieces' geometry decides (clear
        of every piece, or through a link) left out of pybullet's query (twin/plant/sight.py);
        with an obstacle in the cell, or without the compiled module, pybullet decides all.
        """
        sight = self._sight
        if sight is None or self._obstacles or not Sight.compiled():
            return self.ray_test(from_pb, to_pb).hit
        a = np.ascontiguousarray(from_pb, dtype=float).reshape(-1, 3)
        b = np.ascontiguousarray(to_pb, dtype=float).reshape(-1, 3)
        if a.shape != b.shape:
            raise PlantError(f"lines_blocked: from {a.shape} and to {b.shape} differ")
        self._ensure_placed()
        fr = sight.frames
        link_frames_into(
            self.cell.arm, self.arm_q(), self._T_pb_sb_rows, fr[_F_ARM + 1 : _F_ARM + 7]
        )
        sight.turned(self._crank_origins, self.crank_q(), 0, fr[_F_CRANKS : _F_CRANKS + 6])
        fr[_F_PLATFORM] = self._T_pb_pe[:3].ravel()
        fr[_F_STAGE] = self._T_pb_ref_placed[:3].ravel()
        sight.posed(self._rod_pq, fr[_F_RODS : _F_RODS + 6])
        u = sight.classify(a, b)
        blocked = sight.blocked[: len(a)].copy()
        if u:
            blocked[sight.undecided[:u]] = self.ray_test(sight.ua[:u], sight.ub[:u]).hit
        return blocked
