"""Built-in mandrels: the two paper parts (design.md §8) as meshes in F_ref, seated on the chuck.

A mandrel mesh is given in F_ref [m] (z along the stage axis, z = 0 at the platform centre); its
lowest point sits on the chuck's top face at ``Cell.mandrel_seat_z_m``. The geometry is held as
exact curves (``DPrism.outline``, ``YShape.spine``) that both the mesh and the built-in courses
(``planner/courses.py``) use, so a course lies on its mandrel by construction.

* ``d_prism``: a D-shaped prism standing on the chuck: a half cylinder of radius ``radius`` about
  (-flat_offset, 0), closed by the flat side x = -flat_offset; the two edges are rounded with
  ``fillet`` so the head can follow the outline without a 90 deg jump; the whole D turned about the
  stage axis so the course starts on +x. The stage axis lies inside the D, so the azimuth of the
  outline grows monotonically around it (Eq. 19).
* ``y_shape``: a Y of tubes of radius ``tube_radius`` whose axes lie at height ``axis_z``: a trunk
  along F_ref's -y that bends smoothly (bend radius ``bend_radius``) into the right branch, a
  straight left branch from the fork, and a vertical stem from the chuck to the trunk's start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.model.cell import Cell
from twin.model.errors import MeshError
from twin.model.identity_cache import IdentityCache
from twin.model.triangles import TriangleArrays, Triangles

if TYPE_CHECKING:
    import trimesh

__all__ = [
    "Mandrel",
    "DPrism",
    "YShape",
    "OutlineSample",
    "d_prism_mesh",
    "y_shape_mesh",
    "builtin_mandrel",
    "BUILTIN_MANDRELS",
    "as_trimesh",
]

Vec = NDArray[np.float64]
SECTIONS = 96
"""Facets around curved surfaces: at a 90 mm radius the chord error is 0.05 mm."""


class Mandrel(NamedTuple):
    """A mandrel ready to mount: its name and mesh in F_ref [m]."""

    name: str
    """Built-in name or the file it came from."""
    mesh: Triangles
    """Triangle mesh in F_ref [m]: a ``trimesh.Trimesh`` from a file or a boolean, the D-prism's
    two arrays otherwise (``as_trimesh`` gives trimesh's view of either)."""


def as_trimesh(mesh: Triangles) -> trimesh.Trimesh:
    """The mesh as a ``trimesh.Trimesh`` (itself if it is one), for trimesh's own features:
    sections, booleans, file export, volume and watertightness."""
    import trimesh  # here: over half a second to import, and a headless run needs none of it

    if isinstance(mesh, trimesh.Trimesh):
        return mesh
    return trimesh.Trimesh(np.array(mesh.vertices), np.array(mesh.faces), process=False)


class OutlineSample(NamedTuple):
    """A curve sampled by arc length."""

    s: Vec
    """(N,) arc length [m]."""
    p: Vec
    """(N, 2) or (N, 3) points [m]."""
    t: Vec
    """Unit tangents, same shape as p."""
    n: Vec
    """Unit outward normals (in the plane for 2D outlines; 'right' of the spine for 3D spines)."""


def _arc(c: Vec, r: float, a0: float, a1: float, ds: float) -> tuple[Vec, Vec, Vec]:
    n = max(2, int(math.ceil(abs(a1 - a0) * r / ds)) + 1)
    a = np.linspace(a0, a1, n)
    sgn = 1.0 if a1 > a0 else -1.0
    radial = np.column_stack([np.cos(a), np.sin(a)])
    p = c + r * radial
    t = sgn * np.column_stack([-np.sin(a), np.cos(a)])
    return p, t, radial


def _line(p0: Vec, p1: Vec, ds: float, normal: Vec) -> tuple[Vec, Vec, Vec]:
    n = max(2, int(math.ceil(np.linalg.norm(p1 - p0) / ds)) + 1)
    w = np.linspace(0.0, 1.0, n)[:, None]
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    return p0 + w * (p1 - p0), np.tile(d, (n, 1)), np.tile(normal, (n, 1))


def _join(pieces: list[tuple[Vec, Vec, Vec]]) -> OutlineSample:
    ps, ts, ns = [pieces[0][0]], [pieces[0][1]], [pieces[0][2]]
    for p, t, n in pieces[1:]:
        ps.append(p[1:])  # each piece starts where the last ended
        ts.append(t[1:])
        ns.append(n[1:])
    p, t, n = np.vstack(ps), np.vstack(ts), np.vstack(ns)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    return OutlineSample(
        s,
        p,
        t / np.linalg.norm(t, axis=1, keepdims=True),
        n / np.linalg.norm(n, axis=1, keepdims=True),
    )


@dataclass(frozen=True)
class DPrism:
    """The semicircle scenario's D-shaped prism (design.md §8)."""

    radius: float = 0.09
    """Radius of the round side [m]."""
    flat_offset: float = 0.03
    """Distance of the flat side behind the stage axis [m] (keeps the axis inside the D)."""
    fillet: float = 0.02
    """Radius of the two rounded edges between the round and the flat side [m]."""
    top_z: float = 0.34
    """Height of the top face in F_ref [m] (courses run at 0.23-0.28 m)."""
    turn_deg: float | None = None
    """Turn of the whole D about the stage axis [deg]; None turns it so that the outline's start
    (where the flat side meets the round part) lies on F_ref's +x axis: the course then starts and
    ends with theta_d = 0 (mod 2 pi) and F_ref aligned with F_pe, as Table 2's errors suggest."""

    def outline(self, ds: float = 5e-4) -> OutlineSample:
        """The D's outline in the x-y plane, counter-clockwise seen from +z, by arc length.

        Starts where the flat side meets the lower fillet: lower fillet, round side, upper fillet,
        flat side back to the start (a closed curve; the last point repeats the first).
        """
        R, rf, x0 = self.radius, self.fillet, -self.flat_offset
        yf = math.sqrt((R - rf) ** 2 - rf**2)  # fillet centres at (x0 + rf, +-yf)
        phi0 = math.atan2(yf, rf)  # direction of the upper fillet centre from the D's centre
        c = np.array([x0, 0.0])
        lower, upper = np.array([x0 + rf, -yf]), np.array([x0 + rf, yf])
        o = _join(
            [
                _arc(lower, rf, -math.pi, -phi0, ds),
                _arc(c, R, -phi0, phi0, ds),
                _arc(upper, rf, phi0, math.pi, ds),
                _line(np.array([x0, yf]), np.array([x0, -yf]), ds, np.array([-1.0, 0.0])),
            ]
        )
        turn = (
            -math.atan2(o.p[0, 1], o.p[0, 0])
            if self.turn_deg is None
            else math.radians(self.turn_deg)
        )
        Rz = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
        return OutlineSample(o.s, o.p @ Rz.T, o.t @ Rz.T, o.n @ Rz.T)


@dataclass(frozen=True)
class YShape:
    """The experiment's Y-shaped tube (design.md §8, Fig. 9).

    The trunk lies along F_ref's -y, from just behind the stem (which the chuck holds at the
    stage axis) out to the fork, so the courses on it stay clear of the stage axis, where Eq. 19's
    azimuth would spin the stage. At the fork the trunk bends smoothly into the right branch
    (right of the travel direction -y, i.e. towards -x); the left branch leaves straight.
    """

    tube_radius: float = 0.03
    """Radius of trunk and branches [m]."""
    axis_z: float = 0.255
    """Height of the tube axes in F_ref [m]."""
    trunk_start_y: float = 0.03
    """Trunk start on F_ref's y axis [m]."""
    fork_y: float = -0.14
    """Fork position on F_ref's y axis [m] (the trunk runs along -y to it)."""
    bend_radius: float = 0.08
    """Bend radius of the trunk into the right branch [m] (> tube_radius)."""
    branch_angle_deg: float = 30.0
    """Angle of each branch from -y in the x-y plane [deg]."""
    branch_length: float = 0.10
    """Straight length of each branch beyond the fork (the right one beyond its bend) [m]."""
    stem_radius: float = 0.025
    """Radius of the vertical stem held by the chuck [m]."""

    def spine(self, ds: float = 5e-4) -> OutlineSample:
        """Axis of trunk + bend + right branch in F_ref (3D, z = axis_z), with n = t x z ('right')."""
        a = math.radians(self.branch_angle_deg)
        Rb = self.bend_radius
        f = np.array([0.0, self.fork_y])
        c = f + np.array([-Rb, 0.0])  # bend centre: heading -y, the trunk turns right (towards -x)
        p_end = c + Rb * np.array([math.cos(a), -math.sin(a)])
        u = np.array([-math.sin(a), -math.cos(a)])
        pieces = [
            _line(np.array([0.0, self.trunk_start_y]), f, ds, np.array([-1.0, 0.0])),
            _arc(c, Rb, 0.0, -a, ds),
            _line(p_end, p_end + self.branch_length * u, ds, np.array([u[1], -u[0]])),
        ]
        o = _join(pieces)
        z = np.full((len(o.s), 1), self.axis_z)
        p3 = np.hstack([o.p, z])
        t3 = np.hstack([o.t, np.zeros_like(z)])
        right = np.cross(t3, [0.0, 0.0, 1.0])  # horizontal, to the right of the travel direction
        return OutlineSample(o.s, p3, t3, right / np.linalg.norm(right, axis=1, keepdims=True))

    def left_branch(self) -> tuple[Vec, Vec]:
        """Start and end [m] of the straight left branch's axis."""
        a = math.radians(self.branch_angle_deg)
        p0 = np.array([0.0, self.fork_y, self.axis_z])
        return p0, p0 + (self.branch_length + self.bend_radius * a) * np.array(
            [math.sin(a), -math.cos(a), 0.0]
        )


def d_prism_mesh(cell: Cell, d: DPrism = DPrism()) -> TriangleArrays:
    """Watertight D-prism in F_ref, from the chuck's top face up to ``d.top_z``.

    The D is convex, so the caps are triangle fans round its centroid and no polygon library is
    needed; no vertex repeats, so the arrays are final as built (trimesh's merging would keep
    them as they are; tests/planner/test_mandrels.py checks it).
    """
    z0 = cell.mandrel_seat_z_m
    # 1 mm steps: the chord error is 0.001 mm on the round side and 0.006 mm on the fillets.
    o = d.outline(ds=1e-3)
    ring = o.p[:-1]  # counter-clockwise, without the repeated closing point
    n = len(ring)
    centre = ring.mean(axis=0)
    verts = np.vstack(
        [
            np.column_stack([ring, np.full(n, z0)]),
            np.column_stack([ring, np.full(n, d.top_z)]),
            [[centre[0], centre[1], z0], [centre[0], centre[1], d.top_z]],
        ]
    )
    c0, c1 = 2 * n, 2 * n + 1
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i]]  # side quad, outward normal
        faces.append([c0, j, i])  # bottom cap fan from the centre (no sliver triangles), normal -z
        faces.append([c1, n + i, n + j])  # top cap, normal +z
    return TriangleArrays(verts, np.array(faces))


def _swept_tube(spine: OutlineSample, r: float) -> trimesh.Trimesh:
    """Closed tube of radius r [m] swept along a planar spine (frames: right n, up z)."""
    import trimesh

    k = SECTIONS
    ang = np.linspace(0.0, 2 * math.pi, k, endpoint=False)
    up = np.array([0.0, 0.0, 1.0])
    rings = [
        p + r * (np.cos(ang)[:, None] * up + np.sin(ang)[:, None] * n)
        for p, n in zip(spine.p, spine.n, strict=True)
    ]
    verts = np.vstack([*rings, spine.p[0], spine.p[-1]])
    m = len(rings)
    faces = []
    for i in range(m - 1):
        for j in range(k):
            a, b = i * k + j, i * k + (j + 1) % k
            c, d = a + k, b + k
            faces += [[a, c, b], [b, c, d]]
    s0, s1 = m * k, m * k + 1
    for j in range(k):
        faces.append([s0, j, (j + 1) % k])
        faces.append([s1, (m - 1) * k + (j + 1) % k, (m - 1) * k + j])
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def y_shape_mesh(cell: Cell, y: YShape = YShape()) -> trimesh.Trimesh:
    """Watertight Y in F_ref: swept trunk-and-right-branch, left branch, stem on the chuck (a
    boolean union: trimesh is imported here)."""
    import trimesh

    z0 = cell.mandrel_seat_z_m
    r = y.tube_radius
    # Spine sampled every ~3 deg of bend (straight parts need no inner rings but get a few).
    main = _swept_tube(y.spine(ds=y.bend_radius * math.radians(3.0)), r)
    p0, p1 = y.left_branch()
    parts = [
        main,
        trimesh.creation.cylinder(radius=r, segment=[p0, p1], sections=SECTIONS),
        trimesh.creation.icosphere(subdivisions=3, radius=r).apply_translation(p0),
        trimesh.creation.cylinder(
            radius=y.stem_radius, segment=[[0, 0, z0], [0, 0, y.axis_z]], sections=SECTIONS
        ),
    ]
    return trimesh.boolean.union(parts, engine="manifold")


BUILTIN_MANDRELS = ("d_prism", "y_shape")
"""Names accepted by ``builtin_mandrel`` and ``--mandrel``."""


_BUILT: IdentityCache[dict[str, Mandrel]] = IdentityCache(kept=4)
"""The built-in mandrels made for a cell, by name."""


def builtin_mandrel(name: str, cell: Cell) -> Mandrel:
    """One of the paper's mandrels by name (``d_prism`` or ``y_shape``), made once per cell: every
    caller gets the same mesh, which nothing changes. A process that mounts it again and again (the
    web twin, a session per visitor) then builds its surface index once and hands pybullet one set
    of vertex lists (pybullet keeps the lists of every collision mesh it is given for good: a new
    mesh per session grew the server by 0.3 MB a visitor)."""
    if name not in BUILTIN_MANDRELS:
        raise MeshError(
            f"unknown built-in mandrel {name!r}; choose one of {', '.join(BUILTIN_MANDRELS)}"
        )
    made = _BUILT.get(lambda c: {}, cell)
    mandrel = made.get(name)
    if mandrel is None:
        mesh = d_prism_mesh(cell) if name == "d_prism" else y_shape_mesh(cell)
        for array in (mesh.vertices, mesh.faces):  # shared: a change would reach every caller
            array.flags.writeable = False
        mandrel = made.setdefault(name, Mandrel(name, mesh))
    return mandrel
