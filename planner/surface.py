"""The mandrel's surface as a query: exact closest points, signed distances and normals on a mesh.

``Surface(mesh).closest(points)`` returns, for each query point, the nearest point of the triangle
mesh (exact, not a vertex or a sampled approximation), the face it lies on, the signed distance
(positive outside the part, negative inside) and the face's outward normal. Placement metrics and
ply offsets (design.md §10, §8) both stand on it.

How it stays exact and fast: the mesh's triangles are first split, without changing the surface,
until no edge is longer than ``max_edge_m`` (meshes made of long thin triangles, as CAD exports of
prisms are, would otherwise make every face a candidate). The compiled search (planner/_surface.c)
lists each face in the cells of a uniform grid that its bounding box touches and visits rings of
cells around a query point until the nearest unvisited cell lies farther than the best face found.
Its numpy reference, which runs where the module was not built, bounds the distance by the faces
of the nearest few centroids of a k-d tree, and only faces whose centroid lies within that bound +
r (r the largest distance from a face's centroid to its corners) can hold a closer point. Either
way the candidates get the exact point-triangle closest point (the seven Voronoi regions of a
triangle).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.model.errors import MeshError
from twin.model.identity_cache import IdentityCache
from twin.native import kernel

if TYPE_CHECKING:
    from planner.triangles import Triangles

__all__ = ["Surface", "Closest", "closest_on_triangles", "surface_of"]

Vec = NDArray[np.float64]
MAX_EDGE_M = 0.03
"""Longest edge of the query mesh [m] (the surface is unchanged; only the candidate search uses it)."""
_FIRST_GUESS = 4
"""Faces of the nearest centroids whose distance bounds a query's search radius."""
_CHUNK = 200_000
"""Point-triangle pairs evaluated per numpy batch (bounds the memory of one batch)."""
_TIE_M = 1e-12
"""Faces whose distance is within this of the least [m] are tied: together they decide the side."""
_CELL_OF_FACE = 1 / 3
"""The compiled search's cell size over the median face's bounding box [-] (measured on the
built-in mandrels: a third lists each face in about four cells and visits the fewest)."""
_CELLS_PER_FACE = 2
"""The compiled search's grid has at most this many cells per face (its memory)."""
_LISTED_PER_FACE = 16
"""And it lists each face in at most this many cells on average: where a mesh of fine detail
would list its larger faces in hundreds of cells each, the cells are made larger."""
_KERNEL = kernel("surface")
"""The search ``Surface.closest`` runs: the compiled grid search (planner/_surface.c) or, where it
was not built or ``AFP_TWIN_REFERENCE`` chooses it, the numpy reference of this file
(twin.native). The two give the same distances, faces and points to rounding
(tests/planner/test_surface.py)."""


class Closest(NamedTuple):
    """The surface's answer for N query points."""

    points: Vec
    """(N, 3) nearest points of the surface [m]."""
    distance: Vec
    """(N,) signed distance [m]: positive outside the part, negative inside."""
    normal: Vec
    """(N, 3) outward unit normal of the face each nearest point lies on."""
    face: NDArray[np.int_]
    """(N,) that face's index in the query mesh."""


def closest_on_triangles(p: Vec, a: Vec, b: Vec, c: Vec) -> Vec:
    """(M, 3) the closest point of each triangle (a, b, c) to the point p (rows paired) [m].

    The point's projection is sorted into the triangle's Voronoi regions: a corner, an edge or the
    face itself, and the closest point is taken in that region (C. Ericson's formulation).
    """
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    out = np.empty_like(p)
    done = np.zeros(len(p), bool)

    def take(mask: NDArray[np.bool_], value: Vec) -> None:
        m = mask & ~done
        out[m] = value[m]
        done[m] = True

    take((d1 <= 0) & (d2 <= 0), a)  # corner a
    take((d3 >= 0) & (d4 <= d3), b)  # corner b
    take((d6 >= 0) & (d5 <= d6), c)  # corner c
    with np.errstate(divide="ignore", invalid="ignore"):
        v = d1 / (d1 - d3)
        take((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + v[:, None] * ab)  # edge ab
        w = d2 / (d2 - d6)
        take((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + w[:, None] * ac)  # edge ac
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        take((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + w[:, None] * (c - b))  # edge bc
        denom = 1.0 / (va + vb + vc)
        v, w = vb * denom, vc * denom
    inside = a + v[:, None] * ab + w[:, None] * ac  # the face itself
    rest = ~done
    out[rest] = inside[rest]
    return out


def _split_long_edges(tri: Vec, max_edge: float) -> Vec:
    """(F', 3, 3) the triangles (F, 3, 3), each halved across its longest edge until no edge is
    longer than max_edge: the same surface, with children of the same orientation. Halving only
    the longest edge keeps a long thin face (a CAD prism's side) to a few dozen children, where
    halving every edge would make thousands of slivers."""
    done = []
    while len(tri):
        e = np.stack(
            [
                np.linalg.norm(tri[:, 1] - tri[:, 0], axis=1),
                np.linalg.norm(tri[:, 2] - tri[:, 1], axis=1),
                np.linalg.norm(tri[:, 0] - tri[:, 2], axis=1),
            ],
            axis=1,
        )
        longest = np.argmax(e, axis=1)
        big = e[np.arange(len(tri)), longest] > max_edge
        done.append(tri[~big])
        tri, k = tri[big], longest[big]
        # Rotate each triangle so its longest edge is (0, 1), then split that edge at its middle.
        idx = (np.arange(3)[None, :] + k[:, None]) % 3
        t = np.take_along_axis(tri, idx[:, :, None], axis=1)
        mid = 0.5 * (t[:, 0] + t[:, 1])
        tri = np.concatenate(
            [np.stack([t[:, 0], mid, t[:, 2]], 1), np.stack([mid, t[:, 1], t[:, 2]], 1)]
        )
    return np.concatenate(done)


class _Grid(NamedTuple):
    """The compiled search's cells: a uniform grid listing each face in every cell its bounding
    box touches (planner/_surface.c)."""

    origin_h: Vec
    """(4,) the grid's lower corner [m] and its cell size [m]."""
    dims: NDArray[np.int64]
    """(3,) cells per axis."""
    start: NDArray[np.int64]
    """(cells + 1,) where each cell's faces begin in ``faces`` (cells in C order of x, y, z)."""
    faces: NDArray[np.int64]
    """The faces of each cell in turn, in increasing order within a cell."""

    @staticmethod
    def of(lo: Vec, hi: Vec) -> _Grid:
        """The grid of faces with bounding boxes lo, hi (F, 3) [m]: cells a third of the median
        face's box, coarsened until the grid's size is within _CELLS_PER_FACE and
        _LISTED_PER_FACE."""
        origin = lo.min(axis=0)
        span = hi.max(axis=0) - origin
        h = float(np.median((hi - lo).max(axis=1))) * _CELL_OF_FACE
        if not h > 0.0:
            h = float(span.max()) / 16.0 if span.max() > 0 else 1.0
        while True:
            dims = np.floor(span / h).astype(np.int64) + 1
            c_lo = np.clip(np.floor((lo - origin) / h).astype(np.int64), 0, dims - 1)
            c_hi = np.clip(np.floor((hi - origin) / h).astype(np.int64), 0, dims - 1)
            size = c_hi - c_lo + 1
            count = np.prod(size, axis=1)
            small = int(np.prod(dims)) <= _CELLS_PER_FACE * len(lo) + 64
            if small and int(count.sum()) <= _LISTED_PER_FACE * len(lo):
                break
            h *= 1.25
        face = np.repeat(np.arange(len(lo)), count)
        # Each face's cells in turn: its k-th cell is k's digits in the bases of its box's size.
        k = np.arange(len(face)) - np.repeat(np.cumsum(count) - count, count)
        sz = size[face]
        z = k % sz[:, 2]
        y = (k // sz[:, 2]) % sz[:, 1]
        x = k // (sz[:, 2] * sz[:, 1])
        c = c_lo[face]
        cell = ((c[:, 0] + x) * dims[1] + (c[:, 1] + y)) * dims[2] + (c[:, 2] + z)
        order = np.argsort(cell, kind="stable")  # faces stay in increasing order within a cell
        start = np.zeros(int(np.prod(dims)) + 1, np.int64)
        np.cumsum(np.bincount(cell, minlength=len(start) - 1), out=start[1:])
        return _Grid(
            np.append(origin, h).astype(float), dims, start, np.ascontiguousarray(face[order])
        )


class Surface:
    """A mandrel's surface in F_ref [m], ready for closest-point queries."""

    def __init__(self, mesh: Triangles, max_edge_m: float = MAX_EDGE_M) -> None:
        if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
            raise MeshError("surface: the mesh has no faces")
        tri = _split_long_edges(
            np.asarray(mesh.vertices, float)[np.asarray(mesh.faces)], max_edge_m
        )
        self.vertices = tri.reshape(-1, 3)
        self.faces = np.arange(len(self.vertices)).reshape(-1, 3)
        self._a, self._b, self._c = tri[:, 0], tri[:, 1], tri[:, 2]
        n = np.cross(self._b - self._a, self._c - self._a)
        norm = np.linalg.norm(n, axis=1)
        keep = norm > 1e-18
        n[keep] /= norm[keep, None]
        self.face_normals = n
        """(F, 3) outward unit normals (trimesh's winding), zero for degenerate faces."""
        self._centroid = tri.mean(axis=1)
        self._reach = float(np.max(np.linalg.norm(tri - self._centroid[:, None, :], axis=2)))
        self._lo, self._hi = tri.min(axis=1), tri.max(axis=1)
        """(F, 3) each face's axis-aligned bounding box [m]."""
        self._tree: Any = None  # the reference's k-d tree of the centroids, made when first asked
        self._tri = np.ascontiguousarray(tri.reshape(-1, 9))
        self._box = np.ascontiguousarray(np.hstack([self._lo, self._hi]))
        # The compiled search's grid, made here where it runs (report.py builds the surface in a
        # thread beside the loop), else at its first compiled query.
        self._grid: _Grid | None = None
        if _KERNEL.module is not None:
            self._grid = _Grid.of(self._lo, self._hi)

    def closest(self, points: ArrayLike) -> Closest:
        """The nearest surface point to each of the (N, 3) points [m], with its signed distance.

        Of faces at exactly the same least distance the one of least index is taken."""
        p = np.asarray(points, float).reshape(-1, 3)
        if not np.isfinite(p).all():
            raise MeshError("surface: a query point is not finite (NaN or inf)")
        compiled = _KERNEL.module
        if compiled is None or len(p) == 0:
            return self.closest_reference(p)
        if self._grid is None:
            self._grid = _Grid.of(self._lo, self._hi)
        g = self._grid
        q = np.empty((len(p), 3))
        d = np.empty(len(p))
        face = np.empty(len(p), np.int64)
        stamp = np.full(len(self._box), -1, np.int64)
        compiled.closest(
            np.ascontiguousarray(p), len(p), len(self._box), self._tri, self._box,
            self.face_normals, g.origin_h, g.dims, g.start, len(g.start) - 1, g.faces,
            len(g.faces), _TIE_M, stamp, q, d, face,
        )  # fmt: skip
        return Closest(q, d, self.face_normals[face], face)

    def closest_reference(self, points: ArrayLike) -> Closest:
        """``closest`` in numpy, the reference of the compiled search (and where it was not
        built): the candidates are bounded with a k-d tree of the faces' centroids."""
        p = np.asarray(points, float).reshape(-1, 3)
        if self._tree is None:
            # scipy.spatial is imported here, not with the module: it costs a third of a second
            # of a headless run, which the compiled search spares.
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self._centroid)
        # An upper bound on each point's distance: its distance to the faces of the nearest few
        # centroids. Any face nearer than that has its centroid within the bound + the reach.
        k = min(_FIRST_GUESS, len(self._a))
        _, near = self._tree.query(p, k=k)
        near = np.asarray(near, int).reshape(len(p), k)
        o = np.repeat(np.arange(len(p)), k)
        fc = near.reshape(-1)
        q0 = closest_on_triangles(p[o], self._a[fc], self._b[fc], self._c[fc])
        bound = np.linalg.norm(q0 - p[o], axis=1).reshape(len(p), k).min(axis=1)
        cand = self._tree.query_ball_point(p, bound + self._reach + _TIE_M)
        sizes = np.fromiter((len(c) for c in cand), int, len(cand))
        owner = np.repeat(np.arange(len(p)), sizes)
        faces = (
            np.concatenate([np.asarray(c, int) for c in cand]) if len(cand) else np.zeros(0, int)
        )
        # The ball used the largest reach; a face whose own bounding box lies beyond the bound
        # cannot hold a nearer point (nor one that ties with the nearest).
        po = p[owner]
        out = np.maximum(self._lo[faces] - po, 0.0) + np.maximum(po - self._hi[faces], 0.0)
        keep = np.einsum("ij,ij->i", out, out) <= (bound[owner] + _TIE_M) ** 2
        owner, faces = owner[keep], faces[keep]
        d = np.empty(len(faces))
        side = np.empty(len(faces))
        q = np.empty((len(faces), 3))
        for lo in range(0, len(faces), _CHUNK):
            sl = slice(lo, lo + _CHUNK)
            o, fc = owner[sl], faces[sl]
            q[sl] = closest_on_triangles(p[o], self._a[fc], self._b[fc], self._c[fc])
            diff = p[o] - q[sl]
            d[sl] = np.linalg.norm(diff, axis=1)
            side[sl] = np.einsum("ij,ij->i", diff, self.face_normals[fc])
        # The nearest candidate per point (candidates of one point are contiguous), the least
        # face index among exact ties.
        order = np.lexsort((faces, d, owner))
        first = np.ones(len(order), bool)
        first[1:] = owner[order][1:] != owner[order][:-1]
        pick = order[first]
        best_d = d[pick]
        best_pt = q[pick]
        best_f = faces[pick]
        # Inside or outside: on a corner or an edge several faces share the nearest point, and one
        # face's side can be wrong where the surface folds; the sum over the faces that tie says.
        tied = d <= best_d[owner] + _TIE_M
        sides = np.bincount(owner[tied], weights=side[tied], minlength=len(p))
        sign = np.where(sides < 0, -1.0, 1.0)
        n = self.face_normals[best_f]
        return Closest(best_pt, sign * best_d, n, best_f)


_SURFACES: IdentityCache[Surface] = IdentityCache(kept=4)


def surface_of(mesh: Triangles) -> Surface:
    """The Surface of a mesh, built once per mesh object (the few most recent are kept)."""
    return _SURFACES.get(Surface, mesh)
