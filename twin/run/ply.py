"""A scenario's ply: its course and the courses laid beside it, each planned and prepared.

``prepare_ply(sc)`` returns one ``Prepared`` per course: the scenario's own course first, then
``sc.ply - 1`` more, each one tow width across the surface from the last (``planner.ply``), each
with its own OTP plan and arm path. Every method then runs every course, one after another, as a
cell lays a ply; ``twin.run.report`` sums up what the as-laid tows make of it.
"""

from __future__ import annotations

from pathlib import Path

from planner.ply import ply_courses
from planner.surface import surface_of
from twin.model.cell import Cell, nominal_cell
from twin.model.errors import ScenarioError
from twin.run.build import Prepared, prepare
from twin.run.course import Course, PlanProgress, load_course, plan_course
from twin.run.experiment import MethodRun, Progress, run_methods
from twin.run.recording import record_paths
from twin.run.scenario import Scenario

__all__ = ["prepare_ply", "run_ply"]


def prepare_ply(
    sc: Scenario,
    cell: Cell | None = None,
    *,
    preview: bool = False,
    progress: PlanProgress | None = None,
) -> list[Prepared]:
    """One prepared run per course of the scenario's ply (one course when ``sc.ply`` is 1)."""
    cell = cell or nominal_cell()
    base = load_course(sc, cell)
    if sc.ply > 1 and base.mandrel is None:
        raise ScenarioError("ply", "ply: a ply is laid on a mandrel; choose one (or ply 1)")
    trajs = [base.trajectory]
    if sc.ply > 1:
        assert base.mandrel is not None
        surface = surface_of(base.mandrel.mesh)
        trajs = ply_courses(base.trajectory, surface, sc.ply, sc.tow.tow_width_mm * 1e-3)
    out = []
    for traj in trajs:
        course = Course(traj, base.mandrel, base.warnings)
        out.append(prepare(sc, plan_course(cell, course, preview=preview, progress=progress), cell))
    return out


def run_ply(
    preps: list[Prepared],
    methods: tuple[str, ...] | None = None,
    *,
    parallel: bool = True,
    progress: Progress | None = None,
    record: Path | None = None,
) -> list[dict[str, MethodRun]]:
    """Every method on every course of the ply, course after course (record: each method's
    cell log of each course, named by ``twin.run.recording.record_paths``)."""
    out = []
    for i, p in enumerate(preps, start=1):
        keys = p.scenario.methods if methods is None else methods
        paths = record_paths(record, keys, i) if record is not None else None
        out.append(run_methods(p, methods, parallel=parallel, progress=progress, record=paths))
    return out
