"""Benchmark: the robustness study's real-time factor in aggregate on this machine's cores.

Run: ``python -m tests.bench.bench_study`` (part of ``make bench``). ``RUNS`` times, each into a
new folder (so every run is computed): ``python app.py --study examples/robustness_study.toml
--out DIR`` on the default local cluster (one worker per core), timed from outside, from the
process's start to its exit (imports, the cluster's start, the 64 runs, the plots and the
cluster's close). One ``study`` line: the median whole-command wall time and the aggregate
real-time factor over it (the simulated seconds of every run, settle and hold included, from
study.json), beside the study's own wall time (study.json's ``wall_s``: from the study's start to
its plots written) and the mean and total of the runs' own wall times (results.csv's ``wall_s``:
the runs as their workers timed them).

This machine is shared: timings move by tens of percent between runs; the median damps that.
"""

from __future__ import annotations

import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUNS = 3
"""Studies run; the median is reported."""
ROOT = Path(__file__).resolve().parents[2]
"""The repository (app.py's folder)."""
STUDY = ROOT / "examples" / "robustness_study.toml"
"""The study measured: 16 points x 4 methods, the first 10 s of the semicircle each."""


def one_study(out: Path) -> dict[str, float]:
    """Run the study into out (a new folder); its timings [s] and simulated seconds."""
    t0 = time.perf_counter()
    cmd = [sys.executable, "app.py", "study", str(STUDY), "--out", str(out)]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    whole = time.perf_counter() - t0
    doc = json.loads((out / "study.json").read_text())
    with (out / "results.csv").open(newline="") as f:
        walls = [float(r["wall_s"]) for r in csv.DictReader(f)]
    return {
        "whole_s": whole,
        "study_s": float(doc["wall_s"]),
        "sim_s": float(doc["sim_s_computed"]),
        "runs_total_s": sum(walls),
        "run_mean_s": statistics.mean(walls),
    }


def main() -> None:
    """Print one JSON line: the medians over RUNS studies."""
    with tempfile.TemporaryDirectory(prefix="bench_study_") as tmp:
        got = [one_study(Path(tmp) / f"s{i}") for i in range(RUNS)]

    def med(key: str) -> float:
        return statistics.median(g[key] for g in got)

    sim = got[0]["sim_s"]
    print(json.dumps({"bench": "study", "of_runs": RUNS, "workers": os.cpu_count(),
                      "simulated_s": round(sim, 2), "whole_command_s": round(med("whole_s"), 2),
                      "realtime_factor_whole_command": round(sim / med("whole_s"), 1),
                      "study_s": round(med("study_s"), 2),
                      "realtime_factor_study": round(sim / med("study_s"), 1),
                      "run_mean_s": round(med("run_mean_s"), 3),
                      "runs_total_s": round(med("runs_total_s"), 2),
                      "whole_command_each_s": [round(g["whole_s"], 2) for g in got]}))  # fmt: skip


if __name__ == "__main__":
    main()
