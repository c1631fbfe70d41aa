"""The user guide's examples work as printed: its course files plan and run, its scenario, study,
tuning and gains files load, its Python snippet runs, and its file layouts are the real ones."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from twin.control.gains_file import gains_from_text
from twin.run import Scenario, prepare_scenario, run_methods, summarize
from twin.run.report import CSV_COLUMNS
from twin.run.scenario_file import scenario_file_from_text
from twin.study.spec import study_from_text
from twin.study.tune import tune_from_text

ROOT = Path(__file__).resolve().parents[2]
GUIDE = ROOT / "docs" / "guide"
AXES = ("x_mm", "y_mm", "z_mm", "gamma_deg", "beta_deg", "alpha_deg")


def block(page: str, starts: str) -> str:
    """The code block of a guide page that starts with the given text."""
    text = (GUIDE / page).read_text()
    for m in re.finditer(r"```[a-z]*\n(.*?)```", text, flags=re.S):
        if m.group(1).lstrip().startswith(starts):
            return m.group(1)
    raise AssertionError(f"no code block starting with {starts!r} in docs/guide/{page}")


@pytest.mark.parametrize(("starts", "suffix"), [("# head tip", ".csv"), ('{"units"', ".json")])
def test_the_course_file_examples_are_feasible_and_run(
    tmp_path: Path, starts: str, suffix: str
) -> None:
    """Both course examples load, the preview finds them feasible, and PBLF-FF follows them
    within 0.5 mm and 0.5 deg (what the guide says of them)."""
    path = tmp_path / f"example{suffix}"
    path.write_text(block("files.md", starts))
    sc = Scenario(trajectory=str(path), mandrel="d_prism", methods=("pblf_ff",), seed=1)
    prep = prepare_scenario(sc, preview=True)
    assert prep.planned.report is not None and prep.planned.report.feasible
    rel = summarize(prep, run_methods(prep, parallel=False))["methods"]["pblf_ff"]["relative"]
    assert max(rel["mae"][a] for a in AXES[:3]) < 0.5
    assert max(rel["mae"][a] for a in AXES[3:]) < 0.5


def test_the_python_snippet_runs() -> None:
    """The 'From Python' snippet runs as printed (on a shorter course) and makes a summary."""
    code = block("command-line.md", "from twin.run import")
    code = code.replace("duration_s=12.0", "duration_s=1.0")  # the same calls, a shorter course
    scope: dict[str, object] = {}
    exec(compile(code, "command-line.md", "exec"), scope)
    assert "summary" in scope


def test_the_scenario_study_tuning_and_gains_examples_load(tmp_path: Path) -> None:
    """Each file example of the guide is accepted by the reader of its kind."""
    sc = scenario_file_from_text(block("files.md", "schema = 1"), tmp_path / "s.toml")
    assert sc.values["latency_ms"] == 40
    study_text = block("files.md", "seeds = [0, 1]")
    spec = study_from_text(study_text, tmp_path / "study.toml")
    assert spec.random_n == 10 and spec.swept == ["calib_error", "latency_ms", "arm_error"]
    tune_text = study_text.split("[random]")[0] + block("files.md", "[tune]")
    tune_text = tune_text.replace('methods = ["pblf", "pblf_ff"]   # default: every method\n', "")
    tune = tune_from_text(tune_text, tmp_path / "tune.toml")
    assert tune.method == "pblf" and set(tune.space) == {"k_s1", "k_s2", "lam"}
    gains = gains_from_text(block("files.md", '{"kind"'), "gains.json").gains
    assert (gains.k_s1, gains.k_s2, gains.lam) == (0.489, 0.485, 0.369)


def test_the_csv_columns_are_the_written_ones() -> None:
    """The guide's column list, with <axis> expanded, is the header a run writes."""
    listed = []
    for line in block("files.md", "t_s, phase").strip().splitlines():
        for word in (w.strip() for w in line.split(",")):
            listed += [word.replace("<axis>", a) for a in AXES] if "<axis>" in word else [word]
    assert listed == list(CSV_COLUMNS)


def test_the_summary_layout_names_every_key(fresh_runs: dict[str, dict[str, Any]]) -> None:
    """Every key of a real summary.json (its top level, a method's and its scenario block's
    own entries) is named in the guide's layout, and the schema is the one written."""
    layout = block("files.md", '{"schema":')
    summary = fresh_runs["paper-sim"]
    assert f'"schema": {summary["schema"]}' in layout
    method = next(iter(summary["methods"].values()))
    placement = method["placement"]
    keys = [*summary, *method, *placement, *placement["worst"], *summary["scenario"]]
    keys += [*summary["scenario"]["timing"], *next(iter(summary["stability"].values()))]
    missing = [k for k in keys if not re.search(rf"\b{re.escape(k)}\b", layout)]
    # The tow's options are named as a run of them (tow_width ... overlap_tol).
    tow = {"roller_width", "compaction_stroke", "lateral_tol", "fiber_angle_tol", "tilt_tol"}
    tow |= {"gap_tol"}
    assert [k for k in missing if k not in tow] == []
