"""planner/feasibility.py: the preview passes the built-ins and names the first failing sample."""

from __future__ import annotations

import numpy as np
import pytest

from planner.courses import builtin_trajectory
from planner.feasibility import check_feasibility
from planner.mandrels import builtin_mandrel
from planner.otp import plan_otp
from planner.trajectory import RelativeTrajectory
from twin.model.cell import Cell


@pytest.mark.parametrize(("name", "mandrel"), [("semicircle", "d_prism"), ("y_shape", "y_shape")])
def test_builtin_courses_are_feasible_end_to_end(cell: Cell, name: str, mandrel: str) -> None:
    """Both paper courses pass every check in the nominal cell, with both objects in view."""
    tr = builtin_trajectory(name)
    rep = check_feasibility(cell, tr, plan_otp(tr), builtin_mandrel(mandrel, cell).mesh)
    assert rep.feasible, rep.first_failure
    assert np.all(np.isfinite(rep.q_arm))
    assert rep.visible.min() >= 4


def test_a_course_two_metres_up_is_unreachable_from_its_first_sample(cell: Cell) -> None:
    """The semicircle lifted by 2 m is infeasible: 'unreachable' at sample 0, with the tip position."""
    tr = builtin_trajectory("semicircle")
    lifted = tr.poses.copy()
    lifted[:, 2] += 2.0
    high = RelativeTrajectory(tr.t, lifted, "lifted")
    rep = check_feasibility(cell, high, plan_otp(high), builtin_mandrel("d_prism", cell).mesh)
    assert not rep.feasible
    ff = rep.first_failure
    assert ff is not None and ff.k == 0 and ff.kind == "unreachable"
    assert "mm in F_pb" in ff.detail and "out of the arm's reach" in ff.detail


def test_a_leader_pose_out_of_its_workspace_is_reported(cell: Cell) -> None:
    """A plan that lifts the platform 0.3 m reports 'leader_workspace' naming the leg."""
    tr = builtin_trajectory("semicircle")
    plan = plan_otp(tr)
    p = plan.p_dp.copy()
    p[100:, 2] += 0.3
    rep = check_feasibility(cell, tr, plan._replace(p_dp=p), builtin_mandrel("d_prism", cell).mesh)
    ff = rep.first_failure
    assert (
        ff is not None
        and ff.k == 100
        and ff.kind == "leader_workspace"
        and "6-RSS leg" in ff.detail
    )


def test_a_course_inside_the_mandrel_is_a_collision(cell: Cell) -> None:
    """The semicircle pushed 20 mm into the D-prism makes the head body dig into it."""
    tr = builtin_trajectory("semicircle")
    R = tr.rotation_matrices()
    inside = tr.poses.copy()
    inside[:, :3] += 0.03 * R[:, :, 2]  # along z_se, into the surface
    deep = RelativeTrajectory(tr.t, inside, "deep")
    rep = check_feasibility(cell, deep, plan_otp(deep), builtin_mandrel("d_prism", cell).mesh)
    kinds = {f.kind for f in rep.findings}
    assert "collision" in kinds
    assert any("into the mandrel" in f.detail for f in rep.findings)
