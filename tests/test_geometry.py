"""tests/geometry.py, the closest-point oracle: right on cases worked by hand and on dense samples
of each triangle, and planner/surface.py's closest points checked against it."""

from __future__ import annotations

import numpy as np
import pytest

from planner.surface import closest_on_triangles
from tests.geometry import closest_points, distance_to_mesh

RIGHT = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
"""A right triangle in the plane z = 0, legs of 2 along x and y."""


@pytest.mark.parametrize(
    ("p", "nearest"),
    [
        ([0.5, 0.5, 3.0], [0.5, 0.5, 0.0]),  # above the face: straight down
        ([0.5, 0.5, -0.2], [0.5, 0.5, 0.0]),  # below it
        ([0.3, 1.2, 0.0], [0.3, 1.2, 0.0]),  # on the face
        ([1.2, -0.5, 0.4], [1.2, 0.0, 0.0]),  # beside the edge along x
        ([-0.7, 0.9, 0.0], [0.0, 0.9, 0.0]),  # beside the edge along y
        ([2.0, 2.0, 1.0], [1.0, 1.0, 0.0]),  # beside the hypotenuse x + y = 2
        ([-1.0, -2.0, 2.0], [0.0, 0.0, 0.0]),  # beyond the right-angle corner
        ([3.0, -1.0, 0.0], [2.0, 0.0, 0.0]),  # beyond the corner on x
        ([-0.5, 4.0, 0.0], [0.0, 2.0, 0.0]),  # beyond the corner on y
    ],
)
def test_the_oracle_finds_the_nearest_point_worked_out_by_hand(
    p: list[float], nearest: list[float]
) -> None:
    """Above or below the face, beside each edge and beyond each corner of a right triangle, the
    oracle's point is the one found by hand and its distance the gap to it."""
    q, d = closest_points(np.array(p), RIGHT)
    np.testing.assert_allclose(q, nearest, atol=1e-15)
    assert d == pytest.approx(np.linalg.norm(np.subtract(p, nearest)), abs=1e-15)


def test_a_degenerate_triangle_is_its_segment() -> None:
    """A triangle with two equal corners has no face: the oracle gives the nearest point of its
    segment, and of a single point when all three corners are equal."""
    flat = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    q, d = closest_points(np.array([0.25, 1.0, 1.0]), flat)
    np.testing.assert_allclose(q, [0.25, 0.0, 0.0], atol=1e-15)
    assert d == pytest.approx(np.sqrt(2.0), abs=1e-15)
    q, d = closest_points(np.array([1.0, 2.0, 2.0]), np.zeros((3, 3)))
    np.testing.assert_allclose(q, 0.0, atol=0.0)
    assert d == pytest.approx(3.0, abs=1e-15)


def _random_cases(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n random triangles (some long and thin) and a query point for each, many of them near the
    triangle's plane, edges or corners where the regions meet."""
    rng = np.random.default_rng(seed)
    tri = rng.uniform(-0.1, 0.1, (n, 3, 3))
    tri[: n // 4, 2] = tri[: n // 4, 0] + 1e-3 * rng.normal(size=(n // 4, 3))  # slivers
    p = rng.uniform(-0.2, 0.2, (n, 3))
    weights = rng.dirichlet(np.ones(3), n)
    on = np.einsum("ij,ijk->ik", weights, tri)
    near, off_corner = slice(n // 3, 2 * n // 3), slice(2 * n // 3, n)
    p[near] = on[near] + 1e-3 * rng.normal(size=p[near].shape)
    p[off_corner] = tri[off_corner, 0] + 0.05 * rng.normal(size=p[off_corner].shape)
    return p, tri


def test_the_oracle_is_no_farther_than_any_sample_and_near_the_nearest() -> None:
    """On 60 random triangles, the oracle's point lies on the triangle, its distance is the gap
    to it, no sample of a 150-step barycentric grid over the triangle is nearer, and the nearest
    sample is within the grid's spacing of it."""
    p, tri = _random_cases(60, seed=4)
    steps = 150
    i, j = np.meshgrid(np.arange(steps + 1), np.arange(steps + 1), indexing="ij")
    keep = i + j <= steps
    u, v = i[keep] / steps, j[keep] / steps
    weights = np.column_stack([1.0 - u - v, u, v])
    q, d = closest_points(p, tri)
    for k in range(len(p)):
        samples = weights @ tri[k]
        sampled = np.linalg.norm(samples - p[k], axis=1).min()
        spacing = max(np.linalg.norm(tri[k] - np.roll(tri[k], 1, axis=0), axis=1)) / steps
        assert d[k] <= sampled + 1e-15
        assert sampled - d[k] <= spacing
        w, *_ = np.linalg.lstsq(np.vstack([tri[k].T, np.ones(3)]), np.append(q[k], 1.0))
        assert w.min() >= -1e-9  # q is a convex combination of the corners: on the triangle
        np.testing.assert_allclose(w @ tri[k], q[k], atol=1e-12)
        assert d[k] == pytest.approx(np.linalg.norm(q[k] - p[k]), abs=1e-15)


def test_the_surfaces_closest_points_agree_with_the_oracle() -> None:
    """planner/surface.py's closest_on_triangles gives the oracle's nearest point and distance,
    to 1e-12 m, on 3000 random triangles (slivers among them) and points."""
    p, tri = _random_cases(3000, seed=5)
    got = closest_on_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2])
    want, d = closest_points(p, tri)
    np.testing.assert_allclose(np.linalg.norm(got - p, axis=1), d, atol=1e-12)
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_the_mesh_distance_is_the_least_over_the_triangles() -> None:
    """distance_to_mesh of a unit cube's corners, centre and a point off one face gives 0, 0.5 and
    the gap to that face, in batches as one at a time."""
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    points = np.vstack([box.vertices, [[0.0, 0.0, 0.0], [0.1, -0.2, 0.9]]])
    d = distance_to_mesh(points, box.triangles)
    np.testing.assert_allclose(d, [0.0] * 8 + [0.5, 0.4], atol=1e-15)
    one = [distance_to_mesh(q[None], box.triangles)[0] for q in points]
    np.testing.assert_array_equal(d, one)
