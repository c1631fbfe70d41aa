"""planner/mandrels.py: the built-in mandrels are closed solids seated on the chuck."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.mandrels import BUILTIN_MANDRELS, builtin_mandrel
from twin.model.cell import Cell
from twin.model.errors import MeshError


@pytest.mark.parametrize("name", BUILTIN_MANDRELS)
def test_builtin_mandrel_is_watertight_and_seated(name: str, cell: Cell) -> None:
    """Each built-in mandrel is watertight, sits on the chuck face and spans the course heights."""
    m = builtin_mandrel(name, cell)
    assert m.mesh.is_watertight
    lo, hi = m.mesh.bounds
    assert lo[2] == pytest.approx(cell.mandrel_seat_z_m, abs=1e-9)
    assert lo[2] < 0.23 and hi[2] > 0.28


def test_d_prism_contains_the_stage_axis(cell: Cell) -> None:
    """The stage axis passes through the D-prism (so the course azimuth is monotonic)."""
    m = builtin_mandrel("d_prism", cell)
    assert m.mesh.is_convex
    # Inside a convex solid: behind every face plane.
    p = np.array([0.0, 0.0, 0.25])
    v0 = m.mesh.triangles[:, 0, :]
    assert np.all(np.einsum("ij,ij->i", p - v0, m.mesh.face_normals) < 0)


def test_unknown_mandrel_is_a_mesh_error(cell: Cell) -> None:
    """An unknown built-in name raises MeshError listing the valid names."""
    with pytest.raises(MeshError, match="d_prism, y_shape"):
        builtin_mandrel("cone", cell)


@pytest.mark.parametrize("name", BUILTIN_MANDRELS)
def test_committed_mandrel_meshes_are_not_stale(name: str, cell: Cell) -> None:
    """assets/mandrels/<name>.stl holds the mesh the code builds now (regenerate: make assets)."""
    import trimesh

    path = Path(__file__).resolve().parents[2] / "assets" / "mandrels" / f"{name}.stl"
    assert path.exists(), f"{path} is missing; run `make assets` and commit"
    loaded = trimesh.load_mesh(path)
    built = builtin_mandrel(name, cell).mesh
    assert len(loaded.faces) == len(built.faces), f"{path} is stale; run `make assets` and commit"
    # STL stores float32 triangles: compare the sorted triangle corner lists at 1 um.
    a = np.sort(loaded.triangles.reshape(-1, 9), axis=0)
    b = np.sort(built.triangles.reshape(-1, 9), axis=0)
    assert np.allclose(a, b, atol=1e-6), f"{path} is stale; run `make assets` and commit"
