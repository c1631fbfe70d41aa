"""Running the twin: scenarios, courses, the closed loop, metrics, experiments and reports.

Layer 6 of the twin (design.md §13), above the planner and the control methods. The usual path:

    sc = Scenario.from_preset("paper-sim", methods=("pblf_ff", "nonc"))
    prep = prepare_scenario(sc)            # course, plan, true cell: once
    results = run_methods(prep)            # one closed loop per method
    summary = summarize(prep, results)     # the numbers of summary.json
"""

from twin.run.build import Prepared, build_loop, prepare, prepare_scenario, sensing_config
from twin.run.course import Course, PlannedCourse, load_course, plan_course
from twin.run.experiment import MethodRun, run_method, run_methods
from twin.run.loop import ClosedLoop, LoopConfig, Record, RunPlan, Sample
from twin.run.metrics import AxisStats, error_stats, phase_masks, reduction_pct
from twin.run.phases import COURSE, HOLD, PHASES, SETTLE
from twin.run.report import (
    CSV_COLUMNS,
    csv_text,
    method_metrics,
    plan_document,
    results_table,
    runs_zip,
    summarize,
    write_report,
)
from twin.run.scenario import PRESETS, Scenario, field_range

__all__ = [
    "Prepared",
    "build_loop",
    "prepare",
    "prepare_scenario",
    "sensing_config",
    "Course",
    "PlannedCourse",
    "load_course",
    "plan_course",
    "MethodRun",
    "run_method",
    "run_methods",
    "ClosedLoop",
    "LoopConfig",
    "Record",
    "RunPlan",
    "Sample",
    "AxisStats",
    "error_stats",
    "phase_masks",
    "reduction_pct",
    "COURSE",
    "HOLD",
    "PHASES",
    "SETTLE",
    "CSV_COLUMNS",
    "csv_text",
    "method_metrics",
    "plan_document",
    "results_table",
    "runs_zip",
    "summarize",
    "write_report",
    "PRESETS",
    "Scenario",
    "field_range",
]
