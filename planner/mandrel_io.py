"""User mandrels: STL, OBJ, PLY or GLB files through trimesh, with explicit units and placement.

``load_mandrel(data, name, units=...)`` reads the bytes, scales them to metres, checks them and
seats the part on the chuck: the mesh is moved so the lowest point touches the chuck's face and
the centre of its footprint (x-y bounding box) lies on the stage axis, then shifted by the user's
offset. Problems raise ``MeshError`` (empty, binary garbage, non-finite, degenerate, absurd size,
too many faces); a mesh that is not watertight loads with a warning, because ray and contact
queries still work on it but its inside is not well defined.

What a mandrel must be: a surface of triangles at least ``SIZE_RANGE_M[0]`` across, at least
``MIN_THICKNESS_M`` thick in every direction (measured along its principal axes, so a tilted
sheet is as flat as a level one) and with at least ``MIN_AREA_M2`` of area, so that there is a
part in three dimensions for a course to lie on; everything else (a line, a single triangle, a
sheet of any tilt) is refused with the measure it failed.

The file is untrusted (design.md §14): its face and vertex counts, every instance of a GLB's
nodes included, are counted from its structure before trimesh builds anything
(``planner.mesh_structure``), and a path is read through ``twin.files`` (a regular file, at
most ``MAX_MESH_BYTES``, counted while read).
"""

from __future__ import annotations

import io
import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from planner.mandrels import Mandrel
from planner.mesh_structure import MeshBudget, mesh_budget_problem
from twin.files import UntrustedFileError, read_bytes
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
"""Smallest accepted extent of a mandrel in any direction [m], along its principal axes:
thinner is a sheet, not a part."""
MIN_AREA_M2 = 1e-4
"""Smallest accepted surface area of a mandrel [m^2] (1 cm^2; a 10 mm cube has 6 cm^2)."""
MAX_COORDINATE_M = 1.0e4
"""Farthest a vertex may lie from the file's origin [m] (after the units): 10 km, beyond any
part's drawing; larger numbers overflow the corner merge's arithmetic."""
MAX_FILE_VERTICES = 3 * MAX_FACES
"""Most vertices a file may store: three for each of the most triangles (an STL repeats shared
corners, which are merged before ``MAX_VERTICES`` applies)."""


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
            # skip_materials: a mandrel is geometry; a texture would be decoded (a PNG bomb).
            extra: dict[str, Any] = {"skip_materials": True} if kind == "glb" else {}
            loaded = trimesh.load(
                io.BytesIO(data), file_type=kind, process=False, force=None, **extra
            )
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
        try:
            geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
            if geoms:
                loaded = trimesh.util.concatenate(geoms)
        except Exception as e:  # a scene graph trimesh cannot walk
            raise MeshError(
                f"{name}: cannot place the file's meshes ({type(e).__name__}: {str(e)[:120]}); "
                "export the part as one mesh"
            ) from None
        if not geoms:
            raise MeshError(
                f"{name}: no triangles in the file (empty mesh, or not a {kind.upper()} file)"
            )
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{name}: the file holds no triangle mesh (got {type(loaded).__name__})")
    return loaded


def _short_vertex_line(data: bytes) -> str:
    """Where an OBJ's first vertex with fewer than three coordinates is ('' if none is)."""
    for i, raw in enumerate(data.splitlines(), start=1):
        words = raw.split()
        if words[:1] == [b"v"] and len(words) < 4:
            text = raw.decode("utf-8", "replace").strip()
            return f", line {i}: {shown(text)} has {len(words) - 1} coordinate(s)"
    return ""


def principal_thickness(v: np.ndarray) -> tuple[float, np.ndarray]:
    """The points' extent along their thinnest principal axis [their unit], and that axis:
    a sheet has none whatever its tilt, which axis-aligned extents miss."""
    centred = v - v.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    thin = axes[-1]
    along = centred @ thin
    return float(along.max() - along.min()), thin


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
    problem = mesh_budget_problem(data, kind, name, MeshBudget(MAX_FACES, MAX_FILE_VERTICES))
    if problem:
        raise MeshError(problem)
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
    if v.ndim != 2 or v.shape[1] != 3:
        where = _short_vertex_line(data) if kind == "obj" else ""
        raise MeshError(
            f"{name}{where}: a vertex needs three coordinates (x y z); fix the file"
            if where
            else f"{name}: vertices with {v.shape[-1]} coordinates; a vertex needs three (x y z)"
        )
    if not np.all(np.isfinite(v)):
        raise MeshError(f"{name}: vertex coordinates include NaN or infinity")
    f = np.asarray(mesh.faces)
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(f"{name}: faces that are not triangles; triangulate the mesh")
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(f"{name}: faces refer to vertices that do not exist")
    scale = 1e-3 if pl.units == "mm" else 1.0
    v = v * scale
    far = float(np.abs(v).max()) if v.size else 0.0
    if far > MAX_COORDINATE_M:
        raise MeshError(
            f"{name}: a vertex lies {far:.3g} m from the file's origin in {pl.units} units, over "
            f"{MAX_COORDINATE_M:g} m; check the units and the coordinates"
        )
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
    thick, axis = principal_thickness(np.asarray(mesh.vertices))
    if thick < MIN_THICKNESS_M:
        raise MeshError(
            f"{name}: the mesh is flat: {thick * 1e3:.3g} mm thick across its thinnest direction "
            f"({', '.join(f'{c:.2f}' for c in axis)}), though tilted against the axes; a mandrel "
            f"is a part at least {MIN_THICKNESS_M * 1e3:.0f} mm thick in every direction"
        )
    if float(areas.sum()) < MIN_AREA_M2:
        raise MeshError(
            f"{name}: the surface has {float(areas.sum()) * 1e4:.3g} cm^2 of area, under the "
            f"{MIN_AREA_M2 * 1e4:.0f} cm^2 a course needs to lie on; check the units, or give "
            "the whole part"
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
    """``load_mandrel`` on a file path, read as an untrusted file: a regular file (a FIFO or
    a device is refused before a byte is read) of at most ``MAX_MESH_BYTES``, counted while
    read."""
    p = Path(path)
    kind = p.suffix.lower().lstrip(".")
    if kind not in FORMATS:
        raise MeshError(
            f"{p}: unknown mesh format {shown('.' + kind)}; use one of {', '.join('.' + f for f in FORMATS)}"
        )
    try:
        data = read_bytes(p, MAX_MESH_BYTES)
    except UntrustedFileError as e:
        raise MeshError(f"{e} (a mandrel mesh)") from None
    except OSError as e:
        raise MeshError(f"{p}: cannot read the file ({e.strerror})") from None
    return load_mandrel(data, str(p), cell, placement)
