"""Benchmark: the closed loop's cost per sample, a headless run's start-up and its real-time factor.

Run: ``python -m tests.bench.bench_loop_cost`` (part of ``make bench``). Three kinds of line:

* ``loop_cost``: per method and timing profile (``cell``, ``ideal``) on the paper-sim semicircle,
  the wall time per 30 ms control sample of a whole run (settle, course, hold) built by
  ``build_loop``, median of ``RUNS`` runs, and the process CPU time per sample (less moved by
  other processes on a shared machine);
* ``startup``: ``python app.py --headless --out DIR --methods pblf`` timed from outside, from
  the process's start to its first loop sample, with the planning (``plan_course``, OTP and the
  feasibility sweep) inside that time reported apart; median of ``RUNS`` processes;
* ``end_to_end``: the same command's whole wall time (start-up, planning, the run, the report),
  median of ``RUNS`` processes, and the real-time factors: the course's duration, and the
  simulated duration with settle and hold, over that wall time.

This machine is shared: timings move by tens of percent between runs; the medians damp that.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from twin.control.registry import METHOD_KEYS
from twin.model.control_interval import CONTROL_DT
from twin.model.timing import TIMING_PROFILES
from twin.run.build import Prepared, build_loop, prepare_scenario
from twin.run.scenario import Scenario

RUNS = 3
"""Runs (or processes) per number; the median is reported."""
ROOT = Path(__file__).resolve().parents[2]
"""The repository (app.py's folder)."""

# Run in a fresh interpreter: times the process from its start to the first loop sample, and the
# planning inside that time, and prints them on stderr.
_CHILD = r"""
import sys, time
import twin.run.course as course
_plan = course.plan_course
planning = [0.0]
def _timed_plan(*a, **k):
    t = time.perf_counter()
    try:
        return _plan(*a, **k)
    finally:
        planning[0] += time.perf_counter() - t
course.plan_course = _timed_plan
import twin.run.loop as loop
_step = loop.ClosedLoop.step
def _step_first(self):
    if self.k == 0:
        sys.stderr.write("FIRST_SAMPLE %.6f %.6f\n" % (time.time(), planning[0]))
        sys.stderr.flush()
    return _step(self)
loop.ClosedLoop.step = _step_first
sys.argv = ["app.py", "run", "--out", sys.argv[1], "--methods", "pblf"]
import app
sys.exit(app.main())
"""


def loop_cost(prep: Prepared, method: str) -> tuple[float, float, int]:
    """One whole run: (wall ms, CPU ms) per sample and the number of samples."""
    loop = build_loop(prep, method)
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        n = 0
        while not loop.done:
            loop.step()
            n += 1
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        loop.close()
    return wall * 1e3 / n, cpu * 1e3 / n, n


def startup(out: Path) -> tuple[float, float]:
    """One headless PBLF process: (seconds to its first loop sample, planning seconds in them)."""
    t0 = time.time()
    p = subprocess.run(
        [sys.executable, "-c", _CHILD, str(out)], cwd=ROOT, capture_output=True, text=True
    )
    if p.returncode != 0:
        raise RuntimeError(f"headless run failed: {p.stderr[-2000:]}")
    line = next(x for x in p.stderr.splitlines() if x.startswith("FIRST_SAMPLE"))
    _, t_first, planning = line.split()
    return float(t_first) - t0, float(planning)


def end_to_end(out: Path) -> float:
    """Wall time [s] of one whole ``app.py --headless --out DIR --methods pblf`` process."""
    t0 = time.perf_counter()
    cmd = [sys.executable, "app.py", "run", "--out", str(out), "--methods", "pblf"]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    """Print one JSON line per method and timing, one for the start-up, one for end to end."""
    for timing in ("cell", "ideal"):
        prep = prepare_scenario(Scenario.from_preset("paper-sim", timing=TIMING_PROFILES[timing]))
        for m in METHOD_KEYS:
            runs = [loop_cost(prep, m) for _ in range(RUNS)]
            line = {
                "bench": "loop_cost",
                "timing": timing,
                "method": m,
                "of_runs": RUNS,
                "samples": runs[0][2],
                "sample_ms": round(statistics.median(r[0] for r in runs), 3),
                "sample_cpu_ms": round(statistics.median(r[1] for r in runs), 3),
            }
            print(json.dumps(line), flush=True)
    with tempfile.TemporaryDirectory(prefix="bench_loop_cost_") as tmp:
        ups = [startup(Path(tmp) / f"s{i}") for i in range(RUNS)]
        first = statistics.median(u[0] for u in ups)
        plan = statistics.median(u[1] for u in ups)
        rest = statistics.median(u[0] - u[1] for u in ups)
        print(json.dumps({"bench": "startup", "of_runs": RUNS, "to_first_sample_s": round(first, 3),
                          "planning_s": round(plan, 3), "startup_without_planning_s": round(rest, 3)}),
              flush=True)  # fmt: skip
        walls = [end_to_end(Path(tmp) / f"e{i}") for i in range(RUNS)]
    wall = statistics.median(walls)
    # The command's scenario: the default one (semicircle, cell timing), its course and phases.
    prep = prepare_scenario(Scenario(methods=("pblf",)))
    course_s = prep.course_samples * CONTROL_DT
    simulated_s = course_s + prep.loop.settle_s + prep.loop.hold_s
    print(json.dumps({"bench": "end_to_end", "of_runs": RUNS, "wall_s": round(wall, 2),
                      "course_s": round(course_s, 2), "simulated_s": round(simulated_s, 2),
                      "realtime_factor_course": round(course_s / wall, 2),
                      "realtime_factor_simulated": round(simulated_s / wall, 2)}))  # fmt: skip


if __name__ == "__main__":
    main()
