"""User mandrels: STL, OBJ, PLY or GLB files through trimesh, with explicit units and placement.

``load_mandrel(data, name, units=...)`` reads the bytes, scales them to metres, checks them and
seats the part on the chuck: the mesh is moved so the lowest point touches the chuck's face and
the centre of its footprint (x-y bounding box) lies on the stage axis, then shifted by the user's
offset. Problems raise ``MeshError`` (empty, binary garbage, non-finite, degenerate, absurd size,
too many faces); a mesh that is not watertight loads with a warning, because ray and contact
queries still work on it but its inside is not well defined.
"""

from __future__ import annotations

import io
import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from planner.mandrels import Mandrel
from twin.model.cell import Cell
from twin.model.errors import MeshError, shown

if TYPE_CHECKING:
    import trimesh

__all__ = [
    "MandrelPlacement",
    "LoadedMandrel",
    "load_mandrel",
    "load_mandrel_file",
    "MAX_MESH_BYTES",
    "MAX_FACES",
    "MAX_VERTICES",
    "FORMATS",
]

MAX_MESH_BYTES = 50 * 1024 * 1024
"""Largest mandrel file accepted [bytes] (50 MiB)."""
MAX_FACES = 174_762
"""Most triangles accepted: pybullet's mesh shape takes at most 524,288 indices (measured: one
triangle more fails inside pybullet)."""
MAX_VERTICES = 131_072
"""Most vertices accepted: pybullet's mesh shape takes at most 2**17 (measured likewise)."""
FORMATS = ("stl", "obj", "ply", "glb")
"""Accepted file types (by extension)."""
SIZE_RANGE_M = (0.01, 1.5)
"""Accepted largest extent of a mandrel [m]: smaller or larger is almost surely a units mistake."""
MIN_THICKNESS_M = 0.001
"""Smallest accepted extent of a mandrel in any direction [m]: thinner is a sheet, not a part."""


@dataclass(frozen=True)
class MandrelPlacement:
    """How a loaded mesh is put on the chuck."""

    units: str = "mm"
    """Length unit of the file: 'mm' or 'm' (no default guess is made for files: say it)."""
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Shift after seating, in F_ref [m]."""
    seat: bool = True
    """Seat the part on the chuck (lowest point on the chuck face, footprint centred on the axis);
    False keeps the file's coordinates as F_ref coordinates (after scaling and offset)."""

    def __post_init__(self) -> None:
        if self.units not in ("mm", "m"):
            raise MeshError(f"mandrel units must be 'mm' or 'm', got {self.units!r}")
        if not all(math.isfinite(v) for v in self.offset_m):
            raise MeshError("mandrel offset must be finite")


class LoadedMandrel(NamedTuple):
    """A mandrel from a file, ready to mount, and what was noticed while loading it."""

    mandrel: Mandrel
    """Name and mesh in F_ref [m]."""
    warnings: list[str]
    """Non-fatal problems (not watertight, ...)."""


def _to_mesh(data: bytes, kind: str, name: str) -> trimesh.Trimesh:
    import trimesh  # here: over half a second to import; a run of a built-in mandrel needs none

    try:
        # trimesh's own RuntimeWarnings on a bad file (an inf vertex) would come before the one
        # message the checks below give.
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            loaded = trimesh.load(io.BytesIO(data), file_type=kind, process=False, force=None)
    except IndexError as e:  # a face naming a vertex the file does not have (OBJ, PLY)
        m = re.search(r"index (-?\d+) is out of bounds for axis 0 with size (\d+)", str(e))
        if m is None:
            raise MeshError(f"{name}: a face names a vertex that does not exist") from None
        raise MeshError(
            f"{name}: a face names vertex {int(m.group(1)) + 1} (counting from 1), but the file has "
            f"{m.group(2)} vertices; fix the file"
        ) from None
    except Exception as e:  # trimesh raises many types on garbage; all mean "cannot read"
        raise MeshError(
            f"{name}: cannot read it as {kind.upper()} ({type(e).__name__}: {str(e)[:120]})"
        ) from None
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        if not geoms:
            raise MeshError(
                f"{name}: no triangles in the file (empty mesh, or not a {kind.upper()} file)"
            )
        loaded = trimesh.util.concatenate(geoms)
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{name}: the file holds no triangle mesh (got {type(loaded).__name__})")
    return loaded


def load_mandrel(
    data: bytes, name: str, cell: Cell, placement: MandrelPlacement | None = None
) -> LoadedMandrel:
    """Read, check, scale and seat a mandrel from file bytes (type from the name's extension)."""
    pl = placement or MandrelPlacement()
    kind = Path(name).suffix.lower().lstrip(".")
    if kind not in FORMATS:
        raise MeshError(
            f"{name}: unknown mesh format {shown('.' + kind)}; use one of {', '.join('.' + f for f in FORMATS)}"
        )
    if len(data) == 0:
        raise MeshError(f"{name}: the file is empty")
    if len(data) > MAX_MESH_BYTES:
        raise MeshError(
            f"{name}: {len(data) / 2**20:.1f} MiB is over the {MAX_MESH_BYTES // 2**20} MiB limit; decimate the mesh"
        )
    mesh = _to_mesh(data, kind, name)
    if mesh.is_empty or len(mesh.faces) == 0:
        raise MeshError(
            f"{name}: no triangles in the file (empty mesh, or not a {kind.upper()} file)"
        )
    if len(mesh.faces) > MAX_FACES:
        raise MeshError(
            f"{name}: {len(mesh.faces)} triangles exceed the limit of {MAX_FACES}; decimate the mesh"
        )
    v = np.asarray(mesh.vertices, dtype=float)
    if not np.all(np.isfinite(v)):
        raise MeshError(f"{name}: vertex coordinates include NaN or infinity")
    f = np.asarray(mesh.faces)
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(f"{name}: faces refer to vertices that do not exist")
    scale = 1e-3 if pl.units == "mm" else 1.0
    v = v * scale
    import trimesh

    mesh = trimesh.Trimesh(v, f, process=True)  # shared corners merged (an STL repeats them)
    if len(mesh.vertices) > MAX_VERTICES:
        raise MeshError(
            f"{name}: {len(mesh.vertices)} vertices exceed the limit of {MAX_VERTICES}; "
            "decimate the mesh"
        )
    areas = mesh.area_faces
    if len(areas) == 0 or float(areas.sum()) <= 0.0:
        raise MeshError(f"{name}: every triangle is degenerate (zero area)")
    ext = mesh.extents
    if float(ext.max()) < SIZE_RANGE_M[0] or float(ext.max()) > SIZE_RANGE_M[1]:
        raise MeshError(
            f"{name}: the part is {ext.max() * 1e3:.1f} mm across in {pl.units} units; mandrels must be "
            f"{SIZE_RANGE_M[0] * 1e3:.0f}-{SIZE_RANGE_M[1] * 1e3:.0f} mm: check the units (mm or m)"
        )
    if float(ext.min()) < MIN_THICKNESS_M:
        raise MeshError(
            f"{name}: the mesh is flat (extents {np.round(ext * 1e3, 2).tolist()} mm, thinner than "
            f"{MIN_THICKNESS_M * 1e3:.0f} mm in one direction); a mandrel needs a volume"
        )
    warnings = []
    if not mesh.is_watertight:
        warnings.append(
            f"{name}: the mesh is not watertight (holes or open edges); ray tests still work but it has no proper inside"
        )
    if pl.seat:
        lo, hi = mesh.bounds
        shift = np.array(
            [-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, cell.mandrel_seat_z_m - lo[2]]
        )
        mesh.apply_translation(shift)
    mesh.apply_translation(np.asarray(pl.offset_m, dtype=float))
    return LoadedMandrel(Mandrel(name, mesh), warnings)


def load_mandrel_file(
    path: str | Path, cell: Cell, placement: MandrelPlacement | None = None
) -> LoadedMandrel:
    """``load_mandrel`` on a file path (size checked before reading)."""
    p = Path(path)
    kind = p.suffix.lower().lstrip(".")
    if kind not in FORMATS:
        raise MeshError(
            f"{p}: unknown mesh format {shown('.' + kind)}; use one of {', '.join('.' + f for f in FORMATS)}"
        )
    try:
        if p.stat().st_size > MAX_MESH_BYTES:
            raise MeshError(f"{p}: over the {MAX_MESH_BYTES // 2**20} MiB limit; decimate the mesh")
        data = p.read_bytes()
    except OSError as e:
        raise MeshError(f"{p}: cannot read the file ({e.strerror})") from None
    return load_mandrel(data, str(p), cell, placement)
