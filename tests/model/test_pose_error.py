"""twin/model/pose_error.py: one function for one sample and for a run, wrapped, in display units."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.model.pose_error import pose_error, pose_error_mm_deg


def test_pose_errors_units_and_wrap() -> None:
    """Metres become mm, radians deg, and an angle error across pi is the short way round."""
    d = np.array([[0.001, 0, 0, math.pi - 0.01, 0, 0]])
    a = np.array([[0.0, 0, 0, -math.pi + 0.01, 0, 0]])
    e = pose_error_mm_deg(d, a)
    assert e[0, 0] == pytest.approx(1.0)
    assert e[0, 3] == pytest.approx(-math.degrees(0.02))


def test_one_sample_and_a_batch_agree() -> None:
    """The (6,) error of each row equals that row of the (N, 6) error, and inputs are not changed."""
    rng = np.random.default_rng(5)
    d, a = rng.uniform(-4, 4, (50, 6)), rng.uniform(-4, 4, (50, 6))
    d0 = d.copy()
    batch = pose_error(d, a)
    for i in range(50):
        np.testing.assert_array_equal(pose_error(d[i], a[i]), batch[i])
    np.testing.assert_array_equal(d, d0)
    assert np.all(batch[:, 3:] >= -math.pi) and np.all(batch[:, 3:] < math.pi)
