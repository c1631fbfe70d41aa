"""Loading and planning one course beside the simulation thread, so that it never waits
(design.md §14).
"""

from __future__ import annotations

import threading

from planner.mandrels import Mandrel
from planner.ply import ply_courses
from planner.surface import surface_of
from planner.trajectory import RelativeTrajectory
from twin.model.cell import Cell
from twin.model.errors import TwinError
from twin.run.bug_log import log_bug
from twin.run.course import (
    Course,
    PlannedCourse,
    plan_course,
    scenario_mandrel,
    scenario_trajectory,
)
from twin.run.scenario import Scenario

__all__ = ["PlanJob"]


class _SupersededError(Exception):
    """Raised inside a planning job's progress callback when the job was cancelled."""


class PlanJob:
    """Loading and planning one course in a thread of its own, so the simulation never waits.

    The job owns the pybullet client of its feasibility preview; the simulation thread keeps
    its own plants. ``cancel()`` stops it at its next progress call (every 200 samples).
    """

    def __init__(
        self,
        cell: Cell,
        scenario: Scenario,
        traj: RelativeTrajectory | None,
        mandrel: Mandrel | None,
    ) -> None:
        self._cell = cell
        self._sc = scenario
        self._traj = traj
        self._mandrel = mandrel
        self._cancel = threading.Event()
        self.stage = "loading the course"
        """What the job is doing now."""
        self.fraction = 0.0
        """How far into that stage [0, 1]."""
        self.result: PlannedCourse | None = None
        """The planned course, once done."""
        self.ply: list[PlannedCourse] = []
        """A ply's further courses, planned (empty for ply 1), once done."""
        self.error: str | None = None
        """Why it failed (a domain error's message), once done."""
        self.done = threading.Event()
        self.note = ""
        """Said after the progress in the status line (why a command waits)."""
        self._thread = threading.Thread(target=self._run, name="planning", daemon=True)
        self._thread.start()

    def cancel(self) -> None:
        """Stop at the next progress call; the result is dropped."""
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        """cancel() was called."""
        return self._cancel.is_set()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the thread to end."""
        self._thread.join(timeout)

    def _progress(self, stage: str, fraction: float) -> None:
        if self._cancel.is_set():
            raise _SupersededError
        self.stage, self.fraction = stage, fraction

    def _run(self) -> None:
        try:
            mandrel = self._mandrel
            warnings: tuple[str, ...] = ()
            if mandrel is None:
                mandrel, warnings = scenario_mandrel(self._sc, self._cell)
            traj = self._traj if self._traj is not None else scenario_trajectory(self._sc)
            course = Course(traj, mandrel, warnings)
            self._progress("arm path", 0.0)
            first = plan_course(self._cell, course, preview=True, progress=self._progress)
            n = self._sc.ply
            if n > 1 and mandrel is not None:
                self._progress(f"ply: offsetting {n - 1} course(s)", 0.0)
                trajs = ply_courses(
                    traj, surface_of(mandrel.mesh), n, self._sc.tow.tow_width_mm * 1e-3
                )
                for i, t in enumerate(trajs[1:], start=2):

                    def step(stage: str, f: float, i: int = i) -> None:
                        self._progress(f"ply course {i} of {n}: {stage}", f)

                    self.ply.append(
                        plan_course(self._cell, Course(t, mandrel, warnings), progress=step)
                    )
            if mandrel is not None:
                surface_of(mandrel.mesh)  # built here, not on the simulation thread at Reset
            self.result = first
        except _SupersededError:
            pass
        except TwinError as e:
            self.error = str(e)
        except Exception as e:  # a bug: say so on the page rather than leave it planning
            self.error = f"internal error while planning ({type(e).__name__}: {e})"
            log_bug("planning", e)
        finally:
            self.done.set()
