"""Tuning: unstable or low-margin gains are rejected before they run, the best gains land in
gains.json with their verdict, a tuning resumes from its storage to the trials an uninterrupted one
asks, and the sequence of trials does not depend on the number of workers."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from twin.control.gains_file import load_gains_file
from twin.run.machine import computed_on
from twin.study import tune as tune_mod
from twin.study.spec import StudyError
from twin.study.store import ResultStore
from twin.study.tune import TuneError, load_tune, run_tune, tune_from_text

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
    trial's gains, which the stability check accepts, names the machine its runs were computed on,
    and loads as a gains file."""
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
    # The machine that computed the best trial's runs, counted as study.json counts a study's.
    assert doc["computed_on"] == {computed_on(): doc["points"] * len(doc["seeds"])}
    g = load_gains_file(out / "gains.json").gains
    assert g.k_s1 == float(best["k_s1"]) and g.lam == float(best["lam"])
    assert (out / "objective.png").is_file()


def _no_wall(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """Trials as compared between tunings: every column but the wall time."""
    return [{k: v for k, v in t.items() if k != "wall_s"} for t in rows]


def test_a_tuning_resumes_and_one_worker_asks_the_same_trials(tuned: Path, tmp_path: Path) -> None:
    """The same command again runs nothing; two more trials run only those; a fresh tuning of
    eight trials on one worker draws the same eight trials with the same values as the six on two
    workers resumed to eight (the sampler's random state is carried over, not drawn again)."""
    spec = load_tune(tuned / "t.toml")
    assert run_tune(spec, tuned / "out", workers=1, progress=False).new_trials == 0
    more = tuned / "more.toml"
    more.write_text(TUNE.replace("trials = 6", "trials = 8"))
    resumed = run_tune(load_tune(more), tuned / "out", workers=1, progress=False)
    assert resumed.new_trials == 2 and resumed.note == ""
    one = run_tune(load_tune(more), tmp_path, workers=1, progress=False)
    assert one.new_trials == 8
    assert _no_wall(_trials(tmp_path)) == _no_wall(_trials(tuned / "out"))


def test_a_tuning_cut_while_its_runs_are_under_way_resumes_to_the_same_trials(
    tuned: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C while the second batch's runs are under way keeps the first batch; the same command
    again marks the cut batch failed and asks it again, and the trials that count are those of
    the tuning that was never cut; without the saved sampler state, going on says the new trials
    differ."""
    whole = [t for t in _trials(tuned / "out") if int(t["trial"]) < 6]
    first = sum(t["state"] == "complete" for t in whole[:3])
    assert any(t["state"] == "complete" for t in whole[3:]), "the second batch must run something"
    put = tune_mod.ResultStore.put
    calls = [0]

    def cut_in_second_batch(self: ResultStore, key: str, row: dict[str, Any]) -> None:
        calls[0] += 1
        if calls[0] > first:
            raise KeyboardInterrupt
        put(self, key, row)

    spec = load_tune(tuned / "t.toml")
    with monkeypatch.context() as m:
        m.setattr(tune_mod.ResultStore, "put", cut_in_second_batch)
        cut = run_tune(spec, tmp_path, workers=1, progress=False)
    assert cut.interrupted and cut.trials == 3
    again = run_tune(spec, tmp_path, workers=1, progress=False)
    assert again.new_trials == 3 and again.note == ""
    rows = _trials(tmp_path)
    assert [t["state"] for t in rows[3:6]] == ["fail"] * 3
    counted = [t | {"trial": ""} for t in _no_wall(rows) if t["state"] != "fail"]
    assert counted == [t | {"trial": ""} for t in _no_wall(whole)]
    (tmp_path / "sampler.json").unlink()
    more = tmp_path / "more.toml"
    more.write_text(TUNE.replace("trials = 6", "trials = 7"))
    lost = run_tune(load_tune(more), tmp_path, workers=1, progress=False)
    assert lost.new_trials == 1 and "drawn from a seed made of the tuning's seed" in lost.note
    first = {(t["k_s1"], t["lam"]) for t in rows[:3]}
    assert (_trials(tmp_path)[-1]["k_s1"], _trials(tmp_path)[-1]["lam"]) not in first


def test_another_tunings_folder_and_a_broken_storage_are_refused(
    tuned: Path, tmp_path: Path
) -> None:
    """A tuning of another objective in a folder that holds one is refused by name before any
    trial (it would have mixed the two); so is an optuna.db that is not a storage."""
    other = tmp_path / "other.toml"
    other.write_text(TUNE.replace("[tune]", '[tune]\nobjective = "rmse_orientation"'))
    with pytest.raises(TuneError, match="holds the trials of another tuning .*objective"):
        run_tune(load_tune(other), tuned / "out", workers=1, progress=False)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "optuna.db").write_bytes(b"not a database" * 300)
    with pytest.raises(TuneError, match="cannot be read as a tuning's storage"):
        run_tune(load_tune(tuned / "t.toml"), broken, workers=1, progress=False)


def test_a_tuning_whose_runs_all_fail_stops_after_a_batch_with_the_reason(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Runs that all fail count as trials and end the tuning after its first batch with their
    reason, instead of asking new trials for ever."""
    monkeypatch.setattr(tune_mod.ResultStore, "get", lambda self, key: {"status": "boom"})
    (tmp_path / "t.toml").write_text(TUNE.replace("k_s1 = [0.05, 1.5]", "k_s1 = [0.05, 0.3]"))
    with pytest.raises(TuneError, match=r"runs of all \d trial\(s\) so far failed.*boom"):
        run_tune(load_tune(tmp_path / "t.toml"), tmp_path / "out", workers=1, progress=False)
    rows = _trials(tmp_path / "out")
    assert 1 <= len(rows) <= 3 and any(t["state"] == "fail" for t in rows)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            TUNE.replace('method = "pblf"', 'method = "pid"'),
            "key tune.method: method must be one of",
        ),
        (TUNE.replace("k_s1 = [0.05, 1.5]", "k_s9 = [0, 1]"), "key tune.space.k_s9: unknown gain"),
        (TUNE.replace("k_s1 = [0.05, 1.5]", "k_s3 = [0, 1]"), "PBLF does not use k_s3"),
        (
            TUNE.replace("k_s1 = [0.05, 1.5]", "k_s1 = [0.5, 3]"),
            "must lie in [0, 2], the gains' range",
        ),
        (TUNE.replace("trials = 6", "trials = 0"), "key tune.trials: trials must be"),
        (TUNE.replace("duration = 1", 'duration = 1\nmethods = ["pblf"]'), "leave methods out"),
        (TUNE.replace("[tune]", '[tune]\nobjective = "speed"'), "objective must be one of"),
        (TUNE.replace("[tune]", '[tune]\nobjective = ["a"]'), "objective must be one of"),
        (
            TUNE.replace("[tune]", '[tune]\nobjective = "placement"').replace(
                "[base]", '[base]\nmandrel = "none"'
            ),
            "placement objective measures the tow",
        ),
    ],
)
def test_bad_tuning_files_are_refused_with_where_and_fix(text: str, message: str) -> None:
    """Each mistake is one StudyError naming the file, line and key."""
    with pytest.raises(StudyError) as e:
        tune_from_text(text, Path("t.toml"))
    assert str(e.value).startswith("t.toml") and message in str(e.value), str(e.value)


def test_a_saved_sampler_state_is_data_and_a_hostile_one_is_not_used(
    tuned: Path, tmp_path: Path
) -> None:
    """sampler.json holds the generators' states as numbers (no pickle: a tuning folder from
    someone else runs no code); one whose keys are out of range, or of another shape, is not
    used, and going on says the new trials differ."""
    doc = json.loads((tuned / "out" / "sampler.json").read_text())
    assert set(doc["generators"]) == {"tpe", "random"}
    assert len(doc["generators"]["tpe"]["keys"]) == 624
    for k in ("tpe", "random"):
        assert all(0 <= x < 2**32 for x in doc["generators"][k]["keys"])
    shutil.copytree(tuned / "out", tmp_path / "out")
    doc["generators"]["tpe"]["keys"][0] = 2**40
    (tmp_path / "out" / "sampler.json").write_text(json.dumps(doc))
    more = tmp_path / "more.toml"
    more.write_text(TUNE.replace("trials = 6", f"trials = {doc['told'] + 1}"))
    went_on = run_tune(load_tune(more), tmp_path / "out", workers=1, progress=False)
    assert went_on.new_trials == 1 and "drawn from a seed made of the tuning's seed" in went_on.note
