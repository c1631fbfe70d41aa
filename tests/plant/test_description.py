"""twin/description.py: the committed robot descriptions are what the generator makes now."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from twin.model.cell import nominal_cell
from twin.plant.description import (
    ASSETS_DIR,
    collision_hulls,
    committed_hulls,
    committed_parts,
    mesh_files,
    part_infos,
    urdfs,
)

ASSETS = Path(str(ASSETS_DIR))
"""The folder the plant reads (package data: assets/robots)."""
FIX = "regenerate them with `make assets` and commit"


def test_committed_urdfs_are_not_stale() -> None:
    """Every committed URDF equals the text generated from twin/cell.py."""
    for name, text in urdfs(nominal_cell()).items():
        path = ASSETS / f"{name}.urdf"
        assert path.exists(), f"{path} is missing; {FIX}"
        assert path.read_text() == text, f"{path} is stale; {FIX}"


def test_committed_meshes_are_not_stale() -> None:
    """Every committed mesh has the generated vertices (to 1 um) and faces."""
    for name, mesh in mesh_files(nominal_cell()).items():
        path = ASSETS / "meshes" / f"{name}.obj"
        assert path.exists(), f"{path} is missing; {FIX}"
        loaded = trimesh.load_mesh(path, process=False)
        assert len(loaded.faces) == len(mesh.faces), f"{path} is stale; {FIX}"
        assert np.allclose(loaded.vertices, mesh.vertices, atol=1e-6), f"{path} is stale; {FIX}"


def test_committed_part_records_are_the_generated_ones() -> None:
    """parts.json, which plants read instead of building the meshes, holds every part's
    generated colour, mass, collision pieces and mesh extents (to 1 nm), and its meshes exist."""
    committed = committed_parts()
    assert committed is not None, f"{ASSETS / 'parts.json'} or a mesh is missing; {FIX}"
    infos, texts = committed
    assert texts == {n: (ASSETS / "meshes" / f"{n}.obj").read_text() for n in texts}
    assert set(texts) <= set(mesh_files(nominal_cell()))
    generated = part_infos(nominal_cell())
    assert sorted(infos) == sorted(generated), f"parts.json is stale; {FIX}"
    for name, info in generated.items():
        got = infos[name]
        assert (got.name, got.rgba, got.mass, got.collision_pieces) == (
            info.name,
            info.rgba,
            info.mass,
            info.collision_pieces,
        ), f"parts.json is stale for {name}; {FIX}"
        np.testing.assert_allclose(got.extents, info.extents, atol=1e-9, err_msg=name)


def test_generated_meshes_are_watertight() -> None:
    """Every link mesh is a closed solid (so ray and contact queries see a surface)."""
    for name, mesh in mesh_files(nominal_cell()).items():
        assert mesh.is_watertight, name


def test_committed_hulls_are_the_generated_ones() -> None:
    """hulls.json, which plants read for the lines of sight, holds the convex hull of every
    collision mesh (planes and bounding sphere to 10 nm), and each hull holds its mesh's
    vertices with its sphere holding them too."""
    committed = committed_hulls()
    assert committed is not None, f"{ASSETS / 'hulls.json'} is missing; {FIX}"
    generated = collision_hulls(nominal_cell())
    assert sorted(committed) == sorted(generated), f"{ASSETS / 'hulls.json'} is stale; {FIX}"
    meshes = mesh_files(nominal_cell())
    for stem, hull in generated.items():
        got = committed[stem]
        assert got.planes.shape == hull.planes.shape, f"{stem}: stale; {FIX}"
        np.testing.assert_allclose(got.planes, hull.planes, atol=1e-8, err_msg=f"{stem}; {FIX}")
        np.testing.assert_allclose(got.sphere, hull.sphere, atol=1e-8, err_msg=f"{stem}; {FIX}")
        v = np.asarray(meshes[stem].vertices)
        assert (v @ got.planes[:, :3].T - got.planes[:, 3]).max() < 1e-8, stem
        assert np.linalg.norm(v - got.sphere[:3], axis=1).max() <= got.sphere[3], stem
