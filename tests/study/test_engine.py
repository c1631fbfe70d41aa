"""A study runs on a local Dask cluster, stores each run as it finishes, resumes without
recomputing, keeps what finished when interrupted, and gives the same numbers with one worker."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from twin.run.machine import computed_on
from twin.study.engine import run_study
from twin.study.runs import METRIC_COLUMNS
from twin.study.spec import RunTask, load_study

STUDY = """\
seeds = [1]
[base]
methods = ["pblf_ff", "nonc"]
duration = 1
[grid]
calib_error = ["0,0,0", "12,0,0"]
latency_ms = [0, 60]
"""


def numbers(folder: Path) -> list[dict[str, str]]:
    """results.csv without the wall time (the only column that may differ between engines)."""
    with (folder / "results.csv").open(newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The study file."""
    d = tmp_path_factory.mktemp("study")
    (d / "study.toml").write_text(STUDY)
    return d / "study.toml"


@pytest.fixture(scope="module")
def two_workers(study: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The study run once on two local workers."""
    out = tmp_path_factory.mktemp("two")
    res = run_study(load_study(study), out, workers=2, progress=False)
    assert res.computed == 8 and res.failed == 0 and not res.interrupted
    return out


def test_a_study_writes_one_row_per_point_method_and_seed(two_workers: Path) -> None:
    """results.csv has the swept options as written, every metric, and status ok."""
    rows = numbers(two_workers)
    assert len(rows) == 8
    assert [r["calib_error"] for r in rows[::2]] == ["0,0,0", "0,0,0", "12,0,0", "12,0,0"]
    assert {r["latency_ms"] for r in rows} == {"0", "60"}
    assert all(r["status"] == "ok" and float(r["rmse_x_mm"]) > 0 for r in rows)
    assert "placement_pct" in rows[0] and "max_alpha_deg" in rows[0]
    nonc = [r for r in rows if r["method"] == "nonc"]
    # Non-C follows the calibration: 12 mm of base error shows in x.
    assert float(nonc[2]["mae_x_mm"]) > 5 * float(nonc[0]["mae_x_mm"])
    assert (two_workers / "map_calib_error__latency_ms.png").stat().st_size > 10_000
    assert (two_workers / "metrics_latency_ms.png").is_file()


def test_running_it_again_computes_nothing_and_rewrites_the_same_results(
    study: Path, two_workers: Path
) -> None:
    """A second call finds every run stored."""
    before = (two_workers / "results.csv").read_text()
    res = run_study(load_study(study), two_workers, progress=False)
    assert res.computed == 0 and res.reused == 8
    assert (two_workers / "results.csv").read_text() == before


def test_study_json_names_the_machine_of_its_runs_and_a_mix_of_machines_is_noted(
    study: Path, two_workers: Path, tmp_path: Path
) -> None:
    """study.json counts the runs per machine they were computed on (this one here); a folder
    whose stored runs came from two kinds of machine says so, in study.json and in a note."""
    doc = json.loads((two_workers / "study.json").read_text())
    assert doc["computed_on"] == {computed_on(): 8}
    out = tmp_path / "mixed"
    shutil.copytree(two_workers, out)
    first = sorted((out / "runs").glob("*.json"))[0]
    row = json.loads(first.read_text())
    row["computed_on"] = "aarch64 another machine; OpenBLAS ARMV8; numpy 2.4.6"
    first.write_text(json.dumps(row))
    res = run_study(load_study(study), out, progress=False)
    assert res.computed == 0
    assert "computed on 2 kinds of machine" in res.note
    doc = json.loads((out / "study.json").read_text())
    assert doc["computed_on"] == {computed_on(): 7, row["computed_on"]: 1}
    assert numbers(out) == numbers(two_workers)  # the note changes nothing in the numbers


def test_an_interrupted_study_keeps_what_finished_and_one_worker_agrees(
    study: Path, two_workers: Path, tmp_path: Path
) -> None:
    """Ctrl-C after the first result keeps it; the rest then runs on one worker, and every number
    equals the two-worker study's."""
    seen: list[Any] = []

    def stop(task: RunTask, row: dict[str, Any]) -> None:
        seen.append(task)
        raise KeyboardInterrupt

    res = run_study(load_study(study), tmp_path, workers=1, progress=False, on_result=stop)
    assert res.interrupted and res.computed == 1
    assert len(numbers(tmp_path)) == 1
    res = run_study(load_study(study), tmp_path, workers=1, progress=False)
    assert res.computed == 7 and res.reused == 1
    assert numbers(tmp_path) == numbers(two_workers)


def test_the_plots_drawn_on_the_workers_are_the_ones_drawn_here(
    study: Path, two_workers: Path
) -> None:
    """Each PNG the study's workers drew equals, byte for byte, the figure drawn in this process
    from results.csv."""
    from twin.study.plots import draw, figures

    with (two_workers / "results.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    todo = figures(load_study(study), rows)
    assert [f.name for f in todo] == json.loads((two_workers / "study.json").read_text())["plots"]
    for f in todo:
        assert (two_workers / f.name).read_bytes() == draw(f), f.name


def test_plots_are_drawn_here_when_the_cluster_cannot_draw_them(study: Path) -> None:
    """A cluster whose workers fail at drawing (here, a client whose gather raises, as for a
    worker without matplotlib): the figures are drawn in this process instead."""
    from twin.study.engine import draw_on_cluster
    from twin.study.plots import draw, figures

    class NoDrawing:
        def submit(self, *a: Any, **k: Any) -> None:
            return None

        def gather(self, futures: Any) -> list[bytes]:
            raise ModuleNotFoundError("No module named 'matplotlib'")

    rows = [
        {"point": "0", "calib_error": "0,0,0", "latency_ms": "0", "method": "pblf", "seed": "0"}
        | {"status": "ok"}
        | {c: "0.1" for c in METRIC_COLUMNS}
    ]
    todo = figures(load_study(study), rows)
    assert draw_on_cluster(NoDrawing(), todo) == [draw(f) for f in todo]


def test_the_local_workers_run_without_the_profiler_or_the_malloc_trim_setting(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Without --dashboard, the local cluster's workers have Dask's statistical profiler off,
    none of them has MALLOC_TRIM_THRESHOLD_ in its environment, and its scheduler hands each
    worker one task per thread."""
    import os

    from twin.study.engine import WORKER_PROFILER, close_client, start_client

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    client, _ = start_client(1, None, dashboard=False)
    try:
        import dask

        seen = client.run(lambda: dask.config.get(WORKER_PROFILER))
        trim = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
        saturation = client.run_on_scheduler(
            lambda dask_scheduler: dask_scheduler.WORKER_SATURATION
        )
    finally:
        close_client(client)
    assert list(seen.values()) == [False]
    assert list(trim.values()) == [None]
    assert saturation == 1.0


def test_the_plots_go_first_to_the_workers_that_have_matplotlib_loaded(study: Path) -> None:
    """Two metrics figures and a map on a warmed worker and a cold one: a metrics figure each,
    and the map to the warmed worker (which finishes its figure first); with both warmed, the
    dearest figures are spread before the map; the placement depends on nothing else."""
    from twin.study.engine import plot_workers
    from twin.study.plots import figures

    rows = [
        {"point": "0", "calib_error": "0,0,0", "latency_ms": "0", "method": "pblf", "seed": "0"}
        | {"status": "ok"}
        | {c: "0.1" for c in METRIC_COLUMNS}
    ]
    todo = figures(load_study(study), rows)
    assert [len(f.options) for f in todo] == [1, 1, 2]
    assert plot_workers(todo, ["tcp://b", "tcp://a"], {"tcp://a"}) == [
        "tcp://a",
        "tcp://b",
        "tcp://a",
    ]
    assert plot_workers(todo, ["tcp://a", "tcp://b"], {"tcp://b"}) == [
        "tcp://b",
        "tcp://a",
        "tcp://b",
    ]
    both = plot_workers(todo, ["tcp://a", "tcp://b"], {"tcp://a", "tcp://b"})
    assert both[0] != both[1]
    assert plot_workers(todo, ["tcp://a"], set()) == ["tcp://a"] * 3


def test_another_study_in_the_same_folder_says_so_and_leaves_only_its_own_plots(
    study: Path, two_workers: Path, tmp_path: Path
) -> None:
    """A study sweeping only latency_ms over the same runs, given a folder of the study above:
    it reuses the stored runs, says the folder held another study, and the calib_error plots
    (which it does not draw) are gone."""
    import shutil

    out = tmp_path / "out"
    shutil.copytree(two_workers, out)
    assert list(out.glob("*calib_error*.png"))
    other = tmp_path / "other.toml"
    other.write_text(
        STUDY.replace('calib_error = ["0,0,0", "12,0,0"]', "").replace(
            "[base]", '[base]\ncalib_error = "12,0,0"'
        )
    )
    res = run_study(load_study(other), out, workers=1, progress=False)
    assert res.computed == 0 and res.reused == 4
    assert "held the results of a study with other contents" in res.note and str(study) in res.note
    assert not list(out.glob("*calib_error*.png")) and list(out.glob("*.png"))


def test_a_local_cluster_that_fails_to_start_is_tried_again_then_refused_in_words(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """distributed's IO-loop start assert (a loaded machine) is retried; after the last try the
    study stops with one EngineError that says what to do, not with distributed's assert."""
    import distributed

    from twin.study import engine

    tries: list[int] = []

    def flaky(ok_after: int) -> Any:
        def make(**_: Any) -> object:
            tries.append(1)
            if len(tries) <= ok_after:
                raise AssertionError("loop is not None")
            return "cluster"

        return make

    monkeypatch.setattr(distributed, "Client", lambda cluster: ("client", cluster))
    monkeypatch.setattr(distributed, "LocalCluster", flaky(1))
    client, words = engine.start_client(2, None, False)
    assert client == ("client", "cluster") and len(tries) == 2 and "2 single-threaded" in words
    tries.clear()
    monkeypatch.setattr(distributed, "LocalCluster", flaky(99))
    with pytest.raises(engine.EngineError, match="did not start .* run the same command again"):
        engine.start_client(2, None, False)
    assert len(tries) == engine.LOCAL_START_ATTEMPTS


def test_a_recorded_study_writes_each_run_s_cell_log_and_computes_a_missing_one_again(
    tmp_path: Path,
) -> None:
    """record = true: one cell log per run under DIR/logs, readable, of its run's samples; a
    second run reuses everything, and a deleted log's run is computed again."""
    from twin.logs import read_cell_log

    study = tmp_path / "s.toml"
    study.write_text(
        'record = true\n[base]\nmethods = ["pblf"]\nduration = 1\n[grid]\nlatency_ms = [0, 30]\n'
    )
    out = tmp_path / "out"
    assert run_study(load_study(study), out, workers=1, progress=False).computed == 2
    logs = sorted((out / "logs").glob("*.mcap"))
    assert [p.name for p in logs] == ["point0_pblf_seed0.mcap", "point1_pblf_seed0.mcap"]
    log = read_cell_log(logs[1])
    assert log.header.method == "pblf" and log.n_joint_samples > 200
    again = run_study(load_study(study), out, workers=1, progress=False)
    assert again.computed == 0 and again.reused == 2
    logs[0].unlink()
    third = run_study(load_study(study), out, workers=1, progress=False)
    assert third.computed == 1 and logs[0].is_file()
