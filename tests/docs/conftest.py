"""The runs the results page is made from, made once for every test of the documentation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from docs import gen_results


@pytest.fixture(scope="session")
def fresh_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """Each run of docs.gen_results.RUNS made now by the command line; its summary.json."""
    return gen_results.run_all(Path(tmp_path_factory.mktemp("results_runs")))
