"""twin/run/report.py through a headless run: summary.json schema, CSVs, plot (design.md §12)."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from tests.cli import run_app
from twin.control.registry import METHODS
from twin.run.machine import computed_on
from twin.run.options import options
from twin.run.report import CSV_COLUMNS, SCHEMA

AXES = {"x_mm", "y_mm", "z_mm", "gamma_deg", "beta_deg", "alpha_deg"}
STATS = {"mae", "rmse", "std", "max_abs", "steady"}


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    r = run_app(
        "run", "--preset", "paper-sim", "--duration", "1.5", "--seed", "2", "--out", str(out)
    )
    assert r.returncode == 0, r.stderr
    return out


def test_summary_json_matches_the_schema(report: Path) -> None:
    """Every key of summary.json is there, with the per-axis metrics of every method."""
    s = json.loads((report / "summary.json").read_text())
    assert s["schema"] == SCHEMA == 8
    assert s["computed_on"] == computed_on()
    sc = s["scenario"]
    saved = {o.name for o in options() if o.saved}
    assert set(sc) == saved | {
        "course", "mandrel_name", "controller_latency_ms", "dt_s", "course_samples",
        "course_whole_samples", "duration_s", "steps",
    }  # fmt: skip
    assert {"arm_error", "tow_width", "timing", "gains", "settle", "hold"} <= saved
    assert sc["tow_width"] == 6.35 and sc["ply"] == 1 and sc["course"] == "semicircle"
    assert sc["joint_motion"] == "kinematic"
    assert sc["timing"]["profile"] == "ideal" and sc["timing"]["latency_ms"] == 0  # paper-sim's
    assert set(s["stability"]) == set(METHODS)
    for st in s["stability"].values():
        assert isinstance(st["stable"], bool) and st["spectral_radius"] > 0
        assert st["latency_margin_ms"] is None or st["latency_margin_ms"] >= 0
    assert sc["gains"]["preset"] == "sim" and sc["gains"]["values"]["k_s1"] == 0.23
    assert sc["methods"] == list(METHODS) and sc["course_samples"] == 51
    assert sc["course_whole_samples"] > 51  # the run's --duration cut the course
    assert sc["preset"] == "paper-sim" and sc["dt_s"] == 0.03 and sc["seed"] == 2
    assert set(sc["calib_error"]) == {"x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg"}
    assert sc["duration_s"] == pytest.approx(sc["settle"] + 1.5 + 0.03 + sc["hold"], abs=0.031)
    assert set(s["methods"]) == set(METHODS)
    for key, m in s["methods"].items():
        assert m["label"] == METHODS[key].label
        for part in ("relative", "relative_measured", "leader"):
            assert set(m[part]) == STATS
            for st in STATS:
                assert set(m[part][st]) == AXES
        assert isinstance(m["dropouts"], int) and m["wall_s"] > 0 and m["realtime_factor"] > 0
        p = m["placement"]
        for q in ("lateral_mm", "normal_mm", "fiber_angle_deg", "tilt_deg"):
            assert set(p[q]) == {"mae", "rmse", "max_abs"}
        assert 0 <= p["within_tolerance_pct"] <= 100
        assert set(p["worst"]) == {"sample", "arc_length_mm", "quantity", "value", "tolerance"}
        assert m["ply"] is None
    assert set(s["reduction_vs_nonc_pct"]) == {"pblf", "pblf_ff", "sots"}
    for r in s["reduction_vs_nonc_pct"].values():
        assert set(r) == {"mae_position", "mae_orientation", "rmse_position", "rmse_orientation"}


def test_csv_and_plot_are_written(report: Path) -> None:
    """One CSV per method with one row per sample and the documented columns; errors.png exists."""
    s = json.loads((report / "summary.json").read_text())
    for m in s["methods"]:
        with (report / f"{m}.csv").open() as f:
            rows = list(csv.reader(f))
        assert rows[0] == CSV_COLUMNS and len(rows) - 1 == s["scenario"]["steps"]
        i = CSV_COLUMNS.index("lateral_mm")
        course = [r for r in rows[1:] if r[1] == "course"]
        assert course and all(r[i] != "" for r in course)
        assert all(r[i] == "" for r in rows[1:] if r[1] != "course")
    assert (report / "errors.png").stat().st_size > 10_000


def test_a_ply_writes_each_course_and_its_gaps(tmp_path: Path) -> None:
    """--ply 2 runs two courses: a CSV per method and course, and the ply's gap figures."""
    r = run_app(
        "run", "--preset", "paper-sim", "--methods", "pblf_ff", "--ply", "2",
        "--duration", "2", "--out", str(tmp_path),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    ply = s["methods"]["pblf_ff"]["ply"]
    assert ply["courses"] == 2 and ply["max_gap_mm"] >= 0 and ply["max_overlap_mm"] >= 0
    assert 0 <= ply["within_gap_overlap_pct"] <= 100 and len(ply["per_course"]) == 2
    assert (tmp_path / "pblf_ff.csv").exists() and (tmp_path / "pblf_ff_course2.csv").exists()
    assert "ply: courses" in r.stdout


def _course_on(mesh: object) -> SimpleNamespace:
    """A prepared course as far as the surface index looks: its mandrel's mesh (or none)."""
    return SimpleNamespace(
        planned=SimpleNamespace(mandrel=None if mesh is None else SimpleNamespace(mesh=mesh))
    )


def test_the_surface_index_is_built_beside_the_run_once_per_mandrel(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The thread builds each mandrel's surface index once (two courses on one mandrel: one
    index), and the report's ``surface_of`` then finds it made; no mandrel: no thread."""
    import planner.surface as surface
    from twin.model.triangles import TriangleArrays
    from twin.run.report import index_surfaces_meanwhile

    made: list[int] = []

    class Counted(surface.Surface):
        def __init__(self, *a: Any, **k: Any) -> None:
            made.append(1)
            super().__init__(*a, **k)

    monkeypatch.setattr(surface, "Surface", Counted)
    mesh = TriangleArrays(
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * 0.1,
        np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]),
    )
    thread = index_surfaces_meanwhile([_course_on(mesh), _course_on(mesh)])
    assert thread is not None
    thread.join(timeout=30)
    assert made == [1]
    assert isinstance(surface.surface_of(mesh), Counted) and made == [1]
    assert index_surfaces_meanwhile([_course_on(None)]) is None


def test_a_mesh_the_index_cannot_use_fails_in_the_report_not_in_the_thread(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A mesh without faces: the thread ends quietly (no traceback from it); building the index
    again, as the report does, raises the mesh error with its message."""
    import threading

    from planner.surface import surface_of
    from twin.model.errors import MeshError
    from twin.model.triangles import TriangleArrays
    from twin.run.report import index_surfaces_meanwhile

    raised: list[BaseException | None] = []
    monkeypatch.setattr(threading, "excepthook", lambda args: raised.append(args.exc_value))
    empty = TriangleArrays(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    thread = index_surfaces_meanwhile([_course_on(empty)])
    assert thread is not None
    thread.join(timeout=30)
    assert raised == []
    with pytest.raises(MeshError, match="no faces"):
        surface_of(empty)


def test_the_page_s_results_text_reads_a_real_summary(report: Path) -> None:
    """The Results folder's text (twin/web/results_view.py) renders the summary.json a run
    writes: it reads the keys the report writes, not keys of an older schema."""
    from twin.web.results_view import results_markdown

    text = results_markdown(json.loads((report / "summary.json").read_text()))
    assert text.startswith("**Course**: semicircle on d\\_prism, cut after 1.5 s of its")
    assert "; settle 3 s and hold 3 s." in text.splitlines()[0]
