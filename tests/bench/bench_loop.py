"""Benchmark: cost of the closed loop per control sample, split by stage; real-time factors.

Run: ``make bench`` or ``python -m tests.bench.bench_loop``. For each method on the paper-sim
scenario, with the cell's timing and with the ideal one, it reports the wall time per 30 ms sample
split into physics (plant.step), sensing (the photogrammetry measurement), estimation (the rest of
the sensing call: encoders, Kalman filters, derived poses), control (leader and follower laws) and
the rest (recording the truth); the real-time factor; the ratio of the loop's cost to bare
pybullet stepping of the same scene over the same simulated time (a yardstick: the plant's
default kinematic joint motion no longer steps pybullet at all, design.md §5); and the wall time
of three methods run side by side in parallel processes (cell timing).
"""

from __future__ import annotations

import json
import os
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

from twin.control.registry import METHOD_KEYS
from twin.model.control_interval import CONTROL_DT
from twin.model.timing import TIMING_PROFILES
from twin.plant.bullet import pybullet
from twin.run.build import build_loop, prepare_scenario
from twin.run.experiment import run_methods
from twin.run.scenario import Scenario


def _timed(acc: dict[str, float], key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*a: Any, **k: Any) -> Any:
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            acc[key] += time.perf_counter() - t

    return wrapper


def bench_method(prep: Any, method: str) -> dict[str, float]:
    """Per-sample split [ms] and real-time factor of one method's full run."""
    loop = build_loop(prep, method)
    acc: dict[str, float] = defaultdict(float)
    loop.plant.step = _timed(acc, "physics", loop.plant.step)  # type: ignore[method-assign]
    loop.observer.sensor.measure = _timed(acc, "sensing", loop.observer.sensor.measure)  # type: ignore[method-assign]
    loop.observer.sample = _timed(acc, "sensing+estimation", loop.observer.sample)  # type: ignore[method-assign]
    loop.method.step = _timed(acc, "control", loop.method.step)  # type: ignore[method-assign]
    t0 = time.perf_counter()
    n = 0
    while not loop.done:
        loop.step()
        n += 1
    wall = time.perf_counter() - t0
    # Bare pybullet: the same scene, the same number of physics steps, nothing else.
    cid = loop.plant._cid
    t1 = time.perf_counter()
    for _ in range(n * loop.plant.config.substeps):
        pybullet.stepSimulation(physicsClientId=cid)
    bare = time.perf_counter() - t1
    loop.close()
    ms = 1e3 / n
    est = acc["sensing+estimation"] - acc["sensing"]
    rest = wall - acc["physics"] - acc["sensing+estimation"] - acc["control"]
    return {
        "sample_ms": round(wall * ms, 3),
        "physics_ms": round(acc["physics"] * ms, 3),
        "sensing_ms": round(acc["sensing"] * ms, 3),
        "estimation_ms": round(est * ms, 3),
        "control_ms": round(acc["control"] * ms, 3),
        "rest_ms": round(rest * ms, 3),
        "realtime_factor": round(n * CONTROL_DT / wall, 1),
        "loop_over_bare_pybullet": round(wall / bare, 1),
    }


def main() -> None:
    """Print one JSON line per method, and one for the parallel run."""
    for timing in ("cell", "ideal"):
        sc = Scenario.from_preset("paper-sim", timing=TIMING_PROFILES[timing])
        prep = prepare_scenario(sc)
        for m in METHOD_KEYS:
            # This machine is shared: timings move by tens of percent between runs. Report the
            # fastest of three full runs (the least disturbed), with its own split.
            best = min((bench_method(prep, m) for _ in range(3)), key=lambda r: r["sample_ms"])
            line = {"bench": "loop", "timing": timing, "method": m, "of_runs": 3, **best}
            print(json.dumps(line), flush=True)
    prep = prepare_scenario(Scenario.from_preset("paper-sim", timing=TIMING_PROFILES["cell"]))
    methods = ("pblf", "nonc", "sots")
    t0 = time.perf_counter()
    results = run_methods(prep, methods, parallel=True)
    par = time.perf_counter() - t0
    serial = sum(r.wall_s or 0.0 for r in results.values())
    sim = len(next(iter(results.values())).record) * CONTROL_DT
    print(json.dumps({"bench": "loop_parallel", "methods": list(methods), "cpus": os.cpu_count(), "wall_s": round(par, 2),
                      "sum_of_method_walls_s": round(serial, 2), "simulated_s_each": round(sim, 2)}))  # fmt: skip


if __name__ == "__main__":
    main()
