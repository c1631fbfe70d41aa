"""planner/ply.py: courses offset across the surface by a tow width, on any mesh."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from planner.courses import builtin_trajectory
from planner.mandrels import builtin_mandrel
from planner.ply import across, arc_across, offset_course, ply_courses
from planner.section_course import course_from_section
from planner.surface import Surface
from planner.trajectory import TrajectoryError
from twin.model.cell import Cell


def test_a_ring_on_a_cylinder_moves_along_the_axis_by_the_offset() -> None:
    """A section ring of a 64-sided cylinder offset by 6.35 mm lies 6.35 mm higher on the surface."""
    mesh = trimesh.creation.cylinder(radius=0.05, height=0.2, sections=64)
    ring = course_from_section(mesh, [0, 0, 0.0], [0, 0, 1.0])
    b, _ = across(ring)
    new = offset_course(ring, Surface(mesh), 6.35e-3 * float(np.sign(np.median(b[:, 2]))))
    np.testing.assert_allclose(new.positions[:, 2], 6.35e-3, atol=1e-9)
    r = np.hypot(new.positions[:, 0], new.positions[:, 1])
    assert r.max() <= 0.05 + 1e-9 and r.min() > 0.05 * np.cos(np.pi / 64) - 1e-9


@pytest.mark.parametrize(("course", "mandrel"), [("semicircle", "d_prism"), ("y_shape", "y_shape")])
def test_ply_courses_lie_on_the_part_one_tow_width_apart(
    cell: Cell, course: str, mandrel: str
) -> None:
    """Three courses of a ply on each built-in lie on the mesh (within 0.02 mm) and each point of
    one course is a tow width (to 0.05 mm) from the next course, along the surface."""
    surface = Surface(builtin_mandrel(mandrel, cell).mesh)
    trajs = ply_courses(builtin_trajectory(course), surface, 3, 6.35e-3)
    assert len(trajs) == 3
    for a, b in zip(trajs[:-1], trajs[1:], strict=True):
        assert np.abs(surface.closest(b.positions).distance).max() < 2e-5
        dist = np.linalg.norm(a.positions[:, None, :] - b.positions[None, :, :], axis=2)
        j = dist.argmin(axis=1)
        _, na = across(a)
        _, nb = across(b)
        d = arc_across(b.positions[j] - a.positions, na, nb[j])
        inner = d[len(d) // 10 : -len(d) // 10]  # away from the ends, where b may stop short
        np.testing.assert_allclose(inner, 6.35e-3, atol=5e-5)


def test_a_ply_of_no_courses_is_refused() -> None:
    """0 courses (or more than 20) is refused with the range."""
    mesh = trimesh.creation.cylinder(radius=0.05, height=0.2, sections=16)
    ring = course_from_section(mesh, [0, 0, 0.0], [0, 0, 1.0])
    with pytest.raises(TrajectoryError, match=r"in \[1, 20\]"):
        ply_courses(ring, Surface(mesh), 0, 6.35e-3)


def test_a_slow_course_offsets_without_turning_the_head_round(cell: Cell) -> None:
    """At 2 mm/s (thousands of samples crowded into the ramps) the offset courses' head frames
    still turn smoothly: under 0.5 deg between samples."""
    surface = Surface(builtin_mandrel("y_shape", cell).mesh)
    trajs = ply_courses(builtin_trajectory("y_shape", speed=0.002), surface, 3, 6.35e-3)
    for t in trajs[1:]:
        assert t.angle_steps_deg().max() < 0.5
