"""The web twin's simulation thread: the only code that touches pybullet while the page is up.

GUI callbacks never call the plant, the filters or the controllers. They put commands on a queue
(``Session.post``) and change ``Settings`` under the lock; the thread takes the commands between
samples, steps the closed loop(s) and publishes immutable snapshots (``twin.web.snapshot``): the
scene at up to 45 Hz, the panel (status, plots, plan, results) at 10 Hz. Runs are built exactly as
the headless mode builds them (``twin.run.build``), so a page and a command line running the same
scenario get the same numbers (design.md §14).

One session serves every connected page: they all see the same simulation.
"""

from __future__ import annotations

import json
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from planner.mandrels import Mandrel
from planner.surface import surface_of
from planner.trajectory import RelativeTrajectory
from twin.control.registry import METHOD_KEYS
from twin.model.cell import Cell
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import TwinError
from twin.model.pose_error import pose_error_mm_deg
from twin.model.timing import timing_profile
from twin.run.bug_log import BUG_LOG_MARK, log_bug
from twin.run.build import Prepared, build_loop, prepare
from twin.run.course import (
    PlannedCourse,
)
from twin.run.experiment import MethodRun
from twin.run.loop import ClosedLoop, Record, Sample
from twin.run.placement import CourseFrame
from twin.run.report import method_placements, runs_zip, summarize
from twin.run.scenario import DEFAULT_TIMING, Scenario
from twin.sensing.sensor import OBJECTS
from twin.web.laid_tow import LaidTowView
from twin.web.plan_job import PlanJob
from twin.web.results_view import cut_phrase
from twin.web.run_logs import LOGS_ZIP, RunLogs
from twin.web.session_commands import (
    STOPS_PLAYING,
    WAITS_FOR_PLANNING,
    Command,
    LoadMandrelCmd,
    LoadTrajectoryCmd,
    NoopCmd,
    PauseCmd,
    PlayPlanCmd,
    PreviewCmd,
    ReloadBuiltinCmd,
    ResetCmd,
    RunCmd,
    SettingsCmd,
    StepCmd,
    StopPlanCmd,
)
from twin.web.snapshot import PanelSnapshot, PlacementPlot, PlotData, SceneSnapshot

__all__ = ["COMPARE", "Settings", "Session", "SPEEDS", "PlanJob", "BUG_LOG_MARK"]

SPEEDS = {"real time": 1.0, "x5": 5.0, "as fast as possible": math.inf}
"""Simulation speed choices: simulated seconds per wall second."""
BUFFER = 2000
"""Samples kept in the rolling plot buffers (60 s)."""
COMPARE = "compare"
"""The method setting that runs every method side by side."""


def page_scenario() -> Scenario:
    """The page's first scenario: paper-sim's course, errors and gains on a real cell's timing
    (the default profile; the preset itself is delay-free, as the paper's simulation was). It
    names paper-sim as the preset it starts from, as ``run --preset paper-sim --timing cell``
    does: the scenario line says what differs from it (``preset_words``), and summary.json's
    scenario block holds every value."""
    return Scenario.from_preset("paper-sim", timing=timing_profile(DEFAULT_TIMING))


@dataclass
class Settings:
    """What the panel sets (written under the session's lock, read by the thread)."""

    scenario: Scenario = field(default_factory=lambda: page_scenario())
    """The scenario of the next run (its gains included)."""
    method: str = "pblf"
    """A method key, or COMPARE (every method side by side)."""
    compare_shown: str = "pblf"
    """In Compare: the method whose robots and plots the page shows (the others are ghost heads)."""
    speed: str = "real time"
    """A key of SPEEDS."""
    record: bool = False
    """Write each method's next run as a cell log (the Results folder downloads them)."""


class Session:
    """One simulation for all pages. ``start()`` launches the thread; ``post(cmd)`` commands it."""

    def __init__(
        self,
        cell: Cell,
        on_scene: Callable[[SceneSnapshot], None],
        on_panel: Callable[[PanelSnapshot], None],
        settings: Settings | None = None,
        max_speed: float = math.inf,
    ) -> None:
        """max_speed: the fastest the run goes, in simulated seconds per wall second, whatever
        the speed setting says (a visitor's twin is capped so that none starves the others)."""
        self.cell = cell
        self.settings = settings or Settings()
        self.max_speed = max_speed
        self.last_command_s = time.monotonic()
        """When the page last sent a command (``time.monotonic``): an idle twin is ended."""
        self.lock = threading.Lock()
        self._cmds: queue.Queue[Command] = queue.Queue()
        self._on_scene = on_scene
        self._on_panel = on_panel
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="simulation", daemon=True)
        # State of the simulation thread (only it writes these).
        self.status = "loading"
        self.planned: PlannedCourse | None = None
        self.planning: PlanJob | None = None
        """The course being loaded and planned (None: none)."""
        self.prep: Prepared | None = None
        self.ply_planned: list[PlannedCourse] = []
        """A ply's further courses (empty: one course)."""
        self.course_i = 0
        """The course of the ply being laid (0: the first)."""
        self.done_courses: list[tuple[Prepared, dict[str, MethodRun]]] = []
        """The ply's courses laid so far, with every method's record."""
        self.run_logs = RunLogs()
        """The cell logs of a recorded run."""
        self.laid = LaidTowView()
        """The tow laid so far, as the scene and the placement plot show it."""
        self.loops: dict[str, ClosedLoop] = {}
        self.samples: dict[str, list[Sample]] = {}
        self.running = False
        self.finished = False
        self.summary: dict[str, Any] | None = None
        self.shadow: Any = None
        """The page's shadow session (``twin.shadow.runner.ShadowSession``), set by the server
        when it follows a cell's stream; its own thread owns its plant."""
        self.downloads: dict[str, bytes] = {}
        self.scene_ticks = 0
        self.preview_k = 0
        self._previewed = False  # a plan preview posed the plant: the next run starts afresh
        self.playing_plan = False  # the plan preview is playing, one sample per control interval
        self.errors: list[str] = []
        self._built = (self.settings.scenario, self.settings.method)
        self._record = False
        self.latest = self._panel_snapshot()
        """The last panel snapshot (replaced, never changed: safe to read from any thread)."""

    # ------------------------------------------------------------------ GUI side
    def post(self, cmd: Command) -> None:
        """Queue a command for the simulation thread (``twin.web.session_commands``)."""
        if not isinstance(cmd, NoopCmd):
            self.last_command_s = time.monotonic()
        self._cmds.put(cmd)

    def rebind(
        self,
        on_scene: Callable[[SceneSnapshot], None],
        on_panel: Callable[[PanelSnapshot], None],
    ) -> None:
        """Publish to these hooks from the next snapshot on (a reloaded page's new panel takes
        the session over; a page that left gets hooks that drop what they are given)."""
        self._on_scene = on_scene
        self._on_panel = on_panel

    def start(self) -> None:
        """Start the simulation thread."""
        self.thread.start()

    def stop(self) -> None:
        """Stop the thread (joins it) and release the plants."""
        self._stop.set()
        self.post(NoopCmd())
        self.thread.join(timeout=10)

    @property
    def shown(self) -> str:
        """The method whose robots the scene shows."""
        m = self.settings.method
        return self.settings.compare_shown if m == COMPARE else m

    @property
    def sim_time(self) -> float:
        """Simulated time of the shown run [s]."""
        s = self.samples.get(self.shown)
        return s[-1].t if s else 0.0

    # ------------------------------------------------------------------ thread
    def _run(self) -> None:
        self._load(None, None)
        last_scene = last_panel = 0.0
        sim_clock = time.perf_counter()
        try:
            while not self._stop.is_set():
                self._handle_commands(block=not (self.running or self.playing_plan))
                self._poll_planning()
                if self.playing_plan:
                    self._play_plan_step()
                if self._stop.is_set():
                    break
                if self.running:
                    speed = min(SPEEDS.get(self.settings.speed, 1.0), self.max_speed)
                    self._step_all()
                    now = time.perf_counter()
                    if math.isfinite(speed):
                        sim_clock += CONTROL_DT / speed
                        wait = sim_clock - now
                        if wait > 0:
                            time.sleep(wait)
                        elif wait < -0.5:
                            sim_clock = now  # fell behind: do not try to catch up in a burst
                    if self.finished:
                        self.running = False
                        self._finish()
                now = time.perf_counter()
                # Up to 45 Hz: at real time that is every 30 ms sample (a 1/30 s gate would skip half).
                if now - last_scene >= 1 / 45 or not self.running:
                    self._publish_scene()
                    last_scene = now
                if now - last_panel >= 0.1 or not self.running:
                    self._publish_panel()
                    last_panel = now
                if not self.running:
                    sim_clock = time.perf_counter()
        finally:
            if self.planning is not None:
                self.planning.cancel()
                self.planning.join(10)
            self._close_loops()
            self.run_logs.discard()

    def _publish_scene(self) -> None:
        snap = self.scene_snapshot()
        if snap is None:
            return
        try:
            self._on_scene(snap)
            self.scene_ticks += 1
        except Exception as e:  # a scene glitch must not stop the simulation
            self._glitch("scene", e)

    def _glitch(self, where: str, e: Exception) -> None:
        """Keep a failed scene or panel update (a bug of ours, not the user's) and log it the first
        time it happens: the page goes on, but the failure must not hide."""
        what = f"{where}: {type(e).__name__}: {e}"
        if what in self.errors:
            return
        self.errors.append(what)
        log_bug(f"{where} update", e)

    def _panel_snapshot(self) -> PanelSnapshot:
        return PanelSnapshot(
            self.status,
            self.plot_data(),
            self.planned,
            self.summary,
            self.downloads,
            self._built[0],
            self._built[1],
            self.running,
            self.preview_k,
            self.playing_plan,
            tuple(self.ply_planned),
            self.placement_plot(),
        )

    def _publish_panel(self) -> None:
        self.latest = snap = self._panel_snapshot()
        try:
            self._on_panel(snap)
        except Exception as e:  # a panel glitch must not stop the simulation
            self._glitch("panel", e)

    def _handle_commands(self, block: bool) -> None:
        try:
            cmd = self._cmds.get(timeout=0.1) if block else self._cmds.get_nowait()
        except queue.Empty:
            return
        while True:
            self._apply(cmd)
            try:
                cmd = self._cmds.get_nowait()
            except queue.Empty:
                return

    def _apply(self, cmd: Command) -> None:
        if isinstance(cmd, STOPS_PLAYING):
            self.playing_plan = False
        if self.planning is not None and isinstance(cmd, WAITS_FOR_PLANNING):
            # The page shows the course being planned: running the old one would mislead.
            self.planning.note = " (Run waits for the new course: click it again when ready)"
            self.status = self._planning_status()
            return
        match cmd:
            case RunCmd():
                if self.finished or not self.loops or self._previewed:
                    self._reset()
                self.running = bool(self.loops)
            case PauseCmd():
                if self.running:
                    self.running = False
                    self.status = f"paused at t = {self.sim_time:.2f} s"
            case StepCmd():
                self.running = False
                cleared = ""
                if self.finished or not self.loops or self._previewed:
                    if self.finished:
                        cleared = " (a new run: the finished run's plots and results were cleared)"
                    self._reset()
                if self.loops:
                    self._step_all()
                    if self.finished:
                        self._finish()
                    self.status = f"stepped to t = {self.sim_time:.2f} s{cleared}"
            case ResetCmd() | SettingsCmd():
                # A new scenario, method or gains: stop, rebuild the loops (the course stays).
                # Reset also cancels a course being planned: the loaded course stays.
                had_run = bool(self.samples) and any(self.samples.values())
                was_running = self.running
                self.running = False
                if isinstance(cmd, ResetCmd):
                    self._cancel_planning()
                if self.planning is None:
                    news = ""
                    if had_run:
                        cleared = (
                            "the run was stopped, its plots and results cleared"
                            if was_running
                            else "the last run's plots and results were cleared"
                        )
                        said = cmd.news if isinstance(cmd, SettingsCmd) else ""
                        news = f"{said or 'reset'}: {cleared}"
                    self._reset(news)
            case LoadTrajectoryCmd(trajectory=traj, mandrel=on):
                self.running = False
                self._load(traj, on or (self.planned.mandrel if self.planned else None))
            case LoadMandrelCmd(mandrel=mandrel):
                self.running = False
                self._load(self.planned.trajectory if self.planned else None, mandrel)
            case ReloadBuiltinCmd():
                self.running = False
                self._load(None, None)
            case PreviewCmd(k=k):
                self.playing_plan = False
                self.preview_k = int(k)
                self._pose_preview()
            case PlayPlanCmd(k=k):
                # From where the scrubber is (from the start if it is at the end).
                self.running = False
                self.playing_plan = True
                n = len(self.planned.trajectory) if self.planned else 0
                at = int(k) if k is not None else self.preview_k
                self.preview_k = 0 if at >= n - 1 else max(0, at)
                self._pose_preview()  # the first sample played; each step poses the next
            case StopPlanCmd():
                self.playing_plan = False
            case NoopCmd():
                pass

    # ------------------------------------------------------------------ scenario
    def _load(self, traj: RelativeTrajectory | None, mandrel: Mandrel | None) -> None:
        """(Re)load the course in a planning job (the scenario's built-ins where None); a newer
        load supersedes a running one. The loaded course stays until the new one is planned."""
        with self.lock:
            sc = self.settings.scenario
        self._cancel_planning()
        self.running = False
        self.planning = PlanJob(self.cell, sc, traj, mandrel)
        self.status = self._planning_status()
        self._publish_panel()

    def _cancel_planning(self) -> None:
        if self.planning is not None:
            self.planning.cancel()
            self.planning = None
            if self.planned is not None:
                self.status = f"ready: {self.planned.description} (the new course was not loaded)"

    def _planning_status(self) -> str:
        job = self.planning
        if job is None:
            return self.status
        return f"planning: {job.stage} {100 * job.fraction:.0f} %{job.note}"

    def _poll_planning(self) -> None:
        """Adopt a finished planning job's course, or report why it failed."""
        job = self.planning
        if job is None:
            return
        if not job.done.is_set():
            self.status = self._planning_status()
            return
        self.planning = None
        if job.result is not None:
            self.planned = job.result
            self.ply_planned = list(job.ply)
            self._reset()
        else:
            keep = f"; still loaded: {self.planned.description}" if self.planned else ""
            self.status = f"cannot plan this course: {job.error}{keep}"

    def _close_loops(self) -> None:
        for loop in self.loops.values():
            loop.close()
        self.loops = {}

    @property
    def n_courses(self) -> int:
        """Courses of the ply that runs (1: a single course)."""
        return 1 + len(self.ply_planned)

    def _reset(self, news: str = "") -> None:
        """Fresh loops on the loaded course; the status says 'ready', with ``news`` (why the
        last run went) right after it: the line is cut at the panel's ``STATUS_CHARS``."""
        self._close_loops()
        self.samples = {}
        self.finished = False
        self._previewed = False
        self.preview_k = 0  # the plant starts afresh: the plan's slider goes back to its start
        self.summary = None
        self.downloads = {}
        self.course_i = 0
        self.done_courses = []
        self.laid.reset()
        self.run_logs.discard()
        if self.planned is None:
            return
        with self.lock:
            st = self.settings
            self._built = (st.scenario, st.method)
            self._record = st.record
        if self._build_course(0):
            ply = f" (a ply of {self.n_courses} courses)" if self.n_courses > 1 else ""
            ready = f"ready ({news})" if news else "ready"
            self.status = (
                f"{ready}: {self.planned.description}{self._cut_note()}{ply}"
                f"{self._infeasible_note()}"
            )

    def _infeasible_note(self) -> str:
        """'; plan NOT feasible: ...' when the course's feasibility preview found a failure in
        the part that runs; '; NOT feasible only after the cut ...' when the course length stops
        the run before its first failure."""
        rep = self.planned.report if self.planned is not None else None
        ff = rep.first_failure if rep is not None else None
        if ff is None:
            return ""
        where = f"{ff.kind.value} at t = {ff.t:.2f} s"
        if self.prep is not None and ff.k >= self.prep.course_samples:
            return f"; the plan is NOT feasible only after the cut ({where})"
        return f"; plan NOT feasible: {where} (see Plan preview)"

    def _cut_note(self) -> str:
        """' (cut after T s of its D s)' when the scenario's course length cuts the course."""
        if self.prep is None or self.planned is None:
            return ""
        n, whole = self.prep.course_samples, self.planned.trajectory.duration
        if n >= len(self.planned.trajectory):
            return ""
        return f" ({cut_phrase((n - 1) * CONTROL_DT, whole)})"

    def _build_course(self, i: int) -> bool:
        """Fresh loops for course i of the ply; False (and the reason in the status) if the
        course cannot run."""
        self._close_loops()
        self.samples = {}
        planned = self.planned if i == 0 else self.ply_planned[i - 1]
        assert planned is not None
        sc_built, method = self._built
        methods = METHOD_KEYS if method == COMPARE else (method,)
        sc = replace(sc_built, methods=methods)
        try:
            self.prep = prepare(sc, planned, self.cell)
            for m in sc.methods:
                self.loops[m] = build_loop(self.prep, m)
                self.samples[m] = []
        except TwinError as e:
            self._close_loops()
            self.prep = None
            where = f"course {i + 1} of the ply: " if i else ""
            self.status = f"cannot run this course: {where}{e}"
            return False
        self.course_i = i
        if self._record:
            self.run_logs.start_course(self.prep, self.loops, i + 1)
        mandrel = planned.mandrel
        frame = None
        if mandrel is not None:
            desired = planned.trajectory.poses[: self.prep.course_samples]
            frame = CourseFrame(desired, surface_of(mandrel.mesh), sc.tow, CONTROL_DT)
        self.laid.start_course(frame)
        return True

    def _step_all(self) -> None:
        for m, loop in self.loops.items():
            if not loop.done:
                self.samples[m].append(loop.step())
        done = bool(self.loops) and all(loop.done for loop in self.loops.values())
        if done and self.course_i < self.n_courses - 1:
            self._next_course()
            return
        self.finished = done
        n = len(self.samples.get(self.shown, []))
        total = self.loops[self.shown].n_total if self.shown in self.loops else 0
        course = f"course {self.course_i + 1} of {self.n_courses}, " if self.n_courses > 1 else ""
        self.status = f"running: {course}t = {self.sim_time:.2f} s, sample {n} of {total}"

    def _course_results(self) -> dict[str, MethodRun]:
        # Wall time means nothing when the page paces the run: None.
        return {m: MethodRun(Record.from_samples(s), None) for m, s in self.samples.items()}

    def _next_course(self) -> None:
        """Keep the course just laid and start the next one of the ply."""
        assert self.prep is not None
        self._update_laid(force=True)  # this course's tow in full, before it joins the done ones
        results = self._course_results()
        self.done_courses.append((self.prep, results))
        if self._record:
            self.run_logs.finish_course(results)
        self.laid.finish_course(self._built[0].tow)
        if not self._build_course(self.course_i + 1):
            self.running = False
            self.finished = False

    def _finish(self) -> None:
        assert self.prep is not None
        self._update_laid(force=True)  # the last course's tow in full, before the summary shows
        last = self._course_results()
        courses = [*self.done_courses, (self.prep, last)]
        placements = [method_placements(p, r) for p, r in courses]
        (prep0, results0), more = courses[0], courses[1:]
        summary = summarize(prep0, results0, more, placements=placements)
        downloads = {
            "summary.json": json.dumps(summary, indent=1).encode(),
            "runs.zip": runs_zip([r for _, r in courses], placements),
        }
        if self._record and self.run_logs.recording:
            self.run_logs.finish_course(last)
            downloads[LOGS_ZIP] = self.run_logs.zipped()
        # The downloads before the summary: a reader that sees the summary finds them all.
        self.downloads = downloads
        self.summary = summary
        cut = self._cut_note()
        if self.n_courses > 1:  # sim_time counts the last course only
            self.status = (
                f"finished: {self.n_courses} courses{cut}, the last to t = {self.sim_time:.2f} s; "
                "results below"
            )
        else:
            self.status = f"finished: t = {self.sim_time:.2f} s{cut}; results below"

    def _play_plan_step(self) -> None:
        """Advance the plan preview by one sample (paced at real time)."""
        n = len(self.planned.trajectory) if self.planned is not None else 0
        if self.preview_k >= n - 1:
            self.playing_plan = False
            return
        time.sleep(CONTROL_DT)
        # Advanced, then posed: the sample the status names is the one the slider shows.
        self.preview_k += 1
        self._pose_preview()

    def _pose_preview(self) -> None:
        """Pose the shown plant kinematically at plan sample preview_k (while not running)."""
        planned = self.planned
        if self.running or planned is None or planned.report is None:
            return
        loop = self.loops.get(self.shown)
        if loop is None:
            return
        k = min(max(self.preview_k, 0), len(planned.trajectory) - 1)
        q = planned.report.q_arm[k]
        if not np.all(np.isfinite(q)):
            return
        plan = planned.plan
        try:
            loop.plant.reset(q, plan.p_dp[k], float(plan.theta_d[k]))
        except TwinError as e:
            self.status = f"preview: {e}"
            return
        self._previewed = True
        self.status = (
            f"plan preview: sample {k}, t = {plan.t[k]:.2f} s "
            "(the nominal plan, posed; Run starts afresh)"
        )

    # ------------------------------------------------------------------ snapshots
    def _update_laid(self, force: bool = False) -> None:
        self.laid.update(
            self.samples.get(self.shown, []),
            self.shown,
            self.running,
            self.done_courses,
            self._built[0].tow,
            force,
        )

    def placement_plot(self) -> PlacementPlot | None:
        """The shown method's deviations along the course being laid."""
        return self.laid.placement_plot(self._built[0].tow, self.course_i + 1)

    def scene_snapshot(self) -> SceneSnapshot | None:
        """The shown cell as it is now (None before a run is built)."""
        loop = self.loops.get(self.shown)
        if loop is None:
            return None
        self._update_laid()
        plant, sensor = loop.plant, loop.observer.sensor
        truth = plant.truth()
        T_obj = {"platform": truth.T_pb_pe, "head": truth.T_pb_se}
        reflectors = np.vstack(
            [sensor.model_points(o) @ T_obj[o][:3, :3].T + T_obj[o][:3, 3] for o in OBJECTS]
        )
        meas = loop.observer.last_measurement
        seen = None
        if meas is not None:
            seen = np.concatenate([getattr(meas, o).visible for o in OBJECTS])
        # The plan preview poses the shown cell alone: the last run's other heads go.
        ghosts = (
            {}
            if self._previewed
            else {m: lp.plant.T_pb_se() for m, lp in self.loops.items() if m != self.shown}
        )
        return SceneSnapshot(
            plant.part_poses(),
            truth.T_pb_se,
            truth.T_pb_sb,
            reflectors,
            seen,
            ghosts,
            self.laid.laid,
            self.laid.version,
            self.laid.tow,
        )

    def plot_data(self) -> PlotData | None:
        """Rolling buffers of the shown method (and every method's error norm in Compare)."""
        s = self.samples.get(self.shown, [])[-BUFFER:]
        if not s:
            return None
        t = np.array([x.t for x in s])
        e = pose_error_mm_deg(np.array([x.p_rs_d for x in s]), np.array([x.p_rs_true for x in s]))
        el = pose_error_mm_deg(
            np.array([x.p_dp_plan for x in s]), np.array([x.p_p_true for x in s])
        )
        norms = {}
        for m, ss in self.samples.items():
            ss = ss[-BUFFER:]
            if ss:
                em = pose_error_mm_deg(
                    np.array([x.p_rs_d for x in ss]), np.array([x.p_rs_true for x in ss])
                )
                norms[m] = np.linalg.norm(em[:, :3], axis=1)
        dropout = np.array([x.dropout for x in s], dtype=bool)
        return PlotData(t, e, el, dropout, norms, self.shown)
