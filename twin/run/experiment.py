"""One scenario, several methods: plan, run (in parallel processes), score and report (SPEC 11).

``prepare`` builds the plan from the *nominal* cell (OTP and the arm's start configuration from the
feasibility preview) and the *true* cell from the scenario's injected errors; ``run_method`` runs
one method's closed loop; ``summarize`` scores the records; ``write_report`` writes summary.json,
one CSV per method and errors.png. The web twin's export calls the same functions.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing as mp
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh

from planner.feasibility import arm_course, follower_setpoints
from twin.control.gains import gains_preset
from twin.model.cell import Cell
from twin.model.injection import CalibrationError, random_arm_error, true_cell
from twin.run.cli import DT, Loaded, Scenario, UsageError, load_scenario
from twin.run.loop import ClosedLoop, LoopConfig, Record, RunPlan
from twin.run.metrics import AXES, error_stats, phase_masks, pose_errors, reduction_pct
from twin.sensing.observer import EncoderConfig, SensingConfig
from twin.sensing.sensor import SensorConfig

__all__ = ["Prepared", "prepare", "run_method", "summarize", "write_report", "run_experiment"]


class Prepared(NamedTuple):
    """What every method's run shares."""

    scenario: Scenario
    nominal: Cell
    true: Cell
    loaded: Loaded
    run_plan: RunPlan
    course_samples: int


def prepare(
    sc: Scenario, loaded: Loaded | None = None, q_arm0: np.ndarray | None = None
) -> Prepared:
    """Trajectory, mandrel, OTP plan, the arm's start, and the true cell of a scenario.

    loaded: an already loaded trajectory/mandrel/plan (the web twin's uploads); else from sc.
    q_arm0: the arm's start if a feasibility preview already chose it; else chosen here.
    """
    ld = loaded or load_scenario(sc)
    cell = ld.cell
    tr, plan = ld.trajectory, ld.plan
    q_start = q_arm0 if q_arm0 is not None and np.all(np.isfinite(q_arm0)) else _arm_start(cell, ld)
    rp = RunPlan(
        tr.poses.copy(), plan.theta_d.copy(), plan.p_dp.copy(), np.array(q_start, dtype=float)
    )
    cal = CalibrationError.from_mm_deg(*sc.calib_error_mm_deg)
    arm_err = random_arm_error(sc.arm_error_mm / 1e3, sc.seed) if sc.arm_error_mm > 0 else None
    n_course = (
        len(tr)
        if sc.duration_s is None
        else max(2, min(len(tr), int(round(sc.duration_s / DT)) + 1))
    )
    return Prepared(sc, cell, true_cell(cell, cal, arm_err), ld, rp, n_course)


def _arm_start(cell: Cell, ld: Loaded) -> np.ndarray:
    """The start configuration whose IK family survives the whole course (J4's range, SPEC 1)."""
    tr = ld.trajectory
    sweep = arm_course(cell, follower_setpoints(cell, tr, ld.plan), every=5)
    if not np.all(np.isfinite(sweep.q[0])):
        raise UsageError(
            f"trajectory {tr.name}: the arm cannot reach its first set-point ({sweep.failure[2] if sweep.failure else ''}); "
            "run --plan-only to see the feasibility findings"
        )
    if sweep.failure is not None:
        print(
            f"warning: trajectory {tr.name}: the nominal arm fails at sample {sweep.failure[0]} ({sweep.failure[1]}); "
            "the run goes ahead, see --plan-only",
            file=sys.stderr,
        )
    return sweep.q[0]


def sensing_config(sc: Scenario) -> SensingConfig:
    """The sensing chain a scenario asks for (noise scale, latency, dropouts, seed)."""
    sensor = SensorConfig(
        noise_scale=sc.noise_scale,
        latency_samples=sc.latency,
        dropout_prob=sc.dropout,
        seed=sc.seed,
    )

    return SensingConfig(sensor=sensor, encoder=EncoderConfig(seed=sc.seed), dt=DT)


def run_method(prep: Prepared, method: str, progress: bool = False) -> tuple[Record, float]:
    """One method's closed loop; returns its record and wall time [s]."""
    sc = prep.scenario
    mesh: trimesh.Trimesh | None = prep.loaded.mandrel.mesh if prep.loaded.mandrel else None
    cfg = LoopConfig(
        method=method, gains=gains_preset(sc.gains), settle_s=sc.settle_s, hold_s=sc.hold_s, dt=DT
    )
    t0 = time.perf_counter()
    loop = ClosedLoop(
        prep.true,
        prep.nominal,
        prep.run_plan,
        cfg,
        mandrel_mesh=mesh,
        sensing=sensing_config(sc),
        course_samples=prep.course_samples,
    )
    samples = []
    last = t0
    try:
        while not loop.done:
            samples.append(loop.step())
            now = time.perf_counter()
            if progress and now - last > 2.0:
                print(
                    f"  {method}: {loop.k}/{loop.n_total} samples ({100 * loop.k / loop.n_total:.0f} %)",
                    file=sys.stderr,
                    flush=True,
                )
                last = now
    finally:
        loop.close()
    return Record.from_samples(samples), time.perf_counter() - t0


def _worker(args: tuple[Prepared, str]) -> tuple[str, Record, float]:
    prep, method = args
    rec, wall = run_method(prep, method, progress=True)
    return method, rec, wall


def run_methods(
    prep: Prepared, methods: tuple[str, ...], parallel: bool = True
) -> dict[str, tuple[Record, float]]:
    """Every method's record and wall time; in parallel processes (one per core) when asked."""
    if parallel and len(methods) > 1 and (os.cpu_count() or 1) > 1:
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(
            max_workers=min(len(methods), os.cpu_count() or 1), mp_context=ctx
        ) as ex:
            out = {m: (r, w) for m, r, w in ex.map(_worker, [(prep, m) for m in methods])}
    else:
        out = {m: run_method(prep, m, progress=True) for m in methods}
    return {m: out[m] for m in methods}


def method_metrics(rec: Record) -> dict[str, object]:
    """Relative (true and measured) and leader metrics of one record."""
    masks = phase_masks(rec.t, rec.phase)
    rel = error_stats(pose_errors(rec.p_rs_d, rec.p_rs_true), masks)
    rel_m = error_stats(pose_errors(rec.p_rs_d, rec.p_rs_meas), masks)
    lead = error_stats(pose_errors(rec.p_dp_plan, rec.p_p_true), masks)
    return {
        "relative": rel.as_dict(),
        "relative_measured": rel_m.as_dict(),
        "leader": lead.as_dict(),
        "dropouts": int(np.sum(rec.dropout.any(axis=1))),
    }


def summarize(prep: Prepared, results: dict[str, tuple[Record, float]]) -> dict[str, object]:
    """The summary.json document of SPEC 11."""
    sc = prep.scenario
    rec0 = next(iter(results.values()))[0]
    duration = float(len(rec0.t) * DT)
    methods: dict[str, dict[str, object]] = {}
    for m, (rec, wall) in results.items():
        d = method_metrics(rec)
        d["wall_s"] = round(wall, 3)
        d["realtime_factor"] = round(duration / wall, 2) if wall > 0 else math.inf
        methods[m] = d
    reductions: dict[str, dict[str, float]] = {}
    if "nonc" in methods:
        nonc = methods["nonc"]["relative"]
        for m in methods:
            if m == "nonc":
                continue
            rel = methods[m]["relative"]
            mp_, mo = reduction_pct(rel["mae"], nonc["mae"])  # type: ignore[index]
            rp_, ro = reduction_pct(rel["rmse"], nonc["rmse"])  # type: ignore[index]
            reductions[m] = {
                "mae_position": mp_,
                "mae_orientation": mo,
                "rmse_position": rp_,
                "rmse_orientation": ro,
            }
    c = sc.calib_error_mm_deg
    return {
        "schema": 1,
        "scenario": {
            "preset": sc.preset,
            "trajectory": prep.loaded.trajectory.name,
            "mandrel": prep.loaded.mandrel.name if prep.loaded.mandrel else None,
            "calib_error": dict(
                zip(
                    ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg"),
                    map(float, c),
                    strict=True,
                )
            ),
            "arm_error_mm": sc.arm_error_mm,
            "noise_scale": sc.noise_scale,
            "latency_samples": sc.latency,
            "dropout": sc.dropout,
            "seed": sc.seed,
            "gains": sc.gains,
            "dt_s": DT,
            "settle_s": sc.settle_s,
            "hold_s": sc.hold_s,
            "duration_s": duration,
            "steps": len(rec0.t),
        },
        "methods": methods,
        "reduction_vs_nonc_pct": reductions,
    }


CSV_COLUMNS = (
    ["t_s", "phase"]
    + [f"desired_{a}" for a in AXES]
    + [f"true_{a}" for a in AXES]
    + [f"error_{a}" for a in AXES]
    + [f"measured_error_{a}" for a in AXES]
    + [f"leader_error_{a}" for a in AXES]
    + ["stage_deg", "stage_desired_deg", "dropout_platform", "dropout_head"]
)
"""Columns of DIR/<method>.csv (one row per control sample; poses in F_ref, mm and deg)."""


def _write_csv(path: Path, rec: Record) -> None:
    scale = np.array([1e3, 1e3, 1e3, *(3 * [180 / math.pi])])
    e = pose_errors(rec.p_rs_d, rec.p_rs_true)
    em = pose_errors(rec.p_rs_d, rec.p_rs_meas)
    el = pose_errors(rec.p_dp_plan, rec.p_p_true)
    names = ("settle", "course", "hold")
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for i in range(len(rec.t)):
            w.writerow(
                [f"{rec.t[i]:.3f}", names[rec.phase[i]]]
                + [f"{v:.6g}" for v in rec.p_rs_d[i] * scale]
                + [f"{v:.6g}" for v in rec.p_rs_true[i] * scale]
                + [f"{v:.6g}" for v in e[i]]
                + [f"{v:.6g}" for v in em[i]]
                + [f"{v:.6g}" for v in el[i]]
                + [
                    f"{math.degrees(rec.theta_true[i]):.6g}",
                    f"{math.degrees(rec.theta_d[i]):.6g}",
                    int(rec.dropout[i, 0]),
                    int(rec.dropout[i, 1]),
                ]
            )


def _plot(path: Path, results: dict[str, tuple[Record, float]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    for m, (rec, _) in results.items():
        e = pose_errors(rec.p_rs_d, rec.p_rs_true)
        el = pose_errors(rec.p_dp_plan, rec.p_p_true)
        axes[0].semilogy(rec.t, np.maximum(np.linalg.norm(e[:, :3], axis=1), 1e-4), label=m, lw=1)
        axes[1].semilogy(rec.t, np.maximum(np.linalg.norm(e[:, 3:], axis=1), 1e-4), label=m, lw=1)
        axes[2].plot(rec.t, np.linalg.norm(el[:, :3], axis=1), label=m, lw=1)
    rec0 = next(iter(results.values()))[0]
    for ax in axes:
        c = rec0.t[rec0.phase == 1]
        if len(c):
            ax.axvspan(c[0], c[-1], color="0.93", zorder=0)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("relative position error |e| [mm]")
    axes[1].set_ylabel("relative orientation error |e| [deg]")
    axes[2].set_ylabel("leader position error |e| [mm]")
    axes[2].set_xlabel("time [s] (shaded: course; before: settle; after: hold)")
    axes[0].legend(loc="upper right", ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_report(
    out: Path, prep: Prepared, results: dict[str, tuple[Record, float]]
) -> dict[str, object]:
    """summary.json, <method>.csv and errors.png in out; returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(prep, results)
    (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=True))
    for m, (rec, _) in results.items():
        _write_csv(out / f"{m}.csv", rec)
    _plot(out / "errors.png", results)
    return summary


def _table(summary: dict[str, object]) -> str:
    methods = summary["methods"]
    assert isinstance(methods, dict)
    lines = [
        "method    steady x/y/z [mm]            course MAE x/y/z [mm]         course RMSE x/y/z [mm]"
    ]
    for m, d in methods.items():
        rel = d["relative"]
        cols = [" ".join(f"{rel[k][a]:8.3f}" for a in AXES[:3]) for k in ("steady", "mae", "rmse")]
        lines.append(f"{m:8s} {cols[0]}   {cols[1]}   {cols[2]}")
    return "\n".join(lines)


def run_experiment(sc: Scenario, out: Path) -> int:
    """The headless run: prepare, run every method, write the report, print the table."""
    t0 = time.perf_counter()
    prep = prepare(sc)
    print(
        f"running {', '.join(sc.methods)} on {prep.loaded.trajectory.name} ({prep.course_samples} course samples)",
        file=sys.stderr,
        flush=True,
    )
    results = run_methods(prep, sc.methods)
    summary = write_report(out, prep, results)
    print(_table(summary))
    print(
        f"wrote {out / 'summary.json'}, {len(results)} CSV file(s) and errors.png in {time.perf_counter() - t0:.1f} s"
    )
    return 0
