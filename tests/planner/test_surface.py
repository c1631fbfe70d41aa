"""planner/surface.py: exact closest points and signed distances on triangle meshes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from planner.surface import Surface, closest_on_triangles, surface_of
from twin.model.errors import MeshError
from twin.native import kernel


def _brute(mesh: trimesh.Trimesh, p: np.ndarray) -> np.ndarray:
    tri = mesh.vertices[mesh.faces]
    out = []
    for q in p:
        c = closest_on_triangles(np.repeat(q[None], len(tri), 0), tri[:, 0], tri[:, 1], tri[:, 2])
        out.append(np.linalg.norm(c - q, axis=1).min())
    return np.array(out)


@pytest.mark.parametrize(
    "mesh",
    [
        trimesh.creation.cylinder(radius=0.05, height=0.2, sections=12),
        trimesh.creation.box(extents=(0.3, 0.02, 0.01)),  # long thin faces
        trimesh.creation.icosphere(subdivisions=2, radius=0.08),
    ],
)
@pytest.mark.parametrize("search", ["closest", "closest_reference"])
def test_distances_equal_a_brute_force_search_over_every_face(
    mesh: trimesh.Trimesh, search: str
) -> None:
    """For 200 random points the distance is the smallest over all faces, to 1e-12 m, by the
    search that runs and by its numpy reference."""
    p = np.random.default_rng(1).uniform(-0.2, 0.2, (200, 3))
    got = getattr(Surface(mesh), search)(p)
    np.testing.assert_allclose(np.abs(got.distance), _brute(mesh, p), atol=1e-12)
    np.testing.assert_allclose(
        np.linalg.norm(got.points - p, axis=1), np.abs(got.distance), atol=1e-12
    )


def test_inside_is_negative_and_outside_positive() -> None:
    """Points inside a box have negative distance, outside positive, each the gap to the nearest face."""
    s = Surface(trimesh.creation.box(extents=(0.2, 0.2, 0.2)))
    got = s.closest(np.array([[0.0, 0.0, 0.05], [0.0, 0.0, 0.15], [0.12, 0.13, 0.0]]))
    np.testing.assert_allclose(got.distance, [-0.05, 0.05, np.hypot(0.02, 0.03)], atol=1e-12)
    np.testing.assert_allclose(got.normal[1], [0, 0, 1], atol=1e-12)


def test_a_point_on_the_surface_is_its_own_closest_point() -> None:
    """The vertices of a sphere mesh are at distance 0 and their own nearest points."""
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.08)
    got = Surface(m).closest(m.vertices)
    np.testing.assert_allclose(got.points, m.vertices, atol=1e-12)
    np.testing.assert_allclose(got.distance, 0.0, atol=1e-12)


def test_an_empty_mesh_is_refused_and_surfaces_are_cached_per_mesh() -> None:
    """An empty mesh raises MeshError; surface_of builds one Surface per mesh object."""
    with pytest.raises(MeshError, match="no faces"):
        Surface(trimesh.Trimesh())
    m = trimesh.creation.box()
    assert surface_of(m) is surface_of(m)


def test_points_just_off_a_built_in_mandrel_match_the_brute_force_search() -> None:
    """Where the bounded search prunes hardest (points within a millimetre of a CAD mandrel's
    long faces), the distances still equal the search over every face, to 1e-12 m."""
    from planner.mandrels import as_trimesh, builtin_mandrel
    from twin.model.cell import nominal_cell

    mesh = as_trimesh(builtin_mandrel("d_prism", nominal_cell()).mesh)
    on, face = trimesh.sample.sample_surface(mesh, 150, seed=3)
    off = np.random.default_rng(2).uniform(-1e-3, 1e-3, (150, 1)) * mesh.face_normals[face]
    p = on + off
    got = Surface(mesh).closest(p)
    np.testing.assert_allclose(np.abs(got.distance), _brute(mesh, p), atol=1e-12)


def test_a_query_point_that_is_not_finite_is_refused() -> None:
    """A NaN or infinite query point raises MeshError naming it, instead of a meaningless answer."""
    s = Surface(trimesh.creation.box())
    with pytest.raises(MeshError, match="not finite"):
        s.closest(np.array([[0.0, np.nan, 0.0]]))


@pytest.mark.skipif(kernel("surface").compiled is None, reason="the compiled module was not built")
@pytest.mark.parametrize("name", ["d_prism", "y_shape"])
def test_the_compiled_search_gives_the_references_answers(name: str) -> None:
    """On a built-in mandrel, for points within 5 mm and within 5 cm of its surface, points out of
    the grid's box, its vertices and an empty query, the compiled grid search gives the numpy
    reference's distances (to 1e-14 m), points (to 1e-12 m) and faces (or a face as near, to
    1e-14 m, where two tie to rounding)."""
    from planner.mandrels import as_trimesh, builtin_mandrel
    from twin.model.cell import nominal_cell

    mesh = as_trimesh(builtin_mandrel(name, nominal_cell()).mesh)
    s = Surface(mesh)
    rng = np.random.default_rng(4)
    on, face = trimesh.sample.sample_surface(mesh, 300, seed=5)
    normal = mesh.face_normals[face]
    lo, hi = mesh.bounds
    p = np.concatenate(
        [
            on + rng.uniform(-5e-3, 5e-3, (300, 1)) * normal,
            on + rng.uniform(-5e-2, 5e-2, (300, 1)) * normal,
            rng.uniform(lo - 0.3, hi + 0.3, (100, 3)),  # many beyond the grid
            mesh.vertices[:100],
        ]
    )
    got, ref = s.closest(p), s.closest_reference(p)
    np.testing.assert_allclose(got.distance, ref.distance, rtol=0, atol=1e-14)
    np.testing.assert_allclose(got.points, ref.points, rtol=0, atol=1e-12)
    other = got.face != ref.face
    f = got.face[other]
    q = closest_on_triangles(p[other], s._a[f], s._b[f], s._c[f])
    np.testing.assert_allclose(
        np.linalg.norm(q - p[other], axis=1), np.abs(ref.distance[other]), rtol=0, atol=1e-14
    )
    np.testing.assert_array_equal(got.normal, s.face_normals[got.face])
    assert len(s.closest(np.zeros((0, 3))).distance) == 0


@pytest.mark.skipif(kernel("surface").compiled is None, reason="the compiled module was not built")
def test_a_mesh_of_fine_detail_and_large_faces_keeps_the_grid_small() -> None:
    """A finely divided sphere beside a large box, where a grid of the sphere's face size would
    list each of the box's faces in hundreds of cells: the grid keeps within its bounds on cells
    and listings per face, and its answers are the reference's to 1e-14 m."""
    from planner.surface import _CELLS_PER_FACE, _LISTED_PER_FACE

    mesh = trimesh.util.concatenate(
        [
            trimesh.creation.icosphere(subdivisions=5, radius=0.01),
            trimesh.creation.box(extents=(0.5, 0.5, 0.5)),
        ]
    )
    s = Surface(mesh)
    assert s._grid is not None
    f = len(s.face_normals)
    assert len(s._grid.start) - 1 <= _CELLS_PER_FACE * f + 64
    assert len(s._grid.faces) <= _LISTED_PER_FACE * f
    p = np.random.default_rng(6).uniform(-0.4, 0.4, (200, 3))
    np.testing.assert_allclose(
        s.closest(p).distance, s.closest_reference(p).distance, rtol=0, atol=1e-14
    )
