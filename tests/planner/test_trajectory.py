"""planner/trajectory.py: the trajectory object, its resampling and derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from planner.trajectory import RelativeTrajectory, TrajectoryError, TrajectoryLimits


def test_resample_interpolates_positions_and_slerps_orientation() -> None:
    """On a 30 ms grid positions are linear in time and orientations follow the geodesic."""
    t = np.array([0.0, 1.0])
    poses = np.array([[0.0, 0.0, 0.25, 0.0, 0.0, 0.0], [0.02, 0.0, 0.25, 0.5, 0.2, -0.1]])
    tr = RelativeTrajectory(t, poses).resample(0.03)
    assert len(tr) == 34 and tr.t[1] == pytest.approx(0.03)
    np.testing.assert_allclose(tr.positions[:, 0], 0.02 * tr.t, atol=1e-12)
    ref = Rotation.from_euler("ZYX", poses[:, 3:])
    mid = Rotation.from_euler("ZYX", tr.poses[17, 3:])
    expected = ref[0] * Rotation.from_rotvec((ref[0].inv() * ref[1]).as_rotvec() * tr.t[17])
    assert (mid.inv() * expected).magnitude() < 1e-9


def test_angles_stay_continuous_through_pi() -> None:
    """A yaw that passes pi is unwrapped, so its samples never jump by 2 pi."""
    t = np.linspace(0.0, 2.0, 21)
    g = np.linspace(math.pi - 0.5, math.pi + 0.5, 21)
    wrapped = (g + math.pi) % (2 * math.pi) - math.pi
    poses = np.column_stack([np.zeros((21, 2)), np.full(21, 0.25), wrapped, np.zeros((21, 2))])
    tr = RelativeTrajectory(t, poses).resample(0.03)
    assert np.max(np.abs(np.diff(tr.poses[:, 3]))) < 0.02  # 0.5 rad/s x 30 ms = 0.015
    assert tr.angle_steps_deg().max() < 1.0


def test_velocity_and_speed() -> None:
    """Constant velocity gives that velocity and speed everywhere."""
    t = np.linspace(0, 1, 11)
    poses = np.column_stack([0.02 * t, -0.01 * t, np.full(11, 0.25), np.zeros((11, 3))])
    tr = RelativeTrajectory(t, poses)
    np.testing.assert_allclose(tr.velocity(), np.tile([0.02, -0.01, 0.0], (11, 1)), atol=1e-12)
    np.testing.assert_allclose(tr.speed(), math.hypot(0.02, 0.01), atol=1e-12)
    assert tr.path_length() == pytest.approx(math.hypot(0.02, 0.01))


@pytest.mark.parametrize(
    ("t", "match"),
    [
        ([0.0], "at least 2 samples"),
        ([0.0, 0.0], "does not come after"),
        ([0.0, float("nan")], "finite"),
    ],
)
def test_bad_trajectories_raise(t: list[float], match: str) -> None:
    """Too few samples, non-increasing or non-finite times raise TrajectoryError."""
    with pytest.raises(TrajectoryError, match=match):
        RelativeTrajectory(np.array(t), np.zeros((len(t), 6)))


def test_a_course_longer_than_the_limit_is_refused_at_the_control_interval() -> None:
    """Two samples an hour apart are 120,001 samples at 30 ms: refused with the limit and the fix."""
    tr = RelativeTrajectory(np.array([0.0, 3600.0]), np.zeros((2, 6)) + [0, 0, 0.25, 0, 0, 0])
    with pytest.raises(
        TrajectoryError, match=r"120001 samples .* exceed the limit of 40000 \(20 min"
    ):
        tr.check_limits(TrajectoryLimits(), 0.03)


def test_times_whose_span_overflows_are_refused_and_so_are_endless_resamplings() -> None:
    """Times of -1e308 s and 1e308 s (their span overflows to infinity: an OverflowError came
    out of the sample count) are one TrajectoryError; a year of course is not resampled into
    a billion samples."""
    with pytest.raises(TrajectoryError, match=r"the times run from -1e\+308 s to 1e\+308 s"):
        RelativeTrajectory(np.array([-1e308, 1e308]), np.zeros((2, 6)))
    year = RelativeTrajectory(np.array([0.0, 3.2e7]), np.zeros((2, 6)))
    with pytest.raises(TrajectoryError, match=r"over 10,000,000 samples; split the course"):
        year.resample(0.03)
    with pytest.raises(TrajectoryError, match=r"exceed the limit of 40000"):
        year.check_limits(TrajectoryLimits(), 0.03)
    far = RelativeTrajectory(np.array([0.0, 1e300]), np.zeros((2, 6)))
    with pytest.raises(TrajectoryError, match=r"1e\+300 s of course is over 3.33e\+301 samples"):
        far.check_limits(TrajectoryLimits(), 0.03)
