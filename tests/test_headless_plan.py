"""twin/headless.py --plan-only: plan.json per SPEC 11, exit 2 with one message on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.cli import assert_one_error_line, run_app


def test_plan_only_writes_plan_json(tmp_path: Path) -> None:
    """--plan-only on the semicircle writes theta_d, p_d,p and findings for every sample and exits 0."""
    r = run_app("--headless", "--plan-only", "--trajectory", "semicircle", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "plan.json").read_text())
    n = doc["samples"]
    assert len(doc["theta_d_rad"]) == n == len(doc["p_dp"]["rows"]) == len(doc["t_s"])
    assert doc["p_dp"]["columns"] == ["x_m", "y_m", "z_m", "gamma_rad", "beta_rad", "alpha_rad"]
    assert doc["feasible"] is True and doc["findings"] == [] and doc["mandrel"] == "d_prism"
    assert "feasible" in r.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--trajectory", "nope.csv"], "nope.csv: cannot read the file"),
        (["--trajectory", "spiral"], "neither a built-in"),
        (["--mandrel", "part.step"], "unknown mesh format '.step'"),
        (["--calib-error", "1,x,3"], "--calib-error: value 2 ('x') is not a number"),
        (["--methods", "pblf,magic"], "--methods: unknown method(s) magic"),
        (["--dropout", "2"], "--dropout must be a probability"),
    ],
)
def test_bad_input_exits_2_with_one_message(tmp_path: Path, args: list[str], message: str) -> None:
    """Bad files and options exit 2 with one 'error:' line on stderr and no traceback."""
    r = run_app("--headless", "--plan-only", "--out", str(tmp_path), *args)
    assert_one_error_line(r, message)


def test_bad_trajectory_file_names_line_and_column(tmp_path: Path) -> None:
    """A CSV with a bad cell is reported with file, line and column."""
    p = tmp_path / "t.csv"
    p.write_text(
        "t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg\n0,1,2,250,0,0,0\n1,2,oops,250,0,0,0\n"
    )
    r = run_app("--headless", "--plan-only", "--out", str(tmp_path), "--trajectory", str(p))
    assert r.returncode == 2 and f"{p}, line 3, column 3 (y_mm): 'oops' is not a number" in r.stderr
