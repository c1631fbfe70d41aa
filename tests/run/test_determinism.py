"""A seed fixes a run: the same scenario gives bit-identical records twice in one process and in a
fresh process (the per-sample caches and batched computations of the loop must not change that)."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.model.timing import TIMING_PROFILES
from twin.run.build import prepare_scenario
from twin.run.experiment import run_method
from twin.run.loop import Record
from twin.run.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]


def _scenario(timing: str) -> Scenario:
    """A short cut of the paper-sim course, with noise and random dropouts."""
    return Scenario.from_preset(
        "paper-sim",
        timing=TIMING_PROFILES[timing],
        duration_s=1.5,
        settle_s=0.3,
        hold_s=1.0,
        dropout=0.05,
        seed=7,
    )


def _digest(rec: Record) -> str:
    """A hash of every field of a record, bit for bit."""
    h = hashlib.sha256()
    for name in sorted(rec._arrays):
        a = np.ascontiguousarray(rec._arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _record(timing: str, method: str) -> Record:
    return run_method(prepare_scenario(_scenario(timing)), method).record


@pytest.mark.parametrize("timing", ["cell", "ideal"])
@pytest.mark.parametrize("method", ["pblf", "pblf_ff", "nonc", "sots"])
def test_same_seed_same_record_in_one_process(timing: str, method: str) -> None:
    assert _digest(_record(timing, method)) == _digest(_record(timing, method))


def test_same_seed_same_record_in_a_fresh_process() -> None:
    code = (
        "from tests.run.test_determinism import _digest, _record\n"
        "print(_digest(_record('cell', 'pblf_ff')))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == _digest(_record("cell", "pblf_ff"))
