"""The report of a run, one writer for every face: summary.json, per-method CSVs, errors.png.

The headless mode writes these files into its output folder; the web page offers the same
documents as downloads (``summary`` and ``runs_zip``). The schema is in design.md §12. Errors are
desired minus true (Eq. 35's sign), judged against the plant's truth; the measured versions are
what a real cell would see.
"""

from __future__ import annotations

import csv
import io
import json
import math
import threading
import zipfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from planner.surface import surface_of
from twin.control.registry import METHODS
from twin.model.control_interval import CONTROL_DT
from twin.model.pose_error import AXES, MM_DEG, pose_error_mm_deg
from twin.run.build import Prepared
from twin.run.course import PlannedCourse
from twin.run.error_plot import ErrorPlotter, draw_errors, error_curves
from twin.run.experiment import MethodRun
from twin.run.loop import Record
from twin.run.loop_stability import scenario_stability, stability_dict
from twin.run.machine import computed_on
from twin.run.metrics import error_stats, phase_masks, reduction_pct
from twin.run.options import scenario_values
from twin.run.phases import PHASES
from twin.run.placement import QUANTITIES, Placement, placement, ply_gaps

__all__ = [
    "SCHEMA",
    "CSV_COLUMNS",
    "method_metrics",
    "method_placements",
    "Courses",
    "summarize",
    "csv_text",
    "runs_zip",
    "write_report",
    "plan_document",
    "results_table",
]

SCHEMA = 8
"""Version of summary.json (2: the gains recorded by value; 3: the timing profile and the
controllers' latency replace latency_samples, speed and per-method stability are added; 4: the
tow, the ply and per-method placement and ply metrics are added; 5: the whole course's samples,
so that a cut course says so; 6: computed_on, the machine and arithmetic the run's last digits
depend on; 7: the scenario's joint motion; 8: the scenario block holds every option of the option
table by its name (``arm_error``, ``tow_width``, ...; twin.run.options), and the course's and
mandrel's names as ``course`` and ``mandrel_name``)."""

CSV_COLUMNS = (
    ["t_s", "phase"]
    + [f"desired_{a}" for a in AXES]
    + [f"true_{a}" for a in AXES]
    + [f"error_{a}" for a in AXES]
    + [f"measured_error_{a}" for a in AXES]
    + [f"leader_error_{a}" for a in AXES]
    + ["stage_deg", "stage_desired_deg", "dropout_platform", "dropout_head"]
    + ["arc_length_mm", *QUANTITIES]
)
"""Columns of <method>.csv (one row per control sample; poses in F_ref, mm and deg)."""


def method_metrics(rec: Record) -> dict[str, Any]:
    """Relative (true and measured) and leader metrics of one record."""
    masks = phase_masks(rec.t, rec.phase)
    rel = error_stats(pose_error_mm_deg(rec.p_rs_d, rec.p_rs_true), masks)
    rel_m = error_stats(pose_error_mm_deg(rec.p_rs_d, rec.p_rs_meas), masks)
    lead = error_stats(pose_error_mm_deg(rec.p_dp_plan, rec.p_p_true), masks)
    return {
        "relative": rel.as_dict(),
        "relative_measured": rel_m.as_dict(),
        "leader": lead.as_dict(),
        "dropouts": int(np.sum(rec.dropout.any(axis=1))),
    }


Courses = list[tuple[Prepared, dict[str, MethodRun]]]
"""A ply's further courses: each one's prepared runs and every method's run of it."""


def index_surfaces_meanwhile(preps: list[Prepared]) -> threading.Thread | None:
    """Start building the surface index of the courses' mandrels (``surface_of``: the
    placement's nearest-face search, 0.08-0.15 s for the D-prism) in a thread, so that it is
    ready when the report needs it; None when no course has a mandrel. Most of that work is
    numpy's operations on arrays of some 30,000 faces, which release the interpreter lock: beside
    a running loop the thread took 0.26-0.28 s here and the loop no measurable time. A failure is
    left for the report, which builds the index again and says what went wrong."""
    meshes = {id(m.mesh): m.mesh for p in preps if (m := p.planned.mandrel) is not None}
    if not meshes:
        return None

    def build() -> None:
        for mesh in meshes.values():
            try:
                surface_of(mesh)
            except Exception:  # noqa: BLE001 (the report meets it again and says so)
                return

    thread = threading.Thread(target=build, name="surface index", daemon=True)
    thread.start()
    return thread


def method_placements(prep: Prepared, results: dict[str, MethodRun]) -> dict[str, Placement]:
    """Each method's placement on the course's mandrel (empty when the course has none)."""
    mandrel = prep.planned.mandrel
    if mandrel is None:
        return {}
    surface = surface_of(mandrel.mesh)
    tow = prep.scenario.tow
    return {
        m: r.placement
        if r.placement is not None
        else placement(
            r.record.p_rs_d, r.record.p_rs_true, r.record.phase, surface, tow, CONTROL_DT
        )
        for m, r in results.items()
    }


def summarize(
    prep: Prepared,
    results: dict[str, MethodRun],
    more: Courses | None = None,
    *,
    placements: list[dict[str, Placement]] | None = None,
) -> dict[str, Any]:
    """The summary.json document (design.md §12). more: a ply's further courses (the scenario's
    own course is prep's); placements: each course's, if already computed."""
    sc = prep.scenario
    more = more or []
    if placements is None:
        placements = [method_placements(prep, results)] + [method_placements(p, r) for p, r in more]
    rec0 = next(iter(results.values())).record
    duration = float(len(rec0) * CONTROL_DT)
    methods: dict[str, dict[str, Any]] = {}
    for m, run in results.items():
        d = {"label": METHODS[m].label, **method_metrics(run.record)}
        wall = run.wall_s
        d["wall_s"] = None if wall is None else round(wall, 3)
        d["realtime_factor"] = None if not wall else round(duration / wall, 2)
        d["placement"] = placements[0][m].summary if m in placements[0] else None
        d["ply"] = None
        if len(placements) > 1 and all(m in pl for pl in placements):
            d["ply"] = ply_gaps([pl[m] for pl in placements], sc.tow).summary
            d["ply"]["relative_mae"] = [
                method_metrics(r[m].record)["relative"]["mae"] for _, r in [(prep, results), *more]
            ]
        methods[m] = d
    reductions: dict[str, dict[str, float]] = {}
    if "nonc" in methods:
        nonc = methods["nonc"]["relative"]
        for m in methods:
            if m == "nonc":
                continue
            rel = methods[m]["relative"]
            mp_, mo = reduction_pct(rel["mae"], nonc["mae"])
            rp_, ro = reduction_pct(rel["rmse"], nonc["rmse"])
            reductions[m] = {
                "mae_position": mp_,
                "mae_orientation": mo,
                "rmse_position": rp_,
                "rmse_orientation": ro,
            }
    planned = prep.planned
    return {
        "schema": SCHEMA,
        "scenario": {
            **scenario_values(sc, reported=True),
            "methods": list(results),
            "course": planned.trajectory.name,
            "mandrel_name": planned.mandrel.name if planned.mandrel else None,
            "controller_latency_ms": sc.assumed_latency_ms,
            "dt_s": CONTROL_DT,
            "course_samples": prep.course_samples,
            "course_whole_samples": len(planned.trajectory),
            "duration_s": duration,
            "steps": len(rec0),
        },
        "methods": methods,
        "reduction_vs_nonc_pct": reductions,
        "computed_on": computed_on(),
        "stability": stability_dict(
            scenario_stability(replace(sc, methods=tuple(results)), prep.nominal)
        ),
    }


def csv_text(rec: Record, laid: Placement | None = None) -> str:
    """One run as CSV text: ``CSV_COLUMNS``, one row per control sample (the placement columns
    empty outside the course, or without a mandrel)."""
    e = pose_error_mm_deg(rec.p_rs_d, rec.p_rs_true)
    extra = [[""] * (1 + len(QUANTITIES)) for _ in range(len(rec))]
    if laid is not None:
        for j, k in enumerate(laid.k):
            extra[k] = [f"{laid.arc_mm[j]:.6g}"] + [f"{laid.values[q][j]:.6g}" for q in QUANTITIES]
    em = pose_error_mm_deg(rec.p_rs_d, rec.p_rs_meas)
    el = pose_error_mm_deg(rec.p_dp_plan, rec.p_p_true)
    # Every number of a row as a Python float, made for all rows at once (the same values as
    # row by row: element-wise products; 6g of a float is 6g of the numpy scalar).
    numbers = np.hstack([rec.p_rs_d * MM_DEG, rec.p_rs_true * MM_DEG, e, em, el]).tolist()
    t, theta_true, theta_d = rec.t.tolist(), rec.theta_true.tolist(), rec.theta_d.tolist()
    phase, drop = rec.phase.tolist(), rec.dropout.astype(int).tolist()
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for i, row in enumerate(numbers):
        w.writerow(
            [f"{t[i]:.3f}", PHASES[phase[i]]]
            + [f"{v:.6g}" for v in row]
            + [
                f"{math.degrees(theta_true[i]):.6g}",
                f"{math.degrees(theta_d[i]):.6g}",
                *drop[i],
            ]
            + extra[i]
        )
    return out.getvalue()


def _csv_name(m: str, course: int) -> str:
    return f"{m}.csv" if course == 0 else f"{m}_course{course + 1}.csv"


def runs_zip(
    courses: list[dict[str, MethodRun]], placements: list[dict[str, Placement]] | None = None
) -> bytes:
    """Every method's CSV of every course in one zip archive (the web page's download)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for i, results in enumerate(courses):
            pl = placements[i] if placements else {}
            for m, run in results.items():
                z.writestr(_csv_name(m, i), csv_text(run.record, pl.get(m)))
    return buf.getvalue()


def write_report(
    out: Path,
    prep: Prepared,
    results: dict[str, MethodRun],
    more: Courses | None = None,
    plotter: ErrorPlotter | None = None,
) -> dict[str, Any]:
    """summary.json, <method>.csv (and <method>_course<N>.csv for a ply's further courses) and
    errors.png in out; returns the summary. With a plotter, errors.png is handed to it first
    (its helper process draws it while the rest is written; leaving the plotter waits for it)."""
    out.mkdir(parents=True, exist_ok=True)
    if plotter is not None:
        plotter.draw(out / "errors.png", results)
    courses = [(prep, results), *(more or [])]
    placements = [method_placements(p, r) for p, r in courses]
    summary = summarize(prep, results, more, placements=placements)
    (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=True))
    for i, (_, runs) in enumerate(courses):
        for m, run in runs.items():
            (out / _csv_name(m, i)).write_text(csv_text(run.record, placements[i].get(m)))
    if plotter is None:
        draw_errors(out / "errors.png", error_curves(results))
    return summary


def plan_document(planned: PlannedCourse) -> dict[str, Any]:
    """The plan.json document of a previewed course (units in the keys; design.md §12)."""
    report = planned.report
    if report is None:
        raise ValueError("plan_document needs a course planned with preview=True")
    plan = planned.plan
    ff = report.first_failure
    q0 = report.q_arm[0]
    return {
        "schema": 1,
        "trajectory": planned.trajectory.name,
        "mandrel": planned.mandrel.name if planned.mandrel else None,
        "dt_s": CONTROL_DT,
        "samples": len(planned.trajectory),
        "t_s": [round(float(t), 6) for t in plan.t],
        "theta_d_rad": [round(float(v), 9) for v in plan.theta_d],
        "p_dp": {
            "columns": ["x_m", "y_m", "z_m", "gamma_rad", "beta_rad", "alpha_rad"],
            "rows": [[round(float(v), 9) for v in row] for row in plan.p_dp],
        },
        "feasible": report.feasible,
        "first_failure": None
        if ff is None
        else {"k": ff.k, "t_s": round(ff.t, 6), "kind": str(ff.kind), "detail": ff.detail},
        "findings": [
            {"k": f.k, "t_s": round(f.t, 6), "kind": str(f.kind), "detail": f.detail}
            for f in report.findings
        ],
        "visible_reflectors": {
            "platform": report.visible[:, 0].tolist(),
            "head": report.visible[:, 1].tolist(),
        },
        "q_arm_start_rad": [round(float(v), 9) for v in q0] if np.all(np.isfinite(q0)) else None,
        "warnings": list(planned.warnings),
    }


def results_table(summary: dict[str, Any]) -> str:
    """A plain-text table of steady, course MAE and course RMSE in x, y, z [mm] per method."""
    lines = [
        "method    steady x/y/z [mm]            course MAE x/y/z [mm]         course RMSE x/y/z [mm]"
    ]
    for m, d in summary["methods"].items():
        rel = d["relative"]
        cols = [" ".join(f"{rel[k][a]:8.3f}" for a in AXES[:3]) for k in ("steady", "mae", "rmse")]
        lines.append(f"{m:8s} {cols[0]}   {cols[1]}   {cols[2]}")
    placed = {m: d["placement"] for m, d in summary["methods"].items() if d.get("placement")}
    if placed:
        lines.append(
            "method    placement: within tolerance   lateral max   normal max   "
            "lift-off / into part     (tow as laid)"
        )
        for m, p in placed.items():
            lines.append(
                f"{m:8s}   {p['within_tolerance_pct']:8.1f} %   {p['lateral_mm']['max_abs']:9.3f} mm"
                f"   {p['normal_mm']['max_abs']:8.3f} mm   {p['lift_off_pct']:5.1f} % / "
                f"{p['into_part_pct']:5.1f} %"
            )
    plies = {m: d["ply"] for m, d in summary["methods"].items() if d.get("ply")}
    if plies:
        lines.append(
            "method    ply: courses   max gap   max overlap   within gap/overlap tolerance"
        )
        for m, p in plies.items():
            lines.append(
                f"{m:8s}   {p['courses']:7d}   {p['max_gap_mm']:7.3f} mm   "
                f"{p['max_overlap_mm']:7.3f} mm   {p['within_gap_overlap_pct']:6.1f} %"
            )
    return "\n".join(lines)
