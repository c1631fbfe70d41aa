"""planner/section_course.py: a plane section of any mandrel becomes a course on its surface."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from planner.courses import semicircle
from planner.mandrels import builtin_mandrel
from planner.section_course import course_from_section, section_curves
from planner.trajectory import TrajectoryError
from tests.geometry import distance_to_mesh
from twin.model.cell import Cell


def test_horizontal_cut_of_the_d_prism_matches_the_semicircle(cell: Cell) -> None:
    """Cutting the D-prism at 0.255 m gives a closed course as long as the built-in semicircle."""
    mesh = builtin_mandrel("d_prism", cell).mesh
    curves = section_curves(mesh, [0, 0, 0.255], [0, 0, 1])
    assert curves[0][2]  # closed
    tr = course_from_section(mesh, [0, 0, 0.255], [0, 0, 1])
    assert tr.path_length() == pytest.approx(semicircle().path_length(), rel=2e-3)
    assert np.ptp(tr.positions[:, 2]) < 1e-9


def test_section_course_lies_on_the_mesh_with_the_head_normal_to_it(cell: Cell) -> None:
    """A vertical cut across the Y's trunk: on the surface, z_se against the outward normal, speed kept."""
    mesh = builtin_mandrel("y_shape", cell).mesh
    tr = course_from_section(mesh, [0, -0.06, 0], [0, 1, 0])
    assert distance_to_mesh(tr.positions[::5], mesh.triangles).max() < 1e-4
    # On the trunk (a cylinder about the line x = 0, z = 0.255) the head points at the axis.
    p = tr.positions
    radial = np.column_stack([p[:, 0], np.zeros(len(p)), p[:, 2] - 0.255])
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    z_se = tr.rotation_matrices()[:, :, 2]
    upper = p[:, 2] > 0.2  # away from the stem at the bottom of the section
    assert np.min(np.einsum("ij,ij->i", z_se[upper], -radial[upper])) > 0.99
    assert tr.speed().max() <= 0.02 + 1e-9


def test_a_plane_that_misses_the_part_is_a_clear_error(cell: Cell) -> None:
    """A plane above the mandrel raises TrajectoryError saying so, in mm as the page's fields
    are, with where the part is."""
    mesh = builtin_mandrel("d_prism", cell).mesh
    with pytest.raises(
        TrajectoryError,
        match=r"plane through \[0\.0, 0\.0, 1000\.0\] mm .* does not cut the mandrel, which "
        r"spans \[.*\] to \[.*\] mm in F_ref",
    ):
        course_from_section(mesh, [0, 0, 1.0], [0, 0, 1])


def test_open_sections_work() -> None:
    """An open surface (a half cylinder sheet) gives an open course end to end."""
    cyl = trimesh.creation.cylinder(radius=0.05, height=0.2, sections=64)
    # Keep the side faces with x > 0: an open half-cylinder sheet (no caps).
    c = cyl.triangles_center
    keep = (c[:, 0] > 0) & (np.abs(cyl.face_normals[:, 2]) < 0.5)
    half = trimesh.Trimesh(cyl.vertices, cyl.faces[keep], process=True)
    half.apply_translation([0, 0, 0.25])
    P, _, closed = section_curves(half, [0, 0, 0.25], [0, 0, 1])[0]
    assert not closed and np.ptp(P[:, 1]) == pytest.approx(0.1, abs=1e-6)


def test_a_cut_where_the_y_tube_branches_says_where_else_along_its_normal_to_cut(
    cell: Cell,
) -> None:
    """The default plane (z = 255 mm, across the axis) meets the Y tube where its branches meet:
    refused with the part's extent along the normal and the cut's place, not with the advice to
    cut across the axis that it already follows."""
    mesh = builtin_mandrel("y_shape", cell).mesh
    with pytest.raises(
        TrajectoryError, match=r"spans 110 to 285 mm that way and this cut is at 255"
    ):
        course_from_section(mesh, (0.0, 0.0, 0.255), (0.0, 0.0, 1.0), name="cut")
