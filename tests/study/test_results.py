"""twin/study/results.py: a results folder that is not what a study writes is refused with the
file, the line, field or column, and the fix, never read half-way."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from twin.study.results import STUDY_SCHEMA, read_results

DOC = {
    "schema": STUDY_SCHEMA,
    "study_file": "s.toml",
    "points": 1,
    "runs": 1,
    "finished": 1,
    "failed": 0,
    "swept": ["latency_ms"],
    "plots": [],
}
CSV = "point,latency_ms,method,seed,rmse_x_mm,rmse_y_mm,rmse_z_mm,status\n0,30,pblf,0,0.1,0.2,0.3,ok\n"


def _folder(tmp_path: Path, doc: object = DOC, csv: str | bytes = CSV) -> Path:
    (tmp_path / "study.json").write_text(doc if isinstance(doc, str) else json.dumps(doc))
    if isinstance(csv, bytes):
        (tmp_path / "results.csv").write_bytes(csv)
    else:
        (tmp_path / "results.csv").write_text(csv)
    return tmp_path


def test_a_study_s_folder_reads(tmp_path: Path) -> None:
    """The minimal folder a study writes gives its document and rows."""
    doc, rows = read_results(_folder(tmp_path))
    assert doc["points"] == 1 and rows == [
        {
            "point": "0",
            "latency_ms": "30",
            "method": "pblf",
            "seed": "0",
            "rmse_x_mm": "0.1",
            "rmse_y_mm": "0.2",
            "rmse_z_mm": "0.3",
            "status": "ok",
        }
    ]


@pytest.mark.parametrize(
    ("doc", "csv", "message"),
    [
        ("{x", CSV, "study.json, line 1, column 2: not valid JSON"),
        ("[" * 100_000 + "]" * 100_000, CSV, "study.json is nested too deeply"),
        ({**DOC, "schema": 2}, CSV, "study.json is not a study's (schema 1)"),
        ({**DOC, "plots": 5}, CSV, "study.json, field plots: must be a list of PNG file names"),
        ({**DOC, "swept": [1]}, CSV, "study.json, fields swept and plots: must hold names"),
        ({"schema": STUDY_SCHEMA}, CSV, "study.json, field points: must be a whole number"),
        (DOC, "a,b\n1,2\n", "results.csv lacks the column(s) point, method, status, rmse_x_mm"),
        (DOC, CSV + "1,30,pblf,0,0.1,0.2,0.3,ok,extra\n", "results.csv, line 3: not one field"),
        (DOC, CSV + "1\n", "results.csv, line 3: not one field per column"),
        (DOC, CSV.replace("0.1", "abc"), "results.csv, line 2, column rmse_x_mm: 'abc' is not"),
        (DOC, CSV + '2,30,pblf,0,"' + "x" * 200_000 + '",0,0,ok\n', "cannot be read as CSV"),
        (DOC, b"point,method\xff\n", "results.csv is not UTF-8 text"),
    ],
)
def test_a_broken_folder_is_refused_by_file_and_place(
    tmp_path: Path, doc: object, csv: str | bytes, message: str
) -> None:
    """Each broken file gives one ValueError that names it, where, and how to fix it."""
    with pytest.raises(ValueError) as e:
        read_results(_folder(tmp_path, doc, csv))
    assert message in str(e.value) and "run the study again" in str(e.value), str(e.value)
