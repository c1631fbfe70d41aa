"""A study's outputs, written from its stored runs: results.csv, study.json and the plots.

results.csv has one row per (point, method, seed) in the study's order: ``point``, every swept
option in its own column named as in the study file (values as written there), ``method``,
``seed``, the relative error's metrics of design.md §10, the placement figures when the course
lies on a mandrel, the ply's when it has more than one course, ``sim_s``, ``wall_s`` and
``status``. Runs not finished (an interrupted study) have no row yet.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from twin.files import NotTextError, UntrustedFileError, read_text
from twin.run.machine import machine_counts
from twin.study.spec import Point, RunTask, StudySpec, written
from twin.study.store import ResultStore

if TYPE_CHECKING:
    from twin.study.plots import Figure

__all__ = [
    "write_results",
    "Written",
    "read_results",
    "previous_study",
    "STUDY_SCHEMA",
    "result_columns",
]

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


class Written(NamedTuple):
    """What ``write_results`` wrote."""

    failed: int
    """Runs whose status is not ``ok``."""
    computed_on: dict[str, int]
    """Finished runs per machine and library set they were computed on
    (``twin.run.machine.computed_on``; runs stored by an older version have none)."""


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    return str(v)


def previous_study(out: Path) -> dict[str, Any] | None:
    """The study.json already in ``out`` (None if there is none or it cannot be read)."""
    try:
        doc = json.loads((out / "study.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return doc if isinstance(doc, dict) else None


def write_results(
    spec: StudySpec,
    points: list[Point],
    tasks: list[RunTask],
    store: ResultStore,
    out: Path,
    meta: dict[str, Any] | Callable[[], dict[str, Any]],
    previous: dict[str, Any] | None = None,
    draw_all: Callable[[Sequence[Figure]], list[bytes]] | None = None,
) -> Written:
    """Write results.csv, the plots and study.json; the failed runs and where the runs were
    computed. meta: study.json's further fields, or what makes them once the plots are written
    (the study's timings). previous: the study.json that was there (``previous_study``): its
    plots that this study does not draw are removed, so the folder shows one study only.
    draw_all: draws the plots elsewhere (``write_plots``)."""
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
    computed_on = machine_counts(rows)
    from twin.study.plots import write_plots

    plots = write_plots(spec, rows, out, draw_all)
    old_plots = (previous or {}).get("plots")
    for name in old_plots if isinstance(old_plots, list) else []:
        if isinstance(name, str) and name not in plots and re.fullmatch(r"[\w.\-]+\.png", name):
            (out / name).unlink(missing_ok=True)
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
        "computed_on": computed_on,
        **(meta() if callable(meta) else meta),
    }
    (out / "study.json").write_text(json.dumps(doc, indent=1))
    return Written(failed, computed_on)


_RERUN = "run the study again with --out on this folder to rewrite it"
_DOC_FIELDS: dict[str, tuple[type | tuple[type, ...], str]] = {
    "points": (int, "a whole number"),
    "runs": (int, "a whole number"),
    "finished": (int, "a whole number"),
    "failed": (int, "a whole number"),
    "swept": (list, "a list of option names"),
    "plots": (list, "a list of PNG file names"),
    "study_file": (str, "a path"),
}
"""study.json fields the reader shows, and what each must be."""
_OPTIONAL_FIELDS: dict[str, tuple[type | tuple[type, ...], str]] = {
    "wall_s": ((int, float), "a number of seconds"),
    "engine": (str, "text"),
    "interrupted": (bool, "true or false"),
    "seeds": (list, "a list of whole numbers"),
}
"""study.json fields the reader shows when present (an older study may lack them)."""

STUDY_JSON_CAP_BYTES = 16 << 20
"""The largest study.json read (its study file's text included)."""
RESULTS_CSV_CAP_BYTES = 256 << 20
"""The largest results.csv read (a million rows of a few hundred bytes)."""


def _overlong_integer(text: str) -> str:
    """Where study.json holds the integer json refused as too long to convert."""
    m = re.search(rf"\d{{{sys.get_int_max_str_digits() or 4300},}}", text)
    if m is None:
        return "study.json: not valid JSON (a number it cannot convert)"
    line = text.count("\n", 0, m.start()) + 1
    column = m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1
    return (
        f"study.json, line {line}, column {column}: an integer of {len(m.group()):,} digits, "
        "longer than any a study writes"
    )


def read_results(
    folder: Path, root: Path | None = None
) -> tuple[dict[str, Any], list[dict[str, str]]]:
    """A results folder's study.json and results.csv rows. ``FileNotFoundError`` when one is
    missing; ``ValueError`` naming the file (and line, field or column) and the fix when one is
    not what a study writes, is not a regular file, is too large, or (through a link) lies
    outside ``root`` (by default the folder itself); other ``OSError`` as raised."""
    root = folder if root is None else root
    text = ""
    try:
        text = read_text(folder / "study.json", STUDY_JSON_CAP_BYTES, root=root, name="study.json")
        doc = json.loads(text)
    except NotTextError:
        raise ValueError(f"study.json is not UTF-8 text; {_RERUN}") from None
    except UntrustedFileError as e:
        raise ValueError(str(e)) from None
    except json.JSONDecodeError as e:
        raise ValueError(
            f"study.json, line {e.lineno}, column {e.colno}: not valid JSON ({e.msg}); {_RERUN}"
        ) from None
    except RecursionError:
        raise ValueError(f"study.json is nested too deeply to be a study's; {_RERUN}") from None
    except ValueError:  # json's own for an integer longer than Python converts (4,300 digits)
        raise ValueError(f"{_overlong_integer(text)}; {_RERUN}") from None
    if not isinstance(doc, dict) or doc.get("schema") != STUDY_SCHEMA:
        raise ValueError(f"study.json is not a study's (schema {STUDY_SCHEMA}); {_RERUN}")
    for field, (kind, what) in _DOC_FIELDS.items():
        v = doc.get(field)
        if not isinstance(v, kind) or isinstance(v, bool):
            raise ValueError(f"study.json, field {field}: must be {what}; {_RERUN}")
    for field, (kind, what) in _OPTIONAL_FIELDS.items():
        v = doc.get(field)
        if v is not None and (
            not isinstance(v, kind) or (isinstance(v, bool) and kind is not bool)
        ):
            raise ValueError(f"study.json, field {field}: must be {what}; {_RERUN}")
    if not all(isinstance(x, str) for x in doc["swept"] + doc["plots"]):
        raise ValueError(f"study.json, fields swept and plots: must hold names (text); {_RERUN}")
    seeds = doc.get("seeds")
    if seeds is not None and not all(isinstance(x, int) and not isinstance(x, bool) for x in seeds):
        raise ValueError(
            f"study.json, field seeds: must be {_OPTIONAL_FIELDS['seeds'][1]}; {_RERUN}"
        )
    rows = _read_rows(folder / "results.csv", root)
    return doc, rows


def _read_rows(path: Path, root: Path) -> list[dict[str, str]]:
    """results.csv's rows, checked: the columns a study writes, one field per column, numbers
    where a finished run has metrics."""
    need = ("point", "method", "status", *(f"rmse_{a}" for a in ("x_mm", "y_mm", "z_mm")))
    try:
        text = read_text(path, RESULTS_CSV_CAP_BYTES, root=root, name=path.name)
    except NotTextError:
        raise ValueError(f"results.csv is not UTF-8 text; {_RERUN}") from None
    except UntrustedFileError as e:
        raise ValueError(str(e)) from None
    try:
        with io.StringIO(text, newline="") as f:
            reader = csv.DictReader(f)
            header = reader.fieldnames or []
            missing = [c for c in need if c not in header]
            if missing:
                raise ValueError(
                    f"results.csv lacks the column(s) {', '.join(missing)} that a study writes; "
                    f"{_RERUN}"
                )
            rows = []
            for row in reader:
                line = reader.line_num
                if None in row or None in row.values():
                    raise ValueError(
                        f"results.csv, line {line}: not one field per column of the header; "
                        f"{_RERUN}"
                    )
                if row["status"] == "ok":
                    for c in need[3:]:
                        try:
                            float(row[c])
                        except ValueError:
                            raise ValueError(
                                f"results.csv, line {line}, column {c}: {row[c][:40]!r} is not a "
                                f"number; {_RERUN}"
                            ) from None
                rows.append(row)
    except csv.Error as e:
        raise ValueError(f"results.csv cannot be read as CSV ({e}); {_RERUN}") from None
    return rows
