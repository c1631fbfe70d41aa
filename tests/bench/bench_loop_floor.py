"""Benchmark: the floor under a headless run's cost that no Python-side work can go below.

Run: ``python -m tests.bench.bench_loop_floor`` (part of ``make bench``). Two parts of every run
are not ours to make faster: the time inside pybullet (three physics substeps, the ray tests of
the sensor, joint reads and drive commands, placing the leader's bodies) and the import of the
two compiled libraries a run needs at all (numpy and pybullet: a run loads no scipy before its
first sample). The ``loop_floor`` line measures both:

* ``pybullet_ms_per_sample``: wall time spent inside pybullet's functions per 30 ms sample of a
  whole PBLF run of the default scenario (every pybullet function the plant calls is wrapped by
  a timer; the wrapper adds well under a microsecond a call), median of ``RUNS`` runs, beside
  the whole sample's time in the same runs;
* ``import_floor_s``: a fresh interpreter that imports numpy and pybullet and
  exits, timed from outside, median of ``RUNS``;
* ``best_realtime_factor``: the simulated time (settle, course, hold) over the floor of one run
  (import floor + samples x pybullet time), i.e. the end-to-end real-time factor a run would
  reach if all of our own Python work (planning included) cost nothing.

A second line, ``parallel_scaling``, is the machine's side of a study's aggregate speed: the same
PBLF loop stepped ``STEPS`` samples in one process alone, then in as many processes at once as
the machine has CPUs (each started and prepared first, then all released together), and how many
times one process's work the machine gets done in the time of one (``cpus`` would be perfect).

This machine is shared: timings move by tens of percent between runs; the medians damp that.
"""

from __future__ import annotations

import functools
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

from twin.model.control_interval import CONTROL_DT
from twin.plant.bullet import pybullet
from twin.run.build import build_loop, prepare_scenario
from twin.run.scenario import Scenario

RUNS = 3
"""Runs (or processes) per number; the median is reported."""
STEPS = 300
"""Samples each process steps in the parallel-scaling measurement."""

# One process of the scaling measurement: prepare a PBLF loop, say READY, wait for a line on
# stdin, step STEPS samples and print their wall time.
_STEPPER = r"""
import sys, time
from twin.run.build import build_loop, prepare_scenario
from twin.run.scenario import Scenario
loop = build_loop(prepare_scenario(Scenario(methods=("pblf",))), "pblf")
for _ in range(20):
    loop.step()
print("READY", flush=True)
sys.stdin.readline()
t0 = time.perf_counter()
for _ in range(int(sys.argv[1])):
    loop.step()
print(time.perf_counter() - t0, flush=True)
loop.close()
"""


def _timed(fn: Callable[..., Any], spent: list[float]) -> Callable[..., Any]:
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - t

    return wrapper


def pybullet_share() -> tuple[float, float, int]:
    """One whole PBLF run: (ms in pybullet, ms in all) per sample, and the number of samples."""
    prep = prepare_scenario(Scenario(methods=("pblf",)))
    spent = [0.0]
    saved = {
        name: fn
        for name, fn in vars(pybullet).items()
        if callable(fn) and type(fn).__name__ == "builtin_function_or_method"
    }
    for name, fn in saved.items():
        setattr(pybullet, name, _timed(fn, spent))
    try:
        loop = build_loop(prep, "pblf")
        try:
            spent[0] = 0.0  # only the samples: building the plant is start-up
            t0, n = time.perf_counter(), 0
            while not loop.done:
                loop.step()
                n += 1
            wall = time.perf_counter() - t0
        finally:
            loop.close()
    finally:
        for name, fn in saved.items():
            setattr(pybullet, name, fn)
    return spent[0] * 1e3 / n, wall * 1e3 / n, n


def import_floor() -> float:
    """Wall time [s] of a fresh interpreter importing numpy and pybullet."""
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", "import numpy, pybullet"],
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - t0


def _stepped_together(n: int) -> list[float]:
    """Wall time [s] of STEPS loop samples in each of n processes released at the same moment."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _STEPPER, str(STEPS)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(n)
    ]
    try:
        for p in procs:
            assert p.stdout is not None
            if p.stdout.readline().strip() != "READY":
                raise RuntimeError("a stepping process failed to start")
        for p in procs:
            assert p.stdin is not None
            p.stdin.write("go\n")
            p.stdin.flush()
        return [float(p.communicate()[0].strip()) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()


def parallel_scaling() -> dict[str, float | int]:
    """The parallel_scaling line: one process alone, then one per CPU at once."""
    cpus = os.cpu_count() or 1
    alone = statistics.median(_stepped_together(1)[0] for _ in range(RUNS))
    together = statistics.median(max(_stepped_together(cpus)) for _ in range(RUNS))
    return {
        "bench": "parallel_scaling",
        "of_runs": RUNS,
        "cpus": cpus,
        "steps": STEPS,
        "alone_ms_per_sample": round(alone * 1e3 / STEPS, 3),
        "together_ms_per_sample": round(together * 1e3 / STEPS, 3),
        "scaling": round(cpus * alone / together, 2),
    }


def main() -> None:
    """Print the loop_floor line (pybullet's share, the import floor, the best factor) and the
    parallel_scaling line."""
    runs = [pybullet_share() for _ in range(RUNS)]
    pb_ms = statistics.median(r[0] for r in runs)
    all_ms = statistics.median(r[1] for r in runs)
    n = runs[0][2]
    imports = statistics.median(import_floor() for _ in range(RUNS))
    simulated_s = n * CONTROL_DT
    floor_s = imports + n * pb_ms * 1e-3
    print(json.dumps({"bench": "loop_floor", "of_runs": RUNS, "samples": n,
                      "pybullet_ms_per_sample": round(pb_ms, 3),
                      "sample_ms": round(all_ms, 3),
                      "import_floor_s": round(imports, 3),
                      "floor_s": round(floor_s, 3), "simulated_s": round(simulated_s, 2),
                      "best_realtime_factor": round(simulated_s / floor_s, 1)}))  # fmt: skip
    print(json.dumps(parallel_scaling()), flush=True)


if __name__ == "__main__":
    main()
