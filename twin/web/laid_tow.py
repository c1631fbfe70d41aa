"""What the page shows of the tow laid so far: the laid path, the tow ribbons on the part, the gaps
and overlaps of a ply, and the placement plot's deviations (design.md §10, §14).

The simulation thread owns one ``LaidTowView`` and feeds it the shown method's samples; the view
keeps what it has placed on the part so far (only the new samples are placed at each update) and
hands the scene and the panel immutable values (``LaidPath``, ``LaidTow``, ``PlacementPlot``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from planner.surface import surface_of
from twin.model.control_interval import CONTROL_DT
from twin.model.frames import T_from_pose
from twin.model.pose_error import pose_error_mm_deg
from twin.model.tow import TowSpec
from twin.run.loop import Sample
from twin.run.phases import COURSE
from twin.run.placement import QUANTITIES, CourseFrame, Deviations, gaps_between, tolerances
from twin.web.snapshot import GapMarks, LaidPath, LaidTow, PlacementPlot, TowRibbon

__all__ = ["LaidTowView", "LAID_EVERY"]

LAID_EVERY = 10
"""The laid course is re-made every this many samples while running."""

DoneCourses = Sequence[tuple[Any, dict[str, Any]]]
"""The ply's courses laid so far: (their ``Prepared``, every method's ``MethodRun``)."""


def _ribbon(devs: list[Deviations]) -> TowRibbon | None:
    """One ribbon of the deviations placed so far (None before the first)."""
    if not devs:
        return None
    return TowRibbon(
        np.concatenate([d.laid_ref for d in devs]),
        np.concatenate([d.across_ref for d in devs]),
        np.concatenate([d.normal_ref for d in devs]),
        {q: np.concatenate([d.values[q] for d in devs]) for q in QUANTITIES},
    )


class LaidTowView:
    """The laid course of the shown method, kept up to date sample by sample (simulation thread
    only; the values it hands out are immutable)."""

    def __init__(self) -> None:
        self.frame: CourseFrame | None = None
        """The course being laid, placed on its mandrel's surface (None: no mandrel)."""
        self.laid: LaidPath | None = None
        """The head's path along the course, with its error."""
        self.version = 0
        """Changes whenever ``laid`` does (the scene redraws the path then)."""
        self.tow: LaidTow | None = None
        """The tow ribbons on the part, the ply's gap marks."""
        self._ribbons_done: list[TowRibbon] = []
        self._marks: GapMarks | None = None
        self._devs: list[Deviations] = []
        self._devs_n = 0
        self._tow_method: str | None = None
        self._laid_n = -1
        self._laid_for: str | None = None

    def reset(self) -> None:
        """A fresh run: nothing laid."""
        self._ribbons_done = []
        self._marks = None
        self._set_laid(None, keep_tow=False)

    def start_course(self, frame: CourseFrame | None) -> None:
        """A course of the ply begins (frame: placed on its mandrel, None without one)."""
        self.frame = frame
        self._devs, self._devs_n = [], 0
        self._laid_n = -1  # the new course's samples count from 0 again

    def finish_course(self, tow: TowSpec) -> None:
        """The course just laid joins the finished ones (after a forced ``update``)."""
        if self.tow is not None and self.tow.ribbons:
            self._ribbons_done = list(self.tow.ribbons)
            self._update_marks(tow)

    def _set_laid(self, laid: LaidPath | None, keep_tow: bool) -> None:
        self.laid = laid
        if laid is None and not keep_tow:
            self.tow = None
            self._tow_method = None
        self.version += 1
        self._laid_n = -1 if laid is None else self._laid_n

    def _redo_done_ribbons(self, done: DoneCourses, shown: str, tow: TowSpec) -> None:
        """The finished courses' ribbons for the method now shown (Compare's choice changed)."""
        self._ribbons_done = []
        for prep, results in done:
            run = results.get(shown)
            mandrel = prep.planned.mandrel
            if run is None or mandrel is None:
                continue
            rec = run.record
            k = np.flatnonzero(rec.phase == COURSE)
            frame = CourseFrame(
                prep.planned.trajectory.poses[: prep.course_samples],
                surface_of(mandrel.mesh),
                prep.scenario.tow,
                CONTROL_DT,
            )
            rib = _ribbon([frame.deviations(np.arange(len(k)), rec.p_rs_true[k])])
            if rib is not None:
                self._ribbons_done.append(rib)
        self._update_marks(tow)

    def _update_marks(self, tow: TowSpec) -> None:
        """Gaps and overlaps beyond tolerance between the finished neighbouring courses."""
        w = tow.tow_width_mm * 1e-3
        starts, ends, gap = [], [], []
        for A, B in zip(self._ribbons_done[:-1], self._ribbons_done[1:], strict=False):
            g, Q = gaps_between(A.laid_ref, A.across_ref, A.normal_ref, B.laid_ref, B.normal_ref, w)
            bad = np.isfinite(g) & ((g > tow.gap_tol_mm) | (g < -tow.overlap_tol_mm))
            # From A's edge to B's facing edge, across the gap (or the doubled strip).
            edge_a = A.laid_ref[bad] + 0.5 * w * A.across_ref[bad]
            edge_b = Q[bad] - 0.5 * w * A.across_ref[bad]
            starts.append(edge_a)
            ends.append(edge_b)
            gap.append(g[bad] > 0)
        self._marks = None
        if starts and sum(len(x) for x in starts):
            self._marks = GapMarks(np.vstack(starts), np.vstack(ends), np.concatenate(gap))

    def _update_tow(
        self, course: list[Sample], shown: str, done: DoneCourses, tow: TowSpec
    ) -> None:
        """Place the shown method's new course samples on the part; the tow snapshot."""
        frame = self.frame
        if frame is None:
            self.tow = None
            return
        if self._tow_method != shown:
            self._tow_method = shown
            self._devs, self._devs_n = [], 0
            self._redo_done_ribbons(done, shown, tow)
        n = min(len(course), len(frame))
        if n > self._devs_n:
            j = np.arange(self._devs_n, n)
            poses = np.array([course[i].p_rs_true for i in j])
            self._devs.append(frame.deviations(j, poses))
            self._devs_n = n
        current = _ribbon(self._devs)
        ribbons = (*self._ribbons_done, *([current] if current is not None else []))
        self.tow = LaidTow(tuple(ribbons), tolerances(tow), tow.tow_width_mm * 1e-3, self._marks)

    def placement_plot(self, tow: TowSpec, course_no: int) -> PlacementPlot | None:
        """The shown method's deviations along the course being laid (course_no: from 1)."""
        if self.frame is None or not self._devs:
            return None
        arc = np.concatenate([d.arc_mm for d in self._devs])
        values = {q: np.concatenate([d.values[q] for d in self._devs]) for q in QUANTITIES}
        return PlacementPlot(arc, values, tolerances(tow), course_no, self._tow_method or "")

    def update(
        self,
        samples: list[Sample],
        shown: str,
        running: bool,
        done: DoneCourses,
        tow: TowSpec,
        force: bool = False,
    ) -> None:
        """Take the shown method's samples (while running, once ``LAID_EVERY`` new ones have come,
        unless forced or another method is now shown)."""
        n = len(samples)
        # Another method shown (Compare's choice): its own tow, whatever its sample count.
        force = force or self._laid_for != shown
        if not force and (n == self._laid_n or (running and 0 <= n - self._laid_n < LAID_EVERY)):
            return
        self._laid_n = n
        self._laid_for = shown
        course = [x for x in samples if x.phase >= COURSE]
        self._update_tow([x for x in course if x.phase == COURSE], shown, done, tow)
        if len(course) < 2:
            if self.laid is not None or self.tow is not None:
                self._set_laid(None, keep_tow=bool(done))
            return
        pts = np.array([T_from_pose(x.p_rs_true)[:3, 3] for x in course])
        e = pose_error_mm_deg(
            np.array([x.p_rs_d for x in course]), np.array([x.p_rs_true for x in course])
        )
        self._set_laid(LaidPath(pts, np.linalg.norm(e[:, :3], axis=1)), keep_tow=bool(done))
        self._laid_n = n
