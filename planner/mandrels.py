"""Mandrels: the two paper parts (SPEC 10) as meshes in F_ref, seated on the chuck.

A mandrel mesh is given in F_ref [m] (z along the stage axis, z = 0 at the platform centre); its
lowest point sits on the chuck's top face at ``Cell.mandrel_seat_z_m``.

* ``d_prism``: a D-shaped prism standing on the chuck. Its flat side is the plane x = -flat_offset,
  its round side a half cylinder of radius ``radius`` about (-flat_offset, 0). The stage axis lies
  inside the D, so the azimuth of any point of its outline grows monotonically around it (Eq. 19).
* ``y_shape``: a Y-shaped tube. A vertical stem on the chuck carries, at height ``axis_z``, a trunk
  along F_ref's y axis (y < 0) that forks at the origin into two branches in the x-y plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import trimesh

from twin.cell import Cell
from twin.errors import MeshError

__all__ = [
    "Mandrel",
    "DPrism",
    "YShape",
    "d_prism_mesh",
    "y_shape_mesh",
    "builtin_mandrel",
    "BUILTIN_MANDRELS",
]

SECTIONS = 96
"""Facets around curved surfaces: at a 90 mm radius the chord error is 0.05 mm."""


class Mandrel(NamedTuple):
    """A mandrel ready to mount: its name and mesh in F_ref [m]."""

    name: str
    """Built-in name or the file it came from."""
    mesh: trimesh.Trimesh
    """Watertight (built-ins) triangle mesh in F_ref [m]."""


@dataclass(frozen=True)
class DPrism:
    """The semicircle scenario's D-shaped prism (SPEC 10)."""

    radius: float = 0.09
    """Radius of the round side [m]."""
    flat_offset: float = 0.03
    """Distance of the flat side behind the stage axis [m] (keeps the axis inside the D)."""
    top_z: float = 0.34
    """Height of the top face in F_ref [m] (courses run at 0.23-0.28 m)."""


@dataclass(frozen=True)
class YShape:
    """The experiment's Y-shaped tube (SPEC 10, Fig. 9)."""

    tube_radius: float = 0.03
    """Radius of trunk and branches [m]."""
    axis_z: float = 0.255
    """Height of the tube axes in F_ref [m]."""
    trunk_length: float = 0.17
    """Trunk length along -y from the fork at the origin [m]."""
    branch_length: float = 0.15
    """Length of each branch from the fork [m]."""
    branch_angle_deg: float = 30.0
    """Angle of each branch from +y, in the x-y plane [deg]."""
    stem_radius: float = 0.025
    """Radius of the vertical stem held by the chuck [m]."""


def d_prism_mesh(cell: Cell, d: DPrism = DPrism()) -> trimesh.Trimesh:
    """Watertight D-prism in F_ref, from the chuck's top face up to ``d.top_z``.

    The D is convex, so the caps are triangle fans and no polygon library is needed.
    """
    z0 = cell.mandrel_seat_z_m
    t = np.linspace(-math.pi / 2, math.pi / 2, SECTIONS // 2 + 1)
    # Counter-clockwise seen from +z: round side from -y to +y; the closing edge is the flat side.
    ring = np.column_stack([-d.flat_offset + d.radius * np.cos(t), d.radius * np.sin(t)])
    n = len(ring)
    verts = np.vstack(
        [np.column_stack([ring, np.full(n, z0)]), np.column_stack([ring, np.full(n, d.top_z)])]
    )
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i]]  # side quad, outward normal
    for i in range(1, n - 1):
        faces.append([0, i + 1, i])  # bottom cap, normal -z
        faces.append([n, n + i, n + i + 1])  # top cap, normal +z
    return trimesh.Trimesh(verts, np.array(faces), process=True)


def y_shape_mesh(cell: Cell, y: YShape = YShape()) -> trimesh.Trimesh:
    """Watertight Y tube in F_ref: stem on the chuck, trunk along -y, two branches to +y."""
    z0 = cell.mandrel_seat_z_m
    r = y.tube_radius
    parts = [
        trimesh.creation.cylinder(
            radius=y.stem_radius, segment=[[0, 0, z0], [0, 0, y.axis_z]], sections=SECTIONS
        ),
        trimesh.creation.cylinder(
            radius=r, segment=[[0, -y.trunk_length, y.axis_z], [0, 0, y.axis_z]], sections=SECTIONS
        ),
        trimesh.creation.icosphere(subdivisions=3, radius=r).apply_translation([0, 0, y.axis_z]),
    ]
    for s in (-1.0, 1.0):
        a = math.radians(y.branch_angle_deg)
        end = [s * y.branch_length * math.sin(a), y.branch_length * math.cos(a), y.axis_z]
        parts.append(
            trimesh.creation.cylinder(radius=r, segment=[[0, 0, y.axis_z], end], sections=SECTIONS)
        )
    return trimesh.boolean.union(parts, engine="manifold")


BUILTIN_MANDRELS = ("d_prism", "y_shape")
"""Names accepted by ``builtin_mandrel`` and ``--mandrel``."""


def builtin_mandrel(name: str, cell: Cell) -> Mandrel:
    """One of the paper's mandrels by name (``d_prism`` or ``y_shape``)."""
    if name == "d_prism":
        return Mandrel(name, d_prism_mesh(cell))
    if name == "y_shape":
        return Mandrel(name, y_shape_mesh(cell))
    raise MeshError(
        f"unknown built-in mandrel {name!r}; choose one of {', '.join(BUILTIN_MANDRELS)}"
    )
