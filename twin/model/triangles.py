"""A triangle mesh as what the run needs of it: vertex and face arrays, without trimesh.

The plant mounts a mandrel from its vertices and faces, and the placement's closest-point
queries read the same two arrays. ``Triangles`` names that need, so a ``trimesh.Trimesh`` (a
user's mesh file, the web page's mandrel) and a ``TriangleArrays`` (a built-in mandrel or robot
part, made without trimesh) serve alike. trimesh stays the library for reading files and for
booleans; a headless run of a built-in mandrel never imports it (with the scipy parts it loads,
over half a second of start-up).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["Triangles", "TriangleArrays"]


class Triangles(Protocol):
    """Anything with a triangle mesh's two arrays (``trimesh.Trimesh`` is one)."""

    @property
    def vertices(self) -> Any:
        """(V, 3) vertex positions [m]."""

    @property
    def faces(self) -> Any:
        """(F, 3) vertex indices of each triangle, counter-clockwise seen from outside."""


@dataclass(frozen=True, eq=False)
class TriangleArrays:
    """A triangle mesh held as two arrays (compared by identity, as a mesh object is)."""

    vertices: NDArray[np.float64]
    """(V, 3) vertex positions [m]."""
    faces: NDArray[np.int64]
    """(F, 3) vertex indices of each triangle, counter-clockwise seen from outside."""

    def __post_init__(self) -> None:
        v = np.array(self.vertices, dtype=float).reshape(-1, 3)  # own copies, made read-only
        f = np.array(self.faces, dtype=np.int64).reshape(-1, 3)
        v.flags.writeable = False
        f.flags.writeable = False
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
