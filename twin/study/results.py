"""A study's outputs, written from its stored runs: results.csv, study.json and the plots.

results.csv has one row per (point, method, seed) in the study's order: ``point``, every swept
option in its own column named as in the study file (values as written there), ``method``,
``seed``, the relative error's metrics of design.md §10, the placement figures when the course
lies on a mandrel, the ply's when it has more than one course, ``sim_s``, ``wall_s`` and
``status``. Runs not finished (an interrupted study) have no row yet.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from twin.study.spec import Point, RunTask, StudySpec, written
from twin.study.store import ResultStore

__all__ = ["write_results", "read_results", "STUDY_SCHEMA", "result_columns"]

STUDY_SCHEMA = 1
"""Version of study.json's layout."""


def result_columns(spec: StudySpec, placement: bool, ply: bool) -> list[str]:
    """results.csv's columns."""
    from twin.study.runs import METRIC_COLUMNS, PLACEMENT_COLUMNS, PLY_COLUMNS

    cols = ["point", *spec.swept, "method", "seed", *METRIC_COLUMNS]
    if placement:
        cols += PLACEMENT_COLUMNS
    if ply:
        cols += PLY_COLUMNS
    return [*cols, "sim_s", "wall_s", "status"]


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    return str(v)


def write_results(
    spec: StudySpec,
    points: list[Point],
    tasks: list[RunTask],
    store: ResultStore,
    out: Path,
    meta: dict[str, Any],
) -> int:
    """Write results.csv, study.json and the plots; the number of failed runs."""
    by_id = {p.id: p for p in points}
    rows = []
    for t in tasks:
        r = store.get(t.key)
        if r is None:
            continue
        swept = {k: written(by_id[t.point].values[k]) for k in spec.swept}
        rows.append({"point": t.point, **swept, "method": t.method, "seed": t.seed, **r})
    placement = any(t.scenario.mandrel not in ("", "none") for t in tasks)
    ply = any(t.scenario.ply > 1 for t in tasks)
    cols = result_columns(spec, placement, ply)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".results.csv.tmp"
    with tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c, math.nan)) for c in cols])
    tmp.replace(out / "results.csv")
    failed = sum(1 for r in rows if r.get("status") != "ok")
    from twin.study.plots import write_plots

    plots = write_plots(spec, rows, out)
    doc = {
        "schema": STUDY_SCHEMA,
        "study_file": str(spec.path),
        "study_text": spec.text,
        "points": len(points),
        "runs": len(tasks),
        "finished": len(rows),
        "failed": failed,
        "swept": spec.swept,
        "seeds": list(spec.seeds),
        "plots": plots,
        **meta,
    }
    (out / "study.json").write_text(json.dumps(doc, indent=1))
    return failed


def read_results(folder: Path) -> tuple[dict[str, Any], list[dict[str, str]]]:
    """A results folder's study.json and results.csv rows (``OSError``/``ValueError`` if it is
    not one)."""
    doc = json.loads((folder / "study.json").read_text())
    if not isinstance(doc, dict) or doc.get("schema") != STUDY_SCHEMA:
        raise ValueError("study.json is not a study's (schema 1)")
    with (folder / "results.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    return doc, rows
