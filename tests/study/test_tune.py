"""Tuning: unstable or low-margin gains are rejected before they run, the best gains land in
gains.json with their verdict, a tuning resumes from its storage, and the sequence of trials does
not depend on the number of workers."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from twin.control.gains_file import load_gains_file
from twin.study.spec import StudyError
from twin.study.tune import load_tune, run_tune, tune_from_text

TUNE = """\
seeds = [2]
[base]
duration = 1
timing = "ideal"
[tune]
method = "pblf"
trials = 6
batch = 3
[tune.space]
k_s1 = [0.05, 1.5]
lam = [0.01, 0.5]
"""


def _trials(folder: Path) -> list[dict[str, str]]:
    with (folder / "trials.csv").open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small tuning on two workers."""
    d = tmp_path_factory.mktemp("tune")
    (d / "t.toml").write_text(TUNE)
    res = run_tune(load_tune(d / "t.toml"), d / "out", workers=2, progress=False)
    assert res.trials == 6 and res.new_trials == 6
    return d


def test_rejected_trials_never_run_and_the_best_is_written(tuned: Path) -> None:
    """Every rejected trial has a reason and no run stored; gains.json holds the best complete
    trial's gains, which the stability check accepts, and loads as a gains file."""
    out = tuned / "out"
    trials = _trials(out)
    done = [t for t in trials if t["state"] == "complete"]
    rejected = [t for t in trials if t["state"] == "pruned"]
    assert done and all(t["reason"] for t in rejected)
    assert len(list((out / "runs").glob("*.json"))) == len(done)
    doc = json.loads((out / "gains.json").read_text())
    best = min(done, key=lambda t: float(t["value"]))
    assert doc["objective"]["value"] == float(best["value"])
    assert doc["stability"]["stable"] and doc["seeds"] == [2]
    g = load_gains_file(out / "gains.json").gains
    assert g.k_s1 == float(best["k_s1"]) and g.lam == float(best["lam"])
    assert (out / "objective.png").is_file()


def test_a_tuning_resumes_and_one_worker_asks_the_same_trials(tuned: Path, tmp_path: Path) -> None:
    """The same command again runs nothing; two more trials run only those; a fresh tuning on one
    worker draws the same first six trials with the same values."""
    spec = load_tune(tuned / "t.toml")
    assert run_tune(spec, tuned / "out", workers=1, progress=False).new_trials == 0
    more = tuned / "more.toml"
    more.write_text(TUNE.replace("trials = 6", "trials = 8"))
    assert run_tune(load_tune(more), tuned / "out", workers=1, progress=False).new_trials == 2
    one = run_tune(spec, tmp_path, workers=1, progress=False)
    assert one.new_trials == 6

    def no_wall(rows: list[dict[str, str]]) -> list[dict[str, str]]:
        return [{k: v for k, v in t.items() if k != "wall_s"} for t in rows]

    assert no_wall(_trials(tmp_path)) == no_wall(_trials(tuned / "out"))[:6]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            TUNE.replace('method = "pblf"', 'method = "pid"'),
            "key tune.method: method must be one of",
        ),
        (TUNE.replace("k_s1 = [0.05, 1.5]", "k_s9 = [0, 1]"), "key tune.space.k_s9: unknown gain"),
        (TUNE.replace("k_s1 = [0.05, 1.5]", "k_s1 = [0.5, 3]"), "must lie in the gains' range"),
        (TUNE.replace("trials = 6", "trials = 0"), "key tune.trials: trials must be"),
        (TUNE.replace("duration = 1", 'duration = 1\nmethods = ["pblf"]'), "leave methods out"),
        (TUNE.replace("[tune]", '[tune]\nobjective = "speed"'), "objective must be one of"),
    ],
)
def test_bad_tuning_files_are_refused_with_where_and_fix(text: str, message: str) -> None:
    """Each mistake is one StudyError naming the file, line and key."""
    with pytest.raises(StudyError) as e:
        tune_from_text(text, Path("t.toml"))
    assert str(e.value).startswith("t.toml") and message in str(e.value), str(e.value)
