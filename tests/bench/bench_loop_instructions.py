"""Benchmark: machine instructions per control sample, counted by valgrind's callgrind.

Run: ``python -m tests.bench.bench_loop_instructions`` (part of ``make bench`` when valgrind is
installed). Wall and CPU times on a shared VM move by tens of percent with the other tenants; the
count of executed instructions does not, so it is the figure to compare two versions of the loop
by (it is not a time: a LAPACK call and a Python attribute lookup differ in cost per instruction).

Per method and timing profile on the paper-sim semicircle: a child process builds the loop,
runs ``WARM`` samples uninstrumented, switches callgrind's instrumentation on for ``SAMPLES``
samples (``callgrind_control -i on``) and off again; the collected count over ``SAMPLES`` is one
line. Each child takes about 45 s (callgrind runs the instrumented part ~70x slower).

Each line also splits the count (``callgrind_annotate --inclusive``): the instructions inside
pybullet's physics steps (``stepSimulation``), inside its ray tests (``rayTestBatch``), inside its
other calls (joint reads, motor commands, body placements), and the rest: our own Python, numpy,
filterpy and the compiled modules. pybullet's API functions do not call one another, so their
inclusive counts add up.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from twin.control.registry import METHOD_KEYS

WARM = 100
"""Samples run before counting (settle: the filters and plant are past their start)."""
SAMPLES = 150
"""Samples counted."""
ROOT = Path(__file__).resolve().parents[2]

_CHILD = r"""
import os, subprocess, sys
from twin.model.timing import TIMING_PROFILES
from twin.run.build import build_loop, prepare_scenario
from twin.run.scenario import Scenario
method, timing, warm, n = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
prep = prepare_scenario(Scenario.from_preset("paper-sim", timing=TIMING_PROFILES[timing]))
loop = build_loop(prep, method)
for _ in range(warm):
    loop.step()
pid = str(os.getpid())
subprocess.run(["callgrind_control", "-i", "on", pid], check=True, capture_output=True)
for _ in range(n):
    loop.step()
subprocess.run(["callgrind_control", "-i", "off", pid], check=True, capture_output=True)
"""


_PYBULLET_CALL = re.compile(r"^\s*([\d,]+) .*pybullet\.c:pybullet_(\w+) ", re.MULTILINE)
"""A line of callgrind_annotate's inclusive listing for one of pybullet's API functions."""


def split(annotated: str) -> dict[str, int]:
    """Inclusive instructions of pybullet's physics steps, ray tests and other calls, from
    ``callgrind_annotate --inclusive=yes`` output."""
    out = {"step": 0, "rays": 0, "other": 0}
    for count, name in _PYBULLET_CALL.findall(annotated):
        kind = {"stepSimulation": "step", "rayTestBatch": "rays"}.get(name, "other")
        out[kind] += int(count.replace(",", ""))
    return out


def instructions(method: str, timing: str) -> dict[str, float]:
    """Instructions per sample [millions] of one method and timing profile: in all, and split
    into pybullet's steps, rays, other calls and the rest."""
    with tempfile.TemporaryDirectory(prefix="bench_instr_") as tmp:
        cmd = [
            "valgrind",
            "--tool=callgrind",
            "--instr-atstart=no",
            f"--callgrind-out-file={tmp}/cg.out",
            sys.executable,
            "-c",
            _CHILD,
            method,
            timing,
            str(WARM),
            str(SAMPLES),
        ]
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        m = re.search(r"Collected : (\d+)", p.stderr)
        if p.returncode != 0 or m is None:
            raise RuntimeError(f"callgrind run failed: {p.stderr[-2000:]}")
        listing = subprocess.run(
            ["callgrind_annotate", "--inclusive=yes", "--threshold=100", f"{tmp}/cg.out"],
            capture_output=True,
            text=True,
        ).stdout
    total = int(m.group(1))
    parts = split(listing)
    per = {k: v / SAMPLES / 1e6 for k, v in parts.items()}
    return {
        "all": total / SAMPLES / 1e6,
        "pybullet_step": per["step"],
        "pybullet_rays": per["rays"],
        "pybullet_other": per["other"],
        "rest": (total - sum(parts.values())) / SAMPLES / 1e6,
    }


def main() -> None:
    """One JSON line per method and timing profile (nothing when valgrind is missing)."""
    if shutil.which("valgrind") is None or shutil.which("callgrind_control") is None:
        print(json.dumps({"bench": "loop_instructions", "skipped": "valgrind not installed"}))
        return
    for timing in ("cell", "ideal"):
        for method in METHOD_KEYS:
            n = instructions(method, timing)
            line = {
                "bench": "loop_instructions",
                "timing": timing,
                "method": method,
                "samples": SAMPLES,
                "instructions_per_sample_M": round(n["all"], 3),
                "of_which_M": {k: round(v, 3) for k, v in n.items() if k != "all"},
            }
            print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
