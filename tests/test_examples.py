"""examples/: each script runs to the end as a researcher would run it, and says what it found."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(script: str, *args: str) -> str:
    r = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_compare_methods_prints_the_table() -> None:
    """01 runs PBLF-FF and Non-C and reports that PBLF-FF removes most of Non-C's position MAE."""
    out = _run("01_compare_methods.py")
    lines = out.splitlines()
    assert any(ln.startswith("pblf_ff ") for ln in lines) and any(
        ln.startswith("nonc ") for ln in lines
    )
    reduction = float(out.rsplit("removes ", 1)[1].split(" %")[0])
    assert reduction > 80.0


@pytest.mark.parametrize("height", ["0.255", "0.24"])
def test_plan_preview_of_the_committed_mandrel(height: str) -> None:
    """02 cuts a course round the committed D-prism, plans it and finds it feasible."""
    out = _run("02_plan_preview.py", "--height", height)
    assert "stage turns 360 deg" in out and "\nfeasible (0 findings)" in out


def test_the_cell_log_chain_finds_the_hidden_error_and_closes_the_residual() -> None:
    """03 records a cell with a hidden error; from its log alone it finds the base error within
    0.1 mm and the latency within 10 ms, and the residual falls from millimetres to the noise."""
    out = _run("03_cell_log_chain.py")
    ident = next(ln for ln in out.splitlines() if ln.startswith("identified: base "))
    values = [float(v.split()[0]) for v in ident.split("base ", 1)[1].split(";")[0].split(", ")]
    assert np.allclose(values[:3], [8, -5, 2], atol=0.1)
    assert abs(float(ident.rsplit("latency ", 1)[1].split(" ms")[0]) - 60) <= 10
    before = float(out.split("nominal cell: the head is ", 1)[1].split(" mm")[0])
    after = float(out.split("identified cell: ", 1)[1].split(" mm")[0])
    assert before > 5.0 and after < 0.5
