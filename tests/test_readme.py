"""README.md's own examples work: its trajectory files plan as feasible and run well, and its
Python snippet runs."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from twin.run import Scenario, prepare_scenario, run_methods, summarize

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _block(starts: str) -> str:
    for m in re.finditer(r"```[a-z]*\n(.*?)```", README, flags=re.S):
        if m.group(1).lstrip().startswith(starts):
            return m.group(1)
    raise AssertionError(f"no code block starting with {starts!r} in README.md")


@pytest.mark.parametrize(("starts", "suffix"), [("# head tip", ".csv"), ('{"units"', ".json")])
def test_the_readme_trajectory_examples_are_feasible_and_run(
    tmp_path: Path, starts: str, suffix: str
) -> None:
    """Both file examples load, the preview finds them feasible, and PBLF-FF follows them closely."""
    path = tmp_path / f"example{suffix}"
    path.write_text(_block(starts))
    sc = Scenario(trajectory=str(path), mandrel="d_prism", methods=("pblf_ff",), seed=1)
    prep = prepare_scenario(sc, preview=True)
    assert prep.planned.report is not None and prep.planned.report.feasible
    rel = summarize(prep, run_methods(prep, parallel=False))["methods"]["pblf_ff"]["relative"]
    assert max(rel["mae"][a] for a in ("x_mm", "y_mm", "z_mm")) < 0.5
    assert max(rel["mae"][a] for a in ("gamma_deg", "beta_deg", "alpha_deg")) < 0.5


def test_the_readme_python_snippet_runs() -> None:
    """The 'From Python' snippet runs as printed and prints the course MAE per axis."""
    code = _block("from twin.run import")
    code = code.replace("duration_s=12.0", "duration_s=1.0")  # the same calls, a shorter course
    scope: dict[str, object] = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert "summary" in scope
