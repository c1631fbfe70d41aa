"""The course a log laid, and the cell to replay it against: from the log's header (course,
mandrel, speed, length) and a scenario file given beside it (``--scenario``: an identified cell,
say), never from the log's own recorded scenario, whose errors are the truth replay and
identification are there to find.

``desired_at`` gives the course's desired relative pose at any instant of the log's clock, as the
twin's loop holds it: the first pose before the course starts, the last after it ends, linear
between the plan's samples.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.logs import CellHeader, CellLog, CellLogError
from twin.model.cell import Cell, nominal_cell
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import TwinError
from twin.run.course import PlannedCourse, load_course, plan_course
from twin.run.options import scenario_from_values
from twin.run.scenario import Scenario

__all__ = ["LogCourse", "log_course", "header_course", "desired_at"]

Vec = NDArray[np.float64]


class LogCourse(NamedTuple):
    """What a log is replayed against."""

    scenario: Scenario
    """The cell (errors, timing) to replay against, with the log's course and mandrel."""
    nominal: Cell
    """The nominal cell (what a controller believes)."""
    planned: PlannedCourse
    """The log's course, planned on the nominal cell."""
    course_start_s: float
    """When the course starts on the log's clock [s]."""
    n_course: int
    """Course samples that ran."""


def log_course(log: CellLog, values: Mapping[str, Any] | None = None) -> LogCourse:
    """The log's course planned on the nominal cell, and the scenario of the cell to replay it
    against: ``values`` (a scenario file's) with the log's course, mandrel, speed and length
    (``CellLogError`` when the log's course cannot be planned)."""
    return header_course(log.header, log.source, values)


def header_course(h: CellHeader, source: str, values: Mapping[str, Any] | None = None) -> LogCourse:
    """As ``log_course``, from a log's header alone (a live stream's); source: for messages."""
    given = dict(values or {})
    given.pop("methods", None)  # the log's own method ran; the scenario's list means nothing here
    course: dict[str, Any] = {"trajectory": h.course, "mandrel": h.mandrel}
    if h.course_speed_mm_s is not None:
        course["speed"] = h.course_speed_mm_s
    if h.course_length_s is not None:
        course["duration"] = h.course_length_s
    for k in ("trajectory", "mandrel"):
        if k in given and str(given[k]) != course[k]:
            raise CellLogError(
                f"{source}: the scenario names {k} {given[k]!r}, the log {course[k]!r}; a log "
                "is replayed on its own course: leave it out of the scenario file"
            )
    try:
        sc = scenario_from_values({**given, **course})
        if h.method is not None and sc.methods != (h.method,):
            # A method this twin does not know matters not to a replay: the scenario's stays.
            with contextlib.suppress(TwinError):
                sc = replace(sc, methods=(h.method,))
        cell = nominal_cell()
        planned = plan_course(cell, load_course(sc, cell))
    except TwinError as e:
        raise CellLogError(f"{source}: the log's course cannot be planned here: {e}") from None
    n_course = sc.course_samples(len(planned.trajectory))
    _check_on_mandrel(h, source, planned)
    return LogCourse(sc, cell, planned, h.course_start_s, n_course)


OFF_MANDREL_MM = 5.0
"""A course whose path lies further than this from its mandrel's surface (median) is not of it."""


def _check_on_mandrel(h: CellHeader, source: str, planned: PlannedCourse) -> None:
    """The header's course must lie on the header's mandrel (a log of one course named with
    another's mandrel would be replayed against the wrong part)."""
    mandrel = planned.mandrel
    if mandrel is None:
        return
    from planner.surface import surface_of

    traj = planned.trajectory
    idx = np.linspace(0, len(traj) - 1, min(60, len(traj))).astype(int)
    d = surface_of(mandrel.mesh).closest(traj.positions[idx]).distance * 1e3
    off = float(np.median(np.abs(d)))
    if off > OFF_MANDREL_MM:
        raise CellLogError(
            f"{source}, header: the course {h.course!r} does not lie on the mandrel "
            f"{h.mandrel!r} (its path is {off:.1f} mm from the surface, median); name the "
            "mandrel the course was laid on, or the course laid on this mandrel"
        )


def desired_at(lc: LogCourse, t: Vec) -> Vec:
    """(N, 6) the course's desired relative pose p^d_r,s at times t (N,) of the log's clock
    [m, rad]: held at its ends, linear between its samples."""
    traj = lc.planned.trajectory
    x = np.clip((np.asarray(t, float) - lc.course_start_s) / CONTROL_DT, 0.0, lc.n_course - 1.0)
    j0 = np.floor(x).astype(int)
    j1 = np.minimum(j0 + 1, lc.n_course - 1)
    f = (x - j0)[:, None]
    poses = traj.poses
    return (1.0 - f) * poses[j0] + f * poses[j1]


def course_mask(lc: LogCourse, t: Vec) -> NDArray[np.bool_]:
    """(N,) the instants t that lie in the course phase."""
    end = lc.course_start_s + (lc.n_course - 1) * CONTROL_DT
    tt = np.asarray(t, float)
    return (tt >= lc.course_start_s - 1e-9) & (tt <= end + 1e-9)
