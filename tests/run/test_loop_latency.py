"""twin/run/loop.py under a real cell's timing: PBLF-FF keeps its accuracy through latency, and
what a wrongly configured latency costs it."""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from planner.mandrels import builtin_mandrel
from planner.section_course import course_from_section
from planner.trajectory_io import save_csv, save_json
from twin.model.cell import Cell
from twin.model.timing import TIMING_PROFILES
from twin.run import Scenario, prepare_scenario, run_methods, summarize

CELL = TIMING_PROFILES["cell"]
AXES = ("x_mm", "y_mm", "z_mm")


def _rmse_mm(trajectory: str, mandrel: str, latency_ms: int, assumed_ms: int | None = None):  # type: ignore[no-untyped-def]
    sc = Scenario.from_preset(
        "paper-sim",
        trajectory=trajectory,
        mandrel=mandrel,
        timing=CELL.with_changes(latency_ms=latency_ms),
        controller_latency_ms=assumed_ms,
        methods=("pblf_ff",),
    )
    prep = prepare_scenario(sc)
    rel = summarize(prep, run_methods(prep, parallel=False))["methods"]["pblf_ff"]["relative"]
    return [rel["rmse"][a] for a in AXES]


@pytest.mark.parametrize("course", ["semicircle", "y_shape"])
def test_pblf_ff_stays_under_0_3_mm_with_150_ms_of_latency(course: str) -> None:
    """With the cell's drives and 150 ms of measurement latency PBLF-FF's course RMSE stays
    below 0.3 mm on every axis of both built-in courses."""
    mandrel = "d_prism" if course == "semicircle" else "y_shape"
    assert max(_rmse_mm(course, mandrel, 150)) < 0.3


@pytest.mark.parametrize(("height_m", "suffix"), [(0.20, ".csv"), (0.30, ".json")])
def test_uploaded_courses_of_the_same_kind_keep_it_too(
    tmp_path: Path, cell: Cell, height_m: float, suffix: str
) -> None:
    """Courses cut round the D-prism at two other heights, loaded from CSV and JSON files at the
    same 20 mm/s, stay below 0.3 mm RMSE per axis with 150 ms of latency."""
    mesh = builtin_mandrel("d_prism", cell).mesh
    traj = course_from_section(mesh, np.array([0.0, 0.0, height_m]), np.array([0.0, 0.0, 1.0]))
    path = tmp_path / f"section{suffix}"
    (save_csv if suffix == ".csv" else save_json)(traj, path)
    assert max(_rmse_mm(str(path), "d_prism", 150)) < 0.3


def test_a_latency_30_ms_off_its_setting_costs_accuracy_but_not_stability() -> None:
    """Configured for 30 ms but meeting 0 or 60 ms (and for 150 ms meeting 120 or 180), PBLF-FF
    stays stable and under 0.6 mm RMSE per axis on the semicircle, worse than when matched."""
    cases = [(true_ms, off) for true_ms in (30, 150) for off in (0, -30, 30)]
    # Six whole runs, independent: on every core at once (the suite itself runs one test at a time).
    with ProcessPoolExecutor(os.cpu_count() or 1, mp_context=mp.get_context("spawn")) as pool:
        futures = {
            (t, off): pool.submit(_rmse_mm, "semicircle", "d_prism", t + off, t) for t, off in cases
        }
        worst = {case: max(f.result()) for case, f in futures.items()}
    for true_ms in (30, 150):
        matched = worst[(true_ms, 0)]
        for off in (-30, 30):
            wrong = worst[(true_ms, off)]
            assert matched < wrong < 0.6, (true_ms, off, matched, wrong)
