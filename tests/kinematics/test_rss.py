"""twin/rss_kinematics.py: closed-form leg IK, Newton FK, workspace and error paths."""

from __future__ import annotations

import contextlib
import itertools

import numpy as np
import pytest

from twin.kinematics import rss
from twin.kinematics.rss import leg_points, rss_fk, rss_ik
from twin.model.cell import Cell, ParallelRobot
from twin.model.errors import JointLimitError, WorkspaceError
from twin.model.frames import T_from_pose, pose_from_T
from twin.native import kernel


def test_ik_then_fk_round_trip_over_the_workspace_box(cell: Cell) -> None:
    """Over z +-40 mm, beta +-0.26 rad and small x, y, gamma, alpha, FK(IK(p)) = p to 1e-9 m/rad."""
    lr = cell.leader
    h = lr.home_height_m
    worst = 0.0
    T_prev = None
    for dz, b, x, g, a in itertools.product(
        (-0.04, -0.02, 0, 0.02, 0.04),
        (-0.26, -0.13, 0, 0.13, 0.26),
        (-0.01, 0.01),
        (-0.05, 0.05),
        (-0.03, 0.03),
    ):
        p = np.array([x, -x, h + dz, g, b, a])
        q = rss_ik(lr, p)
        T = rss_fk(lr, q, T_prev)
        worst = max(worst, float(np.abs(pose_from_T(T) - p).max()))
        T_prev = T
    assert worst < 1e-9


def test_ik_satisfies_every_rod_length(cell: Cell) -> None:
    """At an IK solution every rod between crank tip and platform joint has its nominal length."""
    lr = cell.leader
    rng = np.random.default_rng(4)
    for _ in range(50):
        p = lr.home_pose + rng.uniform(
            [-0.02, -0.02, -0.04, -0.1, -0.26, -0.1], [0.02, 0.02, 0.04, 0.1, 0.26, 0.1]
        )
        q = rss_ik(lr, p)
        pts = leg_points(lr, q, T_from_pose(p))
        np.testing.assert_allclose(np.linalg.norm(pts.P - pts.C, axis=1), lr.rod_m, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(pts.C - pts.B, axis=1), lr.crank_m, atol=1e-12)


def test_out_of_workspace_names_the_leg(cell: Cell) -> None:
    """A platform 0.3 m above home raises WorkspaceError naming a leg, not NaN."""
    with pytest.raises(WorkspaceError, match=r"6-RSS leg \d"):
        rss_ik(cell.leader, [0, 0, cell.leader.home_height_m + 0.3, 0, 0, 0])


def test_crank_limit_names_the_crank_and_range() -> None:
    """With tight crank limits a tilted pose raises JointLimitError naming crank and range."""
    lr = ParallelRobot(crank_limits_rad=(-0.1, 0.1))
    with pytest.raises(
        JointLimitError, match=r"6-RSS crank \d: .* outside its range \[-5\.7, 5\.7\] deg"
    ):
        rss_ik(lr, [0, 0, lr.home_height_m, 0, 0.25, 0])


def test_fk_without_assembly_raises_workspace_error(cell: Cell) -> None:
    """Crank angles that no platform pose can close raise WorkspaceError."""
    q = np.array([1.4, -1.4, 1.4, -1.4, 1.4, -1.4])
    with pytest.raises(WorkspaceError, match="did not converge"):
        rss_fk(cell.leader, q)


def test_home_is_an_assembled_regular_pose(cell: Cell) -> None:
    """The home pose's IK returns cranks near horizontal and FK returns home."""
    q = rss_ik(cell.leader, cell.leader.home_pose)
    assert np.all(np.abs(q) < np.radians(10))
    np.testing.assert_allclose(
        pose_from_T(rss_fk(cell.leader, q)), cell.leader.home_pose, atol=1e-10
    )


@pytest.mark.skipif(kernel("rss").compiled is None, reason="the compiled module was not built")
def test_the_compiled_iteration_is_the_python_reference(cell: Cell) -> None:
    """Over 200 random crank sets near home, from guesses a step away (as the plant closes its
    loops) and from home, the compiled Newton iteration gives the Python one's pose to 1e-14 m and
    rad; crank angles with no assembly fail in both with the same error."""
    lr = cell.leader
    rng = np.random.default_rng(5)
    home = T_from_pose(lr.home_pose)
    for _ in range(200):
        p = lr.home_pose + rng.normal(0.0, [0.02, 0.02, 0.02, 0.05, 0.05, 0.1])
        q = rss_ik(lr, p)
        near = T_from_pose(p + rng.normal(0.0, 1e-3, 6))
        for guess in (near, home, None):
            fast = rss_fk(lr, q, guess)
            with kernel("rss").reference():
                ref = rss_fk(lr, q, guess)
            np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-14)
    messages = []
    for chosen in (contextlib.nullcontext(), kernel("rss").reference()):
        with chosen, pytest.raises(WorkspaceError) as e:
            rss_fk(lr, np.array([1.4, -1.4, 1.4, -1.4, 1.4, -1.4]))
        messages.append(str(e.value))
    assert messages[0] == messages[1]


def _both(f, *args, **kwargs) -> tuple[object, object]:  # type: ignore[no-untyped-def]
    """f's answers (or raised errors' type and message) with the compiled kinematics, then with
    the Python reference."""
    out = []
    for chosen in (contextlib.nullcontext(), kernel("rss").reference()):
        with chosen:
            try:
                out.append(f(*args, **kwargs))
            except (WorkspaceError, JointLimitError) as e:
                out.append((type(e), str(e)))
    return out[0], out[1]


@pytest.mark.skipif(kernel("rss").compiled is None, reason="the compiled module was not built")
def test_the_compiled_ik_and_rod_frames_are_the_python_reference(
    cell: Cell,
) -> None:
    """Over 300 random poses about home (some beyond the workspace) the compiled leg IK gives the
    Python one's crank angles to 1e-14 rad, or the same error, with and without the limit check;
    the compiled rod frames (crank tips and quaternions) equal the Python ones to 1e-14."""
    lr = cell.leader
    tight = ParallelRobot(crank_limits_rad=(-0.3, 0.3))
    rng = np.random.default_rng(6)
    errors, frames = set(), 0
    for _ in range(300):
        p = lr.home_pose + rng.normal(0.0, [0.05, 0.05, 0.08, 0.1, 0.2, 0.2])
        for robot, check in ((tight, True), (lr, True), (lr, False)):
            fast, ref = _both(rss_ik, robot, p, check_limits=check)
            if isinstance(ref, tuple):
                errors.add(ref[0])
                assert fast == ref
            else:
                np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-14)
        if not isinstance(ref, tuple):  # the nominal leader reaches p: its rods
            fast, ref = _both(rss.rod_frames, lr, ref, T_from_pose(p))
            np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-14)
            frames += 1
    assert errors == {WorkspaceError, JointLimitError}  # both failures were met
    assert frames > 200
    fast, ref = _both(rss_ik, lr, [np.nan, 0, 0.5, 0, 0, 0])
    assert fast == ref and ref[0] is WorkspaceError  # type: ignore[index]
