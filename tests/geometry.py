"""Test oracle: exact point-to-triangle distances worked out apart from planner/surface.py.

planner/surface.py finds a triangle's closest point by sorting the query point into one of seven
Voronoi regions (three vertices, three edges, the face) from dot products. This oracle takes no
such decision. The closest point of a triangle is either the point's orthogonal projection onto
the triangle's plane, when that projection falls inside the triangle, or else a point of its
boundary; so it takes the nearest of at most four candidates: the projection (kept only when its
barycentric coordinates, got from signed sub-triangle areas, are all >= 0) and the nearest point of
each of the three edges as segments (the vertices are those segments' ends). A projection that
rounding puts just outside costs nothing: an edge candidate is then within rounding of it.
"""

from __future__ import annotations

import numpy as np

_CHUNK = 200_000
"""Point-triangle pairs worked per batch (a few of (pairs, 3) float arrays in memory)."""


def _segment_points(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3) nearest point to p of each segment a-b (a point when a == b)."""
    ab = b - a
    length2 = np.einsum("...i,...i->...", ab, ab)
    along = np.einsum("...i,...i->...", p - a, ab)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(length2 > 0.0, along / length2, 0.0)
    return a + np.clip(t, 0.0, 1.0)[..., None] * ab


def closest_points(p: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nearest point of each triangle and its distance [m] to p, for points p (..., 3) and
    triangles tri (..., 3, 3) broadcast against each other: (..., 3) points, (...) distances."""
    p = np.asarray(p, dtype=float)
    a, b, c = tri[..., 0, :], tri[..., 1, :], tri[..., 2, :]
    n = np.cross(b - a, c - a)
    n2 = np.einsum("...i,...i->...", n, n)  # (twice the area) squared; 0 for a degenerate face
    with np.errstate(divide="ignore", invalid="ignore"):
        height = np.einsum("...i,...i->...", p - a, n) / n2
        foot = p - height[..., None] * n

        def share(u: np.ndarray, v: np.ndarray) -> np.ndarray:
            """Signed area of (foot, u, v) over the triangle's: a barycentric coordinate."""
            return np.einsum("...i,...i->...", np.cross(u - foot, v - foot), n) / n2

        inside = (n2 > 0.0) & (share(b, c) >= 0.0) & (share(c, a) >= 0.0) & (share(a, b) >= 0.0)
    best = np.where(inside[..., None], foot, np.inf)
    best_d = np.where(inside, np.linalg.norm(foot - p, axis=-1), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        q = _segment_points(p, u, v)
        d = np.linalg.norm(q - p, axis=-1)
        nearer = d < best_d
        best = np.where(nearer[..., None], q, best)
        best_d = np.where(nearer, d, best_d)
    return best, best_d


def distance_to_mesh(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unsigned distance [m] from each point (N, 3) to a triangle soup (M, 3, 3): the least over
    every triangle, no search structure."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    triangles = np.asarray(triangles, dtype=float)
    step = max(1, _CHUNK // max(1, len(triangles)))
    out = np.empty(len(points))
    for i in range(0, len(points), step):
        block = points[i : i + step, None, :]
        out[i : i + step] = closest_points(block, triangles[None])[1].min(axis=1)
    return out
