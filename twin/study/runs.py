"""One run of a study, as a worker does it: a task in, one results.csv row out.

A worker keeps what runs share: its imports, and the planned courses (the mandrel loaded, OTP and
the arm's path) of every course it has met, keyed by what decides them. A study of 1,000 runs on
one course plans it once per worker. The row holds plain numbers, so the same task gives the same
row on any worker of any cluster (design.md §15).
"""

from __future__ import annotations

import hashlib
import math
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any

from twin.model.cell import Cell, nominal_cell
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import TwinError
from twin.model.pose_error import AXES
from twin.run.build import prepare
from twin.run.course import PlannedCourse
from twin.run.experiment import run_method
from twin.run.machine import computed_on
from twin.run.placement import ply_gaps
from twin.run.ply import prepare_ply
from twin.run.recording import record_paths
from twin.run.report import method_metrics, method_placements
from twin.run.scenario import Scenario
from twin.study.spec import RunTask, file_digest

__all__ = ["run_task", "METRIC_COLUMNS", "PLACEMENT_COLUMNS", "PLY_COLUMNS", "failed_row"]

_STATS = (("mae", "mae"), ("rmse", "rmse"), ("steady", "steady"), ("max", "max_abs"))
METRIC_COLUMNS = tuple(f"{col}_{a}" for col, _ in _STATS for a in AXES)
"""The relative error's metrics of the first course (mm, deg; design.md §10)."""
PLACEMENT_COLUMNS = ("placement_pct", "lateral_max_mm", "normal_max_mm")
"""The tow as laid: share of length within every tolerance [%], largest deviations [mm]."""
PLY_COLUMNS = ("ply_within_pct", "max_gap_mm", "max_overlap_mm")
"""A ply's gaps and overlaps (ply > 1 only)."""

_MAX_COURSES = 8
"""Planned courses a worker keeps (least recently used dropped first)."""
_planned: OrderedDict[str, list[PlannedCourse]] = OrderedDict()
_cell: list[Cell] = []


def _course_key(sc: Scenario) -> str:
    """What decides the planned courses: the course, the mandrel, the speed and the ply."""
    parts = (
        sc.trajectory,
        file_digest(sc.trajectory),
        sc.mandrel,
        file_digest(sc.mandrel),
        sc.mandrel_units,
        repr(sc.speed_mm_s),
        str(sc.ply),
        repr(sc.tow.tow_width_mm),
    )
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()


def _courses(sc: Scenario, cell: Cell) -> list[PlannedCourse]:
    key = _course_key(sc)
    if key in _planned:
        _planned.move_to_end(key)
        return _planned[key]
    courses = [p.planned for p in prepare_ply(sc, cell)]
    _planned[key] = courses
    while len(_planned) > _MAX_COURSES:
        _planned.popitem(last=False)
    return courses


def failed_row(message: str) -> dict[str, Any]:
    """A row for a run that did not finish: NaN metrics and the reason, and where it ran."""
    nan = math.nan
    row: dict[str, Any] = dict.fromkeys(METRIC_COLUMNS, nan)
    row |= dict.fromkeys(PLACEMENT_COLUMNS + PLY_COLUMNS, nan)
    row |= {"sim_s": nan, "wall_s": nan, "status": message, "computed_on": computed_on()}
    return row


def run_task(task: RunTask, record: str | None = None) -> dict[str, Any]:
    """Run one task; its metrics, wall time, status (``ok`` or the error's message) and the
    machine it ran on (``computed_on``, stored with the run, not a results.csv column). record:
    write the run as a cell log there (a ply's later courses beside it, ``_course<N>``)."""
    t0 = time.perf_counter()
    try:
        if not _cell:
            _cell.append(nominal_cell())
        cell = _cell[0]
        sc = task.scenario
        preps = [prepare(sc, planned, cell) for planned in _courses(sc, cell)]
        logs = [
            record_paths(Path(record), (task.method,), i)[task.method] if record else None
            for i in range(1, len(preps) + 1)
        ]
        runs = [
            {task.method: run_method(p, task.method, record=log)}
            for p, log in zip(preps, logs, strict=True)
        ]
    except TwinError as e:
        return failed_row(str(e).replace("\n", " "))
    except Exception as e:  # noqa: BLE001 (a study goes on past a failing point)
        return failed_row(f"internal error: {type(e).__name__}: {e}".replace("\n", " "))
    row = failed_row("ok")
    rel = method_metrics(runs[0][task.method].record)["relative"]
    for col, key in _STATS:
        for a in AXES:
            row[f"{col}_{a}"] = float(rel[key][a])
    placements = [method_placements(p, r) for p, r in zip(preps, runs, strict=True)]
    if placements[0]:
        s = placements[0][task.method].summary
        row["placement_pct"] = float(s["within_tolerance_pct"])
        row["lateral_max_mm"] = float(s["lateral_mm"]["max_abs"])
        row["normal_max_mm"] = float(s["normal_mm"]["max_abs"])
    if len(placements) > 1:
        g = ply_gaps([pl[task.method] for pl in placements], sc.tow).summary
        row["ply_within_pct"] = float(g["within_gap_overlap_pct"])
        row["max_gap_mm"] = float(g["max_gap_mm"])
        row["max_overlap_mm"] = float(g["max_overlap_mm"])
    row["sim_s"] = round(sum(len(r[task.method].record) for r in runs) * CONTROL_DT, 6)
    row["wall_s"] = round(time.perf_counter() - t0, 3)
    return row
