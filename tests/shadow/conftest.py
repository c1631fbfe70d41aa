"""A twin-made cell log with a hidden calibration error, shared by the shadow tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from twin.logs import CellLog, read_cell_log
from twin.run.build import prepare_scenario
from twin.run.experiment import run_method
from twin.run.options import scenario_from_values

HIDDEN = {"calib_error": "8,-5,2,0,0,0", "latency_ms": 60, "seed": 3}
"""The hidden cell: a base error of (8, -5, 2) mm, 60 ms of latency."""


@pytest.fixture(scope="session")
def hidden_log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    sc = scenario_from_values({**HIDDEN, "methods": "pblf_ff", "duration": 4})
    path = tmp_path_factory.mktemp("shadow") / "cell.mcap"
    run_method(prepare_scenario(sc), "pblf_ff", record=path)
    return path


@pytest.fixture(scope="session")
def hidden_log(hidden_log_path: Path) -> CellLog:
    return read_cell_log(hidden_log_path)
