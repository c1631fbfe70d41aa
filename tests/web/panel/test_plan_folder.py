"""A course length that stops the run before the plan's first failure: the Plan preview says
where the run stops and that the failure lies after it, Run does not warn of it, and the status
says the plan fails only after the cut; uncut, all three name the failure (a real viser server
and a real plan of semicircle on d_prism, its report given one collision at sample 500)."""

from __future__ import annotations

import threading
from dataclasses import replace
from types import SimpleNamespace
from typing import Any

import pytest
import viser

from planner.feasibility import Finding, FindingKind
from twin.model.cell import nominal_cell
from twin.run.course import PlannedCourse, load_course, plan_course
from twin.run.scenario import Scenario
from twin.web.panel.context import PanelContext
from twin.web.panel.plan_folder import PlanFolder
from twin.web.panel.run_folder import RunFolder
from twin.web.session import Session

K_FAIL = 500
"""The sample of the collision given to the plan's report (t = 15 s at 30 ms)."""


@pytest.fixture(scope="module")
def planned() -> PlannedCourse:
    cell = nominal_cell()
    pc = plan_course(cell, load_course(Scenario(), cell), preview=True)
    assert pc.report is not None and pc.report.first_failure is None
    t = float(pc.plan.t[K_FAIL])
    hit = Finding(K_FAIL, t, FindingKind.COLLISION, "head digs 3.0 mm into the mandrel")
    return pc._replace(report=pc.report._replace(findings=[hit]))


def _session(planned: PlannedCourse, sc: Scenario) -> Any:
    """What Run's warning reads of a session."""
    return SimpleNamespace(
        latest=SimpleNamespace(status="ready", planned=planned),
        settings=SimpleNamespace(method="pblf", scenario=sc),
        lock=threading.Lock(),
    )


def test_a_cut_before_the_failure_is_said_and_not_warned_of(
    server: viser.ViserServer, planned: PlannedCourse
) -> None:
    """Cut at 5 s (sample 167 of 767), the failure at sample 500: the preview names the stop
    and the failure after it, Run has nothing to warn of, the status says 'only after the cut'."""
    ctx = PanelContext(server, nominal_cell(), scene=None)  # type: ignore[arg-type]
    folder = PlanFolder(ctx, server.gui)
    cut = Scenario(duration_s=5.0)
    n_run = cut.course_samples(len(planned.trajectory))
    assert n_run == 168
    folder.show_cut(planned, n_run)
    text = folder.cut.content
    assert text.startswith("**Course length**: the run stops at t = 5.01 s (sample 167)"), text
    assert "first failure (t = 15.00 s) lies after the cut: Run does not warn of it" in text
    assert RunFolder(ctx, server.gui, "pblf").run_warning(_session(planned, cut)) == ""
    status = Session._infeasible_note(
        SimpleNamespace(planned=planned, prep=SimpleNamespace(course_samples=n_run))  # type: ignore[arg-type]
    )
    assert status == "; the plan is NOT feasible only after the cut (collision at t = 15.00 s)"


def test_without_a_cut_the_failure_is_warned_of(
    server: viser.ViserServer, planned: PlannedCourse
) -> None:
    """The whole course runs: no course-length line, Run warns of sample 500, the status says
    the plan is NOT feasible."""
    ctx = PanelContext(server, nominal_cell(), scene=None)  # type: ignore[arg-type]
    folder = PlanFolder(ctx, server.gui)
    whole = Scenario()
    n = whole.course_samples(len(planned.trajectory))
    assert n == len(planned.trajectory)
    folder.show_cut(planned, n)
    assert folder.cut.content == ""
    warning = RunFolder(ctx, server.gui, "pblf").run_warning(_session(planned, whole))
    assert warning.startswith("The plan is NOT feasible (first at sample 500, t = 15.00 s"), warning
    status = Session._infeasible_note(
        SimpleNamespace(planned=planned, prep=SimpleNamespace(course_samples=n))  # type: ignore[arg-type]
    )
    assert status == "; plan NOT feasible: collision at t = 15.00 s (see Plan preview)"
    # A cut that reaches the failure: warned of again.
    reaches = replace(whole, duration_s=20.0)
    assert RunFolder(ctx, server.gui, "pblf").run_warning(_session(planned, reaches)) != ""
