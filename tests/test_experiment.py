"""The headless run (SPEC 11): summary.json schema, CSVs, plot, exit codes."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from tests.cli import assert_one_error_line, run_app
from twin.run.experiment import CSV_COLUMNS

AXES = {"x_mm", "y_mm", "z_mm", "gamma_deg", "beta_deg", "alpha_deg"}
STATS = {"mae", "rmse", "std", "max_abs", "steady"}


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    r = run_app(
        "--headless", "--preset", "paper-sim", "--duration", "1.5", "--seed", "2", "--out", str(out)
    )
    assert r.returncode == 0, r.stderr
    return out


def test_summary_json_matches_the_schema(report: Path) -> None:
    """Every key of SPEC 11's summary.json is there, with the per-axis metrics of all four methods."""
    s = json.loads((report / "summary.json").read_text())
    assert s["schema"] == 1
    sc = s["scenario"]
    assert set(sc) == {
        "preset", "trajectory", "mandrel", "calib_error", "arm_error_mm", "noise_scale", "latency_samples",
        "dropout", "seed", "gains", "dt_s", "settle_s", "hold_s", "duration_s", "steps",
    }  # fmt: skip
    assert sc["preset"] == "paper-sim" and sc["dt_s"] == 0.03 and sc["seed"] == 2
    assert set(sc["calib_error"]) == {"x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg"}
    assert sc["duration_s"] == pytest.approx(sc["settle_s"] + 1.5 + 0.03 + sc["hold_s"], abs=0.031)
    assert set(s["methods"]) == {"pblf", "pblf_ff", "nonc", "sots"}
    for m in s["methods"].values():
        for part in ("relative", "relative_measured", "leader"):
            assert set(m[part]) == STATS
            for st in STATS:
                assert set(m[part][st]) == AXES
        assert isinstance(m["dropouts"], int) and m["wall_s"] > 0 and m["realtime_factor"] > 0
    assert set(s["reduction_vs_nonc_pct"]) == {"pblf", "pblf_ff", "sots"}
    for r in s["reduction_vs_nonc_pct"].values():
        assert set(r) == {"mae_position", "mae_orientation", "rmse_position", "rmse_orientation"}


def test_csv_and_plot_are_written(report: Path) -> None:
    """One CSV per method with one row per sample and the documented columns; errors.png exists."""
    s = json.loads((report / "summary.json").read_text())
    for m in s["methods"]:
        with (report / f"{m}.csv").open() as f:
            rows = list(csv.reader(f))
        assert rows[0] == CSV_COLUMNS and len(rows) - 1 == s["scenario"]["steps"]
    assert (report / "errors.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--gains", "fast"], "argument --gains: invalid choice"),
        (["--duration", "-1"], "--duration must be > 0 s"),
        (["--latency", "-2"], "--latency must be >= 0"),
        (["--noise-scale", "nan"], "--noise-scale must be a finite number"),
        (["--preset", "paper-xyz"], "argument --preset: invalid choice"),
    ],
)
def test_bad_cli_input_exits_2_with_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    """Bad options exit 2 with a single 'error:' line and no traceback."""
    r = run_app("--headless", "--out", str(tmp_path), *args)
    assert_one_error_line(r, message)


def test_headless_needs_out() -> None:
    """--headless without --out is a usage error, exit 2."""
    r = run_app("--headless")
    assert r.returncode == 2 and "--headless needs --out DIR" in r.stderr
