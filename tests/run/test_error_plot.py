"""errors.png drawn by the helper process (forked or spawned, started by the run or before it) is
the same file as drawn in the run's own process; a failure in the helper reaches the run; leaving
on an error stops the helper."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from twin.run import plot_helper
from twin.run.build import prepare_scenario
from twin.run.error_plot import ErrorPlotter, draw_errors, error_curves
from twin.run.experiment import MethodRun, run_method
from twin.run.scenario import Scenario


@pytest.fixture(scope="module")
def results() -> dict[str, MethodRun]:
    """Two short runs."""
    sc = Scenario(methods=("pblf", "nonc"), duration_s=0.6, settle_s=0.3, hold_s=1.0)
    prep = prepare_scenario(sc)
    return {m: run_method(prep, m) for m in sc.methods}


@pytest.mark.parametrize("start", ["fork", "spawn"])
def test_the_helper_draws_the_same_file(
    results: dict[str, MethodRun], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, start: str
) -> None:
    """Helper (forked or spawned) and in-process drawing give byte-identical PNGs."""
    monkeypatch.setattr(plot_helper, "start_method", lambda: start)
    here = tmp_path / "here.png"
    draw_errors(here, error_curves(results))
    with ErrorPlotter(processes_busy=0) as plotter:
        assert plotter._helper is not None  # a helper was started
        plotter.draw(tmp_path / "helper.png", results)
    assert (tmp_path / "helper.png").read_bytes() == here.read_bytes()


def test_the_helper_is_forked_only_while_no_other_thread_runs() -> None:
    """A process of one thread forks its helper; beside another thread it spawns it."""
    import threading

    if threading.active_count() == 1:
        assert plot_helper.start_method() == "fork"
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        assert plot_helper.start_method() == "spawn"
    finally:
        stop.set()
        other.join()


def test_a_failure_in_the_helper_is_raised(results: dict[str, MethodRun], tmp_path: Path) -> None:
    """A folder that does not exist, or a folder where the file goes: the helper's error comes
    back as the run's own, the OSError it would have raised drawing in the run's process (which
    the command line turns into one line naming the file)."""
    missing = tmp_path / "missing" / "errors.png"
    with pytest.raises(FileNotFoundError) as e, ErrorPlotter(processes_busy=0) as plotter:
        plotter.draw(missing, results)
    assert e.value.filename == str(missing)
    (tmp_path / "errors.png").mkdir()
    with pytest.raises(IsADirectoryError), ErrorPlotter(processes_busy=0) as plotter:
        plotter.draw(tmp_path / "errors.png", results)


def test_leaving_on_an_error_stops_the_helper() -> None:
    """An error inside the block ends the helper process at once."""
    plotter = ErrorPlotter(processes_busy=0)
    assert plotter._helper is not None
    proc = plotter._helper.proc
    with pytest.raises(KeyError), plotter:
        raise KeyError("the run failed")
    assert not proc.is_alive()


def test_without_a_free_core_it_draws_here(results: dict[str, MethodRun], tmp_path: Path) -> None:
    """As many busy processes as cores: no helper, the file is drawn in this process."""
    with ErrorPlotter(processes_busy=10_000) as plotter:
        assert plotter._helper is None
        plotter.draw(tmp_path / "errors.png", results)
        assert (tmp_path / "errors.png").stat().st_size > 10_000


def test_a_helper_started_early_is_used_or_stopped(
    results: dict[str, MethodRun], tmp_path: Path
) -> None:
    """A helper started before the run draws its errors.png; one the run has no core for is
    stopped at once; stopping it again changes nothing."""
    early = plot_helper.start_helper()
    assert early is not None
    with ErrorPlotter(processes_busy=0, helper=early) as plotter:
        assert plotter._helper is early
        plotter.draw(tmp_path / "early.png", results)
    assert (tmp_path / "early.png").stat().st_size > 10_000 and not early.proc.is_alive()
    unused = plot_helper.start_helper()
    assert unused is not None
    with ErrorPlotter(processes_busy=10_000, helper=unused) as plotter:
        assert plotter._helper is None
    assert not unused.proc.is_alive()
    unused.stop()


_MISSING_FONT = """
from matplotlib.font_manager import FontProperties, findfont
from twin.run.error_figure import agg_pyplot
agg_pyplot()
findfont(FontProperties(family="NoSuchFontFamily"))
print("drawn")
"""


def test_a_missing_font_says_nothing_on_stderr() -> None:
    """A font matplotlib cannot find (as with a font cache left by another venv) falls back
    without a 'findfont' line on the command's stderr."""
    r = subprocess.run(
        [sys.executable, "-c", _MISSING_FONT], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0 and "drawn" in r.stdout, r.stderr
    assert "findfont" not in r.stderr, r.stderr
