"""Benchmark: what recording costs a run, and how long replay and identification take on a
10-minute log.

Run: ``python -m tests.bench.bench_logs`` (part of ``make bench``). Lines:

* ``record_cost``: one method's closed loop on the default course (paper-sim's errors, the cell's
  timing), process CPU per sample without and with ``record=`` (the recorder's blocks, its
  chunks and its end: the relative errors and the placement, which the report then takes
  instead of making them again), min of ``RUNS``; and the whole ``app.py run`` command's wall time
  without and with ``--record`` (the default four methods), median of ``RUNS``;
* ``ten_minutes``: a recorded run of PBLF-FF on the semicircle at 1 mm/s with a minute of settle
  and of hold (9.7 minutes of cell time, 19,400 samples), then ``replay`` and ``identify`` of its
  log, each timed from outside as a command (wall time, including reading the log).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUNS = 3
"""Runs (or processes) per number."""
ROOT = Path(__file__).resolve().parents[2]


def _cpu_per_sample() -> tuple[float, float]:
    from twin.run.build import prepare_scenario
    from twin.run.experiment import run_method
    from twin.run.scenario import Scenario

    prep = prepare_scenario(Scenario(methods=("pblf",)))
    with tempfile.TemporaryDirectory() as tmp:
        run_method(prep, "pblf", record=Path(tmp) / "warm.mcap")
        plain, recorded = [], []
        for _ in range(RUNS):
            t0 = time.process_time()
            r = run_method(prep, "pblf")
            plain.append(time.process_time() - t0)
            t0 = time.process_time()
            run_method(prep, "pblf", record=Path(tmp) / "r.mcap")
            recorded.append(time.process_time() - t0)
    n = len(r.record)
    return min(plain) / n * 1e3, min(recorded) / n * 1e3


def _wall(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "app.py", *args], cwd=ROOT, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    plain_ms, rec_ms = _cpu_per_sample()
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        walls = [
            (_wall(["run", "--out", str(t / "a")]), _wall(["run", "--out", str(t / "b"), "--record", str(t / "b" / "r.mcap")]))
            for _ in range(RUNS)
        ]  # fmt: skip
        plain_wall = statistics.median(w for w, _ in walls)
        rec_wall = statistics.median(w for _, w in walls)
        print(
            json.dumps(
                {
                    "bench": "record_cost",
                    "sample_cpu_ms": round(plain_ms, 3),
                    "sample_cpu_ms_recorded": round(rec_ms, 3),
                    "loop_cost_pct": round(100 * (rec_ms / plain_ms - 1), 1),
                    "run_wall_s": round(plain_wall, 2),
                    "run_wall_s_recorded": round(rec_wall, 2),
                    "run_cost_pct": round(100 * (rec_wall / plain_wall - 1), 1),
                }
            ),
            flush=True,
        )
        log = t / "long" / "run.mcap"
        make = _wall(["run", "--methods", "pblf_ff", "--speed", "1", "--settle", "60", "--hold", "60", "--calib-error", "8,-5,2,0.3,0,-0.2",
                      "--latency-ms", "60", "--out", str(t / "long"), "--record", str(log)])  # fmt: skip
        replay = _wall(["replay", str(log), "--out", str(t / "replay")])
        ident = _wall(["identify", str(log), "--out", str(t / "identify")])
        samples = json.loads((t / "long" / "summary.json").read_text())["scenario"]["steps"]
        print(
            json.dumps(
                {
                    "bench": "ten_minutes",
                    "samples": samples,
                    "log_mb": round(log.stat().st_size / 2**20, 1),
                    "recorded_run_wall_s": round(make, 1),
                    "replay_wall_s": round(replay, 1),
                    "identify_wall_s": round(ident, 1),
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
