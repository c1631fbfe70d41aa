"""planner/mandrels.py: the built-in mandrels are closed solids seated on the chuck."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from planner.mandrels import BUILTIN_MANDRELS, as_trimesh, builtin_mandrel, d_prism_mesh
from twin.model.cell import Cell
from twin.model.errors import MeshError


@pytest.mark.parametrize("name", BUILTIN_MANDRELS)
def test_builtin_mandrel_is_watertight_and_seated(name: str, cell: Cell) -> None:
    """Each built-in mandrel is watertight, sits on the chuck face and spans the course heights."""
    m = as_trimesh(builtin_mandrel(name, cell).mesh)
    assert m.is_watertight
    lo, hi = m.bounds
    assert lo[2] == pytest.approx(cell.mandrel_seat_z_m, abs=1e-9)
    assert lo[2] < 0.23 and hi[2] > 0.28


def test_d_prism_contains_the_stage_axis(cell: Cell) -> None:
    """The stage axis passes through the D-prism (so the course azimuth is monotonic)."""
    m = as_trimesh(builtin_mandrel("d_prism", cell).mesh)
    assert m.is_convex
    # Inside a convex solid: behind every face plane.
    p = np.array([0.0, 0.0, 0.25])
    v0 = m.triangles[:, 0, :]
    assert np.all(np.einsum("ij,ij->i", p - v0, m.face_normals) < 0)


def test_d_prism_arrays_are_what_trimesh_would_make_of_them(cell: Cell) -> None:
    """The D-prism is built without trimesh: its arrays already are trimesh's processed mesh
    (no vertex to merge, no face to drop), and as_trimesh hands them over unchanged."""
    import trimesh

    raw = d_prism_mesh(cell)
    processed = trimesh.Trimesh(np.array(raw.vertices), np.array(raw.faces), process=True)
    np.testing.assert_array_equal(processed.vertices, raw.vertices)
    np.testing.assert_array_equal(processed.faces, raw.faces)
    np.testing.assert_array_equal(as_trimesh(raw).faces, raw.faces)


def test_unknown_mandrel_is_a_mesh_error(cell: Cell) -> None:
    """An unknown built-in name raises MeshError listing the valid names."""
    with pytest.raises(MeshError, match="d_prism, y_shape"):
        builtin_mandrel("cone", cell)


@pytest.mark.parametrize("name", BUILTIN_MANDRELS)
def test_committed_mandrel_meshes_are_not_stale(name: str, cell: Cell) -> None:
    """assets/mandrels/<name>.stl (package data) holds the mesh the code builds now
    (regenerate: make assets)."""
    import trimesh

    path = Path(str(files("twin.assets") / "mandrels" / f"{name}.stl"))
    assert path.exists(), f"{path} is missing; run `make assets` and commit"
    loaded = trimesh.load_mesh(path)
    built = as_trimesh(builtin_mandrel(name, cell).mesh)
    assert len(loaded.faces) == len(built.faces), f"{path} is stale; run `make assets` and commit"
    # STL stores float32 triangles: compare the sorted triangle corner lists at 1 um.
    a = np.sort(loaded.triangles.reshape(-1, 9), axis=0)
    b = np.sort(built.triangles.reshape(-1, 9), axis=0)
    assert np.allclose(a, b, atol=1e-6), f"{path} is stale; run `make assets` and commit"
