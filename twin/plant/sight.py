"""Lines of sight decided from the cell's convex pieces where the geometry is certain.

The sensor asks, every exposure, whether anything lies on some forty segments from the two
cameras to the reflectors (``Plant.lines_blocked``). pybullet answers by casting each segment
against every body whose bounding box it crosses, by GJK against the links' convex hulls; that was
a fifth of a sample's instructions on the semicircle, most of it spent on links whose boxes a
segment crosses without coming near the link. Here each segment is first clipped against the face
planes of every collision piece in its current frame (design.md §5), once pushed out by a margin
and once pulled in by it:

* a segment outside every pushed-out piece is clear: pybullet reports a hit at most 2 mm beyond
  a link's hull (its cast stops 1 mm short of a shape, and each link's hull keeps pybullet's
  1 mm margin), 1 mm beyond a fixed base's;
* a segment that enters a pulled-in *solid* piece (one whose planes are the body's exact convex
  shape: every robot link) is blocked;
* every other segment (within the margin of a surface, or near a piece that is only a bound, such
  as the mandrel's box: the mandrel is a concave mesh) goes to pybullet as before.

So the answers are pybullet's (tests/plant/test_sight.py holds them to ``ray_test`` on many
segments through and past every piece), at about a quarter of its cost, the clipping included. The pieces' frames come
from the plant's own state (the arm's chain, the cranks' angles, the placed platform, stage and
rods); the margin is far above their rounding against pybullet's. The compiled module
(``twin/plant/_sight.c``) does the clipping; where it was not built, every segment goes to
pybullet.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.native import kernel

__all__ = ["SIGHT_MARGIN_M", "Piece", "Sight", "box_planes"]

Vec = NDArray[np.float64]

_KERNEL = kernel("sight")
"""The clipping (twin/plant/_sight.c); where it was not built or ``AFP_TWIN_REFERENCE`` chooses
the reference, pybullet decides every line of sight alone (twin.native)."""
SIGHT_MARGIN_M = 0.003
"""How far outside every piece a segment must pass to be clear, and how deep into a solid piece
to be blocked, without asking pybullet [m]: above the 2 mm within which pybullet reports a hit
beyond a link's hull (tests/plant/test_sight.py: none at 2.5 mm, many at 1.5 mm)."""


class Piece(NamedTuple):
    """A convex collision piece on one of the plant's frames."""

    frame: int
    """Index of its frame in ``Sight.frames``."""
    planes: Vec
    """(k, 4) face planes (n, d) in its frame [-, m]: inside where n . x <= d."""
    sphere: Vec
    """(4,) a sphere holding it in its frame: centre (3) [m], radius [m]."""
    solid: bool
    """The planes are the body's exact convex shape (else only a bound around a body)."""


def box_planes(lo: Vec, hi: Vec) -> tuple[Vec, Vec]:
    """The face planes (6, 4) and bounding sphere (4,) of the box [lo, hi] (3,) [m]."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    eye = np.eye(3)
    planes = np.vstack([np.column_stack([eye, hi]), np.column_stack([-eye, -lo])])
    centre = 0.5 * (lo + hi)
    return planes, np.array([*centre, 0.5 * float(np.linalg.norm(hi - lo))])


class Sight:
    """The pieces of a cell's bodies and their current frames; ``classify`` sorts segments."""

    def __init__(self, pieces: Sequence[Piece], n_frames: int, margin_m: float = SIGHT_MARGIN_M):
        if _KERNEL.compiled is None:  # pragma: no cover - the plant builds one only where built
            raise RuntimeError(f"{_KERNEL.spec.module} was not built: {_KERNEL.why}")
        self.frames: Vec = np.zeros((n_frames, 12))
        """(f, 12) the top three rows of each frame's T_pb_frame; the owner keeps them current."""
        self.margin_m = margin_m
        rows, first = [], 0
        for p in pieces:
            if not 0 <= p.frame < n_frames:
                raise ValueError(f"piece on frame {p.frame}: there are {n_frames}")
            rows.append([p.frame, first, len(p.planes), float(p.solid), *np.asarray(p.sphere)])
            first += len(p.planes)
        self._planes = np.ascontiguousarray(np.vstack([p.planes for p in pieces]), dtype=float)
        self._pieces = np.ascontiguousarray(np.array(rows, dtype=float).reshape(-1, 8))
        self._grow(128)  # the sensor's two cameras' segments to 58 reflectors fit

    @staticmethod
    def compiled() -> bool:
        """Whether the compiled clipping runs now (else pybullet decides every segment)."""
        return _KERNEL.module is not None

    def classify(self, a: Vec, b: Vec) -> int:
        """Sorts the segments a -> b (N, 3) [m] in F_pb (C-contiguous float64); returns u, the
        count of those left undecided. Then ``blocked[:N]`` says which the pieces block, and
        ``undecided[:u]``, ``ua[:u]``, ``ub[:u]`` are the others' indices and ends (the buffers
        are reused by the next call)."""
        n = len(a)
        if n > len(self.blocked):
            self._grow(n)
        u: int = self._module().classify(
            self._planes, self._pieces, self.frames, a, b, n, self.margin_m,
            self.blocked, self.undecided, self.ua, self.ub,
        )  # fmt: skip
        return u

    @staticmethod
    def _module() -> ModuleType:
        """The compiled module (the callers ask only where it runs)."""
        m = _KERNEL.module
        if m is None:
            raise RuntimeError("the compiled lines of sight do not run here: pybullet decides")
        return m

    def _grow(self, n: int) -> None:
        self.blocked: NDArray[np.bool_] = np.zeros(n, bool)
        """(capacity,) the last ``classify``'s verdicts: blocked by a piece."""
        self.undecided: NDArray[np.int64] = np.zeros(n, np.int64)
        """(capacity,) the last ``classify``'s undecided segments' indices (the first u)."""
        self.ua: Vec = np.zeros((n, 3))
        """(capacity, 3) their start points [m] (the first u rows)."""
        self.ub: Vec = np.zeros((n, 3))
        """(capacity, 3) their end points [m] (the first u rows)."""

    @staticmethod
    def turned(origins: Vec, q: Vec, axis: int, out: Vec) -> None:
        """out[i] := origins[i] Rot(e_axis, q[i]): (c, 12) frames' rows, c angles [rad]."""
        Sight._module().turned(origins, q, axis, len(q), out)

    @staticmethod
    def posed(pq: Vec, out: Vec) -> None:
        """out[i] := the rows of the pose pq[i] (position [m], quaternion x y z w): (c, 7) -> (c, 12)."""
        Sight._module().posed(pq, len(pq), out)
