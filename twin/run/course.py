"""A scenario's course: the trajectory and mandrel it names, and their plan, made once per load.

``load_course`` reads the built-ins or the files; ``plan_course`` runs OTP (Eq. 19-31), follows
the arm along the whole course from the start configurations the feasibility preview knows (so
the start chosen survives the course, design.md §8) and, when asked, runs the full preview. A
course is planned once and then shared by every method, every scenario setting that does not
change it (errors, gains, seeds), the headless report and the web page.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from planner.courses import BUILTIN_TRAJECTORIES, builtin_trajectory
from planner.feasibility import (
    ArmSweep,
    FeasibilityReport,
    arm_course,
    check_feasibility,
    follower_setpoints,
)
from planner.mandrel_io import FORMATS as MESH_FORMATS
from planner.mandrel_io import MandrelPlacement, load_mandrel_file
from planner.mandrels import BUILTIN_MANDRELS, Mandrel, builtin_mandrel
from planner.otp import OtpParams, Plan, plan_otp
from planner.trajectory import RelativeTrajectory
from planner.trajectory_io import load_trajectory
from twin.model.cell import Cell
from twin.model.errors import CourseError, ScenarioError, shown_path
from twin.model.identity_cache import IdentityCache
from twin.run.scenario import Scenario

__all__ = [
    "Course",
    "PlannedCourse",
    "scenario_trajectory",
    "scenario_mandrel",
    "load_course",
    "plan_course",
    "PlanProgress",
    "NO_MANDREL",
]

Vec = NDArray[np.float64]
NO_MANDREL = ("", "none")
"""Mandrel names that mean: no part on the chuck."""


class Course(NamedTuple):
    """What a plan is made from."""

    trajectory: RelativeTrajectory
    """Head tip in F_ref, at the control interval."""
    mandrel: Mandrel | None
    """The part on the chuck (None: none)."""
    warnings: tuple[str, ...] = ()
    """What the loaders noticed but accepted (a mesh that is not watertight)."""


class PlannedCourse(NamedTuple):
    """A course with its OTP plan and the arm's path along it (nominal cell)."""

    course: Course
    """The course itself."""
    plan: Plan
    """Stage and leader plan (OTP)."""
    arm: ArmSweep
    """The arm's joint path from the start chosen (NaN after a failure)."""
    report: FeasibilityReport | None
    """The full feasibility preview, if it was asked for."""

    @property
    def trajectory(self) -> RelativeTrajectory:
        """The course's trajectory."""
        return self.course.trajectory

    @property
    def mandrel(self) -> Mandrel | None:
        """The course's mandrel."""
        return self.course.mandrel

    @property
    def description(self) -> str:
        """'semicircle on d_prism'."""
        m = self.mandrel.name if self.mandrel else "no mandrel"
        return f"{self.trajectory.name} on {m}"

    @property
    def warnings(self) -> tuple[str, ...]:
        """The loaders' warnings, and where the nominal arm fails on the course (if it does)."""
        out = list(self.course.warnings)
        f = self.arm.failure
        if f is not None and np.all(np.isfinite(self.arm.q[0])):
            out.append(
                f"trajectory {self.trajectory.name}: the nominal arm fails at sample {f[0]} ({f[1]}); "
                "the run goes ahead (the feasibility preview shows where and why)"
            )
        return tuple(out)

    def q_arm0(self) -> Vec:
        """(6,) the arm's start [rad]; ``CourseError`` if it cannot reach the first set-point."""
        q0 = self.arm.q[0]
        if not np.all(np.isfinite(q0)):
            why = self.arm.failure[2] if self.arm.failure else "no IK solution"
            raise CourseError(
                f"trajectory {self.trajectory.name}: the arm cannot reach its first set-point ({why}); "
                "the feasibility preview lists the findings"
            )
        return np.array(q0, dtype=float)


def scenario_trajectory(sc: Scenario) -> RelativeTrajectory:
    """The trajectory a scenario names: a built-in course, or a .csv/.json file."""
    name = sc.trajectory
    if name in BUILTIN_TRAJECTORIES:
        if sc.speed_mm_s is None:
            return builtin_trajectory(name)
        return builtin_trajectory(name, speed=sc.speed_mm_s * 1e-3)
    if Path(name).suffix.lower() not in (".csv", ".json"):
        raise ScenarioError(
            "trajectory",
            f"trajectory {shown_path(name)} is neither a built-in ({', '.join(BUILTIN_TRAJECTORIES)}) "
            "nor a .csv/.json file",
        )
    if sc.speed_mm_s is not None:
        raise ScenarioError(
            "speed_mm_s",
            "speed_mm_s: a speed applies to built-in and section courses; a file's own times "
            "set its speed (stretch them to slow it down)",
        )
    return load_trajectory(name)


def scenario_mandrel(sc: Scenario, cell: Cell) -> tuple[Mandrel | None, tuple[str, ...]]:
    """The mandrel a scenario names (built-in, mesh file or none) and the loader's warnings."""
    if sc.mandrel in BUILTIN_MANDRELS:
        return builtin_mandrel(sc.mandrel, cell), ()
    if sc.mandrel in NO_MANDREL:
        return None, ()
    if Path(sc.mandrel).suffix.lower().lstrip(".") not in MESH_FORMATS:
        raise ScenarioError(
            "mandrel",
            f"mandrel {shown_path(sc.mandrel)} is neither a built-in "
            f"({', '.join((*BUILTIN_MANDRELS, 'none'))}) nor a mesh file "
            f"({', '.join('.' + f for f in MESH_FORMATS)})",
        )
    loaded = load_mandrel_file(sc.mandrel, cell, MandrelPlacement(units=sc.mandrel_units))
    return loaded.mandrel, tuple(loaded.warnings)


def load_course(sc: Scenario, cell: Cell) -> Course:
    """The trajectory (built-in or file) and mandrel (built-in, file or none) a scenario names."""
    return Course(scenario_trajectory(sc), *scenario_mandrel(sc, cell))


PlanProgress = Callable[[str, float], None]
"""progress(stage, fraction of the stage done): stages 'arm path' and 'feasibility'. It may raise
to stop the planning (the web page cancels a superseded load this way)."""


_PLANNED: IdentityCache[dict[tuple[str, bytes, bool], PlannedCourse]] = IdentityCache(kept=4)
"""Planned courses by cell and mesh (held), then by the trajectory's name and numbers."""
_PLANNED_PER_MESH = 8
"""At most this many courses kept per cell and mesh (the most recent)."""


def plan_course(
    cell: Cell, course: Course, *, preview: bool = False, progress: PlanProgress | None = None
) -> PlannedCourse:
    """OTP, the arm's path along the course and (with preview) the whole feasibility preview.

    The same course (the same trajectory, by name and numbers, on the same mandrel mesh object
    and cell object) is planned once per process: planning is deterministic, and the web twin's
    visitors all start on the default course (each visitor's twin was ready 2.4 s after its page
    connected, planning it again). The plan's arrays are made read-only, since they are shared."""
    mesh = course.mandrel.mesh if course.mandrel else None
    traj = course.trajectory
    key = (traj.name, _fingerprint(traj), preview)
    kept = _PLANNED.get(lambda c, m: {}, cell, mesh)
    hit = kept.get(key)
    if hit is None:
        hit = _read_only(_plan_course(cell, course, preview, progress))
        kept[key] = hit
        for old in list(kept)[:-_PLANNED_PER_MESH]:
            kept.pop(old, None)
    report = hit.report  # its own list of findings: a caller may add to it
    if report is not None:
        report = report._replace(findings=list(report.findings))
    return hit._replace(course=course, report=report)


def _fingerprint(traj: RelativeTrajectory) -> bytes:
    digest = hashlib.blake2b(np.ascontiguousarray(traj.t).tobytes(), digest_size=20)
    digest.update(np.ascontiguousarray(traj.poses).tobytes())
    return digest.digest()


def _read_only(planned: PlannedCourse) -> PlannedCourse:
    """planned with every array of its plan, arm path and report made read-only."""
    parts: list[object] = [*planned.plan, *planned.arm]
    if planned.report is not None:
        parts += [planned.report.q_arm, planned.report.q_cranks, planned.report.visible]
    for a in parts:
        if isinstance(a, np.ndarray):
            a.flags.writeable = False
    return planned


def _plan_course(
    cell: Cell, course: Course, preview: bool, progress: PlanProgress | None
) -> PlannedCourse:
    traj = course.trajectory

    def stage(name: str) -> Callable[[float], None] | None:
        return None if progress is None else (lambda f: progress(name, f))

    plan = plan_otp(traj, OtpParams())
    arm = arm_course(cell, follower_setpoints(cell, traj, plan), progress=stage("arm path"))
    report = None
    if preview:
        mesh = course.mandrel.mesh if course.mandrel else None
        report = check_feasibility(cell, traj, plan, mesh, arm=arm, progress=stage("feasibility"))
    return PlannedCourse(course, plan, arm, report)
