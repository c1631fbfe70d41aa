"""Running the twin: scenarios, courses, the closed loop, metrics, experiments and reports.

Layer 6 of the twin (design.md §13), above the planner and the control methods. The usual path:

    sc = Scenario.from_preset("paper-sim", methods=("pblf_ff", "nonc"))
    prep = prepare_scenario(sc)            # course, plan, true cell: once
    results = run_methods(prep)            # one closed loop per method
    summary = summarize(prep, results)     # the numbers of summary.json

The names below are imported when first asked for, not with the package: a process that needs one
module of it (the helper that draws errors.png, a study worker's first task) then loads only that
module and what it imports, not the whole layer.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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

_HOME = {
    "Prepared": "twin.run.build",
    "build_loop": "twin.run.build",
    "prepare": "twin.run.build",
    "prepare_scenario": "twin.run.build",
    "sensing_config": "twin.run.build",
    "Course": "twin.run.course",
    "PlannedCourse": "twin.run.course",
    "load_course": "twin.run.course",
    "plan_course": "twin.run.course",
    "MethodRun": "twin.run.experiment",
    "run_method": "twin.run.experiment",
    "run_methods": "twin.run.experiment",
    "ClosedLoop": "twin.run.loop",
    "LoopConfig": "twin.run.loop",
    "Record": "twin.run.loop",
    "RunPlan": "twin.run.loop",
    "Sample": "twin.run.loop",
    "AxisStats": "twin.run.metrics",
    "error_stats": "twin.run.metrics",
    "phase_masks": "twin.run.metrics",
    "reduction_pct": "twin.run.metrics",
    "COURSE": "twin.run.phases",
    "HOLD": "twin.run.phases",
    "PHASES": "twin.run.phases",
    "SETTLE": "twin.run.phases",
    "CSV_COLUMNS": "twin.run.report",
    "csv_text": "twin.run.report",
    "method_metrics": "twin.run.report",
    "plan_document": "twin.run.report",
    "results_table": "twin.run.report",
    "runs_zip": "twin.run.report",
    "summarize": "twin.run.report",
    "write_report": "twin.run.report",
    "PRESETS": "twin.run.scenario",
    "Scenario": "twin.run.scenario",
    "field_range": "twin.run.scenario",
}
"""Each exported name and the module it comes from."""

__all__ = list(_HOME)


def __getattr__(name: str) -> Any:
    """An exported name, imported from its module at its first use (PEP 562)."""
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
