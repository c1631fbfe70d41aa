"""planner/courses.py: the built-in paths lie on their mandrels, normal to them, at paper speed."""

from __future__ import annotations

import numpy as np
import pytest

from planner.courses import builtin_trajectory, semicircle, y_shape
from planner.mandrels import as_trimesh, builtin_mandrel
from tests.geometry import distance_to_mesh
from twin.model.cell import Cell


@pytest.mark.parametrize(("name", "mandrel"), [("semicircle", "d_prism"), ("y_shape", "y_shape")])
def test_builtin_path_lies_on_its_mandrel(cell: Cell, name: str, mandrel: str) -> None:
    """Every 3rd sample of the course is within 0.05 mm of the mandrel mesh."""
    tr = builtin_trajectory(name)
    mesh = as_trimesh(builtin_mandrel(mandrel, cell).mesh)
    d = distance_to_mesh(tr.positions[::3], mesh.triangles)
    assert d.max() < 5e-5


@pytest.mark.parametrize("name", ["semicircle", "y_shape"])
def test_builtin_speed_and_smoothness(name: str) -> None:
    """Speed <= 20 mm/s, starting and ending at rest, gentle acceleration and orientation steps."""
    tr = builtin_trajectory(name)
    sp = tr.speed()
    assert sp.max() <= 0.02 + 1e-9
    assert sp[0] < 1e-3 and sp[-1] < 1e-3
    assert np.linalg.norm(tr.acceleration(), axis=1).max() < 0.05
    assert tr.angle_steps_deg().max() < 2.0
    np.testing.assert_allclose(tr.t[1] - tr.t[0], 0.03)


def test_semicircle_is_closed_at_one_height_with_the_head_normal_to_the_wall() -> None:
    """The semicircle closes on itself, keeps z inside [z_min, z_max], and the head is horizontal."""
    tr = semicircle()
    np.testing.assert_allclose(tr.positions[0], tr.positions[-1], atol=1e-9)
    assert np.all((tr.positions[:, 2] > 0.23) & (tr.positions[:, 2] < 0.28))
    R = tr.rotation_matrices()
    np.testing.assert_allclose(R[:, 2, 2], 0.0, atol=1e-9)  # z_se horizontal: phi = pi/2


def test_y_shape_starts_with_a_constant_pitch_helix_along_y() -> None:
    """A-B: the tip advances along -y at a constant rate per radian turned round the trunk axis."""
    tr = y_shape()
    p = tr.positions
    on_helix = (p[:, 1] < -0.045) & (p[:, 1] > -0.085)
    ang = np.unwrap(np.arctan2(p[on_helix, 0], p[on_helix, 2] - 0.255))
    pitch = np.diff(p[on_helix, 1]) / np.diff(ang)
    assert np.ptp(pitch[np.isfinite(pitch)]) < 1e-6
    # Head normal to the tube: z_se points at the trunk axis.
    R = tr.rotation_matrices()[on_helix]
    radial = np.column_stack([p[on_helix, 0], np.zeros(on_helix.sum()), p[on_helix, 2] - 0.255])
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    np.testing.assert_allclose(np.einsum("ij,ij->i", R[:, :, 2], -radial), 1.0, atol=1e-6)
