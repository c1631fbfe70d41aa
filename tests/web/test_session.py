"""twin/web/session.py: the simulation thread follows the commands the panel posts."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from twin.model.cell import nominal_cell
from twin.run import Scenario, prepare_scenario, run_methods, summarize
from twin.web.session import Session, Settings
from twin.web.session_commands import PauseCmd, PlayPlanCmd, ResetCmd, RunCmd, StepCmd


def _wait(cond: Callable[[], bool], timeout: float = 60.0) -> bool:
    end = time.time() + timeout
    while time.time() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


def test_run_pause_step_play_and_reset() -> None:
    """Run advances samples, pause stops them, step adds one, play-plan walks the plan, reset clears."""
    scenes: list[int] = []
    s = Session(nominal_cell(), lambda snap: scenes.append(1), lambda snap: None)
    s.start()
    try:
        assert _wait(lambda: s.status.startswith("ready"), 120)
        s.settings.speed = "as fast as possible"
        s.post(RunCmd())
        assert _wait(lambda: len(s.samples.get("pblf", [])) > 20)
        s.post(PauseCmd())
        assert _wait(lambda: s.status.startswith("paused"))
        n = len(s.samples["pblf"])
        time.sleep(0.3)
        assert len(s.samples["pblf"]) == n
        s.post(StepCmd())
        assert _wait(lambda: len(s.samples["pblf"]) == n + 1)
        s.post(PlayPlanCmd())
        assert _wait(lambda: s.preview_k > 5)
        assert s.status.startswith("plan preview")
        s.post(ResetCmd())
        assert _wait(lambda: s.status.startswith("ready") and not s.samples["pblf"])
        assert scenes and not s.errors
    finally:
        s.stop()


@contextmanager
def _finished(sc: Scenario, method: str) -> Iterator[Session]:
    """A session that has run sc with method to the end, as fast as possible; stopped after."""
    settings = Settings(scenario=sc, method=method, speed="as fast as possible")
    s = Session(nominal_cell(), lambda snap: None, lambda snap: None, settings)
    s.start()
    try:
        assert _wait(lambda: s.status.startswith("ready"), 120)
        s.post(RunCmd())
        assert _wait(lambda: s.summary is not None, 120)
        yield s
    finally:
        s.stop()


def test_a_step_after_the_end_says_the_finished_run_was_cleared() -> None:
    """Step on a finished run starts a new one, and the status says the old results went."""
    sc = Scenario.from_preset("paper-sim", duration_s=0.3, settle_s=0.0, hold_s=1.0)
    with _finished(sc, "pblf") as s:
        s.post(StepCmd())
        assert _wait(lambda: s.status.startswith("stepped"))
        assert s.status.endswith(
            " s (a new run: the finished run's plots and results were cleared)"
        ), s.status
        assert s.summary is None and len(s.samples["pblf"]) == 1


def test_the_page_and_the_command_line_give_the_same_numbers() -> None:
    """A run through the web session and the same scenario headless report identical metrics."""
    sc = Scenario.from_preset("paper-sim", duration_s=1.5, settle_s=0.5, hold_s=1.0, seed=4)
    with _finished(sc, "pblf_ff") as s:
        web = s.summary
    assert web is not None
    prep = prepare_scenario(sc)
    cli = summarize(prep, run_methods(prep, ("pblf_ff",), parallel=False))
    for d in (web, cli):
        for m in d["methods"].values():
            m.pop("wall_s"), m.pop("realtime_factor")
    assert web == cli
    assert web["scenario"]["gains"]["values"] == sc.gains.as_dict()


def test_a_ply_runs_course_after_course_and_matches_the_command_line() -> None:
    """With ply 2 the session lays both courses one after the other, keeps the first course's tow
    in the scene while the second is laid, and reports the same ply figures as headless."""
    from twin.run.ply import prepare_ply, run_ply

    sc = Scenario.from_preset("paper-sim", duration_s=1.5, settle_s=0.5, hold_s=1.0, ply=2)
    settings = Settings(scenario=sc, method="pblf_ff", speed="as fast as possible")
    snaps: list = []  # type: ignore[type-arg]
    s = Session(nominal_cell(), snaps.append, lambda snap: None, settings)
    s.start()
    try:
        assert _wait(lambda: s.status.startswith("ready") and "ply of 2" in s.status, 180)
        assert len(s.latest.ply_planned) == 1
        s.post(RunCmd())
        assert _wait(lambda: s.course_i == 1, 120)
        assert _wait(lambda: s.summary is not None, 120)
        web = s.summary
        assert web is not None and not s.errors
        # The summary is set just before the final scene snapshot goes out: wait for it.
        assert _wait(lambda: any(x.tow is not None and len(x.tow.ribbons) == 2 for x in snaps), 20)
        tows = [x.tow for x in snaps if x.tow is not None]
        assert max(len(t.ribbons) for t in tows) == 2
        # The page's snapshot follows the scene's: wait for it too.
        assert _wait(
            lambda: s.latest.placement is not None and s.latest.placement.course == 2, 20
        ), s.latest.status
    finally:
        s.stop()
    preps = prepare_ply(sc)
    runs = run_ply(preps, ("pblf_ff",), parallel=False)
    cli = summarize(preps[0], runs[0], list(zip(preps[1:], runs[1:], strict=True)))
    assert web["methods"]["pblf_ff"]["ply"] == cli["methods"]["pblf_ff"]["ply"]
    assert web["methods"]["pblf_ff"]["placement"] == cli["methods"]["pblf_ff"]["placement"]


def test_a_recorded_page_run_downloads_its_cell_logs_and_leaves_nothing_behind(
    tmp_path: Path,
) -> None:
    """Record on: the finished run's downloads hold a zip of each method's cell log, which reads
    as the run (one joint sample per sample); its folder in the temp folder is gone."""
    import io
    import zipfile

    from twin.logs import log_from_bytes
    from twin.web.run_logs import LOGS_ZIP

    sc = Scenario.from_preset("paper-sim", duration_s=0.6, settle_s=0.3, hold_s=1.0)
    settings = Settings(scenario=sc, method="compare", speed="as fast as possible", record=True)
    s = Session(nominal_cell(), lambda snap: None, lambda snap: None, settings)
    s.start()
    try:
        assert _wait(lambda: s.status.startswith("ready"), 120)
        s.post(RunCmd())
        assert _wait(lambda: s.summary is not None, 120)
        data = s.downloads[LOGS_ZIP]
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            names = sorted(z.namelist())
            assert names == sorted(f"{m}.mcap" for m in s.summary["methods"])
            log = log_from_bytes(z.read("pblf.mcap"), "pblf.mcap")
        assert log.n_joint_samples == len(s.samples["pblf"]) and log.header.method == "pblf"
        assert not s.run_logs.recording
    finally:
        s.stop()
