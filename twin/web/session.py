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
from planner.trajectory import RelativeTrajectory
from twin.control.registry import METHOD_KEYS
from twin.model.cell import Cell
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import TwinError
from twin.model.frames import T_from_pose
from twin.model.pose_error import pose_error_mm_deg
from twin.model.timing import timing_profile
from twin.run.build import Prepared, build_loop, prepare
from twin.run.course import (
    Course,
    PlannedCourse,
    plan_course,
    scenario_mandrel,
    scenario_trajectory,
)
from twin.run.experiment import MethodRun
from twin.run.loop import ClosedLoop, Record, Sample
from twin.run.phases import COURSE
from twin.run.report import runs_zip, summarize
from twin.run.scenario import DEFAULT_TIMING, Scenario
from twin.sensing.sensor import OBJECTS
from twin.web.snapshot import LaidPath, PanelSnapshot, PlotData, SceneSnapshot

__all__ = ["COMPARE", "Settings", "Session", "SPEEDS", "PlanJob"]

SPEEDS = {"real time": 1.0, "x5": 5.0, "as fast as possible": math.inf}
"""Simulation speed choices: simulated seconds per wall second."""
BUFFER = 2000
"""Samples kept in the rolling plot buffers (60 s)."""
LAID_EVERY = 10
"""The laid course is re-made every this many samples while running."""
COMPARE = "compare"
"""The method setting that runs every method side by side."""


class _SupersededError(Exception):
    """Raised inside a planning job's progress callback when the job was cancelled."""


class PlanJob:
    """Loading and planning one course in a thread of its own, so the simulation never waits.

    The job owns the pybullet client of its feasibility preview; the simulation thread keeps
    its own plants. ``cancel()`` stops it at its next progress call (every 200 samples).
    """

    def __init__(
        self,
        cell: Cell,
        scenario: Scenario,
        traj: RelativeTrajectory | None,
        mandrel: Mandrel | None,
    ) -> None:
        self._cell = cell
        self._sc = scenario
        self._traj = traj
        self._mandrel = mandrel
        self._cancel = threading.Event()
        self.stage = "loading the course"
        """What the job is doing now."""
        self.fraction = 0.0
        """How far into that stage [0, 1]."""
        self.result: PlannedCourse | None = None
        """The planned course, once done."""
        self.error: str | None = None
        """Why it failed (a domain error's message), once done."""
        self.done = threading.Event()
        self.note = ""
        """Said after the progress in the status line (why a command waits)."""
        self._thread = threading.Thread(target=self._run, name="planning", daemon=True)
        self._thread.start()

    def cancel(self) -> None:
        """Stop at the next progress call; the result is dropped."""
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        """cancel() was called."""
        return self._cancel.is_set()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the thread to end."""
        self._thread.join(timeout)

    def _progress(self, stage: str, fraction: float) -> None:
        if self._cancel.is_set():
            raise _SupersededError
        self.stage, self.fraction = stage, fraction

    def _run(self) -> None:
        try:
            mandrel = self._mandrel
            warnings: tuple[str, ...] = ()
            if mandrel is None:
                mandrel, warnings = scenario_mandrel(self._sc, self._cell)
            traj = self._traj if self._traj is not None else scenario_trajectory(self._sc)
            course = Course(traj, mandrel, warnings)
            self._progress("arm path", 0.0)
            self.result = plan_course(self._cell, course, preview=True, progress=self._progress)
        except _SupersededError:
            pass
        except TwinError as e:
            self.error = str(e)
        except Exception as e:  # a bug: say so on the page rather than leave it planning
            self.error = f"internal error while planning ({type(e).__name__}: {e})"
        finally:
            self.done.set()


def page_scenario() -> Scenario:
    """The page's first scenario: paper-sim's course, errors and gains on a real cell's timing
    (the default profile; the preset itself is delay-free, as the paper's simulation was)."""
    return Scenario.from_preset("paper-sim", preset=None, timing=timing_profile(DEFAULT_TIMING))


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


class Session:
    """One simulation for all pages. ``start()`` launches the thread; ``post(cmd, arg)`` commands it."""

    def __init__(
        self,
        cell: Cell,
        on_scene: Callable[[SceneSnapshot], None],
        on_panel: Callable[[PanelSnapshot], None],
        settings: Settings | None = None,
    ) -> None:
        self.cell = cell
        self.settings = settings or Settings()
        self.lock = threading.Lock()
        self._cmds: queue.Queue[tuple[str, Any]] = queue.Queue()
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
        self.loops: dict[str, ClosedLoop] = {}
        self.samples: dict[str, list[Sample]] = {}
        self.running = False
        self.finished = False
        self.summary: dict[str, Any] | None = None
        self.downloads: dict[str, bytes] = {}
        self.scene_ticks = 0
        self.preview_k = 0
        self._previewed = False  # a plan preview posed the plant: the next run starts afresh
        self.playing_plan = False  # the plan preview is playing, one sample per control interval
        self._laid: LaidPath | None = None
        self._laid_n = -1
        self._laid_version = 0
        self.errors: list[str] = []
        self._built = (self.settings.scenario, self.settings.method)
        self.latest = self._panel_snapshot()
        """The last panel snapshot (replaced, never changed: safe to read from any thread)."""

    # ------------------------------------------------------------------ GUI side
    def post(self, cmd: str, arg: Any = None) -> None:
        """Queue a command for the simulation thread ('run', 'pause', 'step', 'reset', ...)."""
        self._cmds.put((cmd, arg))

    def start(self) -> None:
        """Start the simulation thread."""
        self.thread.start()

    def stop(self) -> None:
        """Stop the thread (joins it) and release the plants."""
        self._stop.set()
        self.post("noop")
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
                    speed = SPEEDS.get(self.settings.speed, 1.0)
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

    def _publish_scene(self) -> None:
        snap = self.scene_snapshot()
        if snap is None:
            return
        try:
            self._on_scene(snap)
            self.scene_ticks += 1
        except Exception as e:  # a scene glitch must not stop the simulation
            self.errors.append(f"scene: {e}")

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
        )

    def _publish_panel(self) -> None:
        self.latest = snap = self._panel_snapshot()
        try:
            self._on_panel(snap)
        except Exception as e:  # a panel glitch must not stop the simulation
            self.errors.append(f"panel: {e}")

    def _handle_commands(self, block: bool) -> None:
        try:
            cmd, arg = self._cmds.get(timeout=0.1) if block else self._cmds.get_nowait()
        except queue.Empty:
            return
        while True:
            self._apply(cmd, arg)
            try:
                cmd, arg = self._cmds.get_nowait()
            except queue.Empty:
                return

    def _apply(self, cmd: str, arg: Any) -> None:
        if cmd in ("run", "step", "reset", "pause", "settings", "trajectory", "mandrel", "builtin"):
            self.playing_plan = False
        if self.planning is not None and cmd in ("run", "step", "preview", "play_plan"):
            # The page shows the course being planned: running the old one would mislead.
            self.planning.note = " (Run waits for the new course: click it again when ready)"
            self.status = self._planning_status()
            return
        if cmd == "run":
            if self.finished or not self.loops or self._previewed:
                self._reset()
            self.running = bool(self.loops)
        elif cmd == "pause":
            if self.running:
                self.running = False
                self.status = f"paused at t = {self.sim_time:.2f} s"
        elif cmd == "step":
            self.running = False
            if self.finished or not self.loops or self._previewed:
                self._reset()
            if self.loops:
                self._step_all()
                if self.finished:
                    self._finish()
                self.status = f"stepped to t = {self.sim_time:.2f} s"
        elif cmd in ("reset", "settings"):
            # A new scenario, method or gains: stop, rebuild the loops (the course stays).
            # Reset also cancels a course being planned: the loaded course stays.
            had_run = bool(self.samples) and any(self.samples.values())
            self.running = False
            if cmd == "reset":
                self._cancel_planning()
            if self.planning is None:
                self._reset()
                if had_run and self.loops:
                    why = arg or "reset"
                    self.status += f" ({why}: the last run's plots and results were cleared)"
        elif cmd == "trajectory":
            self.running = False
            self._load(arg, self.planned.mandrel if self.planned else None)
        elif cmd == "mandrel":
            self.running = False
            self._load(self.planned.trajectory if self.planned else None, arg)
        elif cmd == "builtin":
            self.running = False
            self._load(None, None)
        elif cmd == "preview":
            self.playing_plan = False
            self.preview_k = int(arg)
            self._pose_preview()
        elif cmd == "play_plan":
            # From where the scrubber is (from the start if it is at the end).
            self.running = False
            self.playing_plan = True
            n = len(self.planned.trajectory) if self.planned else 0
            k = int(arg) if arg is not None else self.preview_k
            self.preview_k = 0 if k >= n - 1 else max(0, k)
        elif cmd == "stop_plan":
            self.playing_plan = False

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
            self._reset()
        else:
            keep = f"; still loaded: {self.planned.description}" if self.planned else ""
            self.status = f"cannot plan this course: {job.error}{keep}"

    def _close_loops(self) -> None:
        for loop in self.loops.values():
            loop.close()
        self.loops = {}

    def _reset(self) -> None:
        self._close_loops()
        self.samples = {}
        self.finished = False
        self._previewed = False
        self.summary = None
        self.downloads = {}
        self._set_laid(None)
        if self.planned is None:
            return
        with self.lock:
            st = self.settings
            methods = METHOD_KEYS if st.method == COMPARE else (st.method,)
            sc = replace(st.scenario, methods=methods)
            self._built = (st.scenario, st.method)
        try:
            self.prep = prepare(sc, self.planned, self.cell)
            for m in sc.methods:
                self.loops[m] = build_loop(self.prep, m)
                self.samples[m] = []
        except TwinError as e:
            self._close_loops()
            self.prep = None
            self.status = f"cannot run this course: {e}"
            return
        self.status = f"ready: {self.planned.description}"

    def _step_all(self) -> None:
        for m, loop in self.loops.items():
            if not loop.done:
                self.samples[m].append(loop.step())
        self.finished = bool(self.loops) and all(loop.done for loop in self.loops.values())
        n = len(self.samples.get(self.shown, []))
        total = self.loops[self.shown].n_total if self.shown in self.loops else 0
        self.status = f"running: t = {self.sim_time:.2f} s, sample {n} of {total}"

    def _finish(self) -> None:
        assert self.prep is not None
        # Wall time means nothing when the page paces the run: None.
        results = {m: MethodRun(Record.from_samples(s), None) for m, s in self.samples.items()}
        self.summary = summarize(self.prep, results)
        self.downloads = {
            "summary.json": json.dumps(self.summary, indent=1).encode(),
            "runs.zip": runs_zip([results]),
        }
        self.status = f"finished: t = {self.sim_time:.2f} s; results below"

    def _play_plan_step(self) -> None:
        """Advance the plan preview by one sample (paced at real time)."""
        n = len(self.planned.trajectory) if self.planned is not None else 0
        if self.preview_k >= n - 1:
            self.playing_plan = False
            return
        self._pose_preview()
        self.preview_k += 1
        time.sleep(CONTROL_DT)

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
    def _set_laid(self, laid: LaidPath | None) -> None:
        self._laid = laid
        self._laid_version += 1
        self._laid_n = -1 if laid is None else self._laid_n

    def _update_laid(self) -> None:
        samples = self.samples.get(self.shown, [])
        n = len(samples)
        if n == self._laid_n or (self.running and n % LAID_EVERY):
            return
        self._laid_n = n
        course = [x for x in samples if x.phase >= COURSE]
        if len(course) < 2:
            if self._laid is not None:
                self._set_laid(None)
            return
        pts = np.array([T_from_pose(x.p_rs_true)[:3, 3] for x in course])
        e = pose_error_mm_deg(
            np.array([x.p_rs_d for x in course]), np.array([x.p_rs_true for x in course])
        )
        self._set_laid(LaidPath(pts, np.linalg.norm(e[:, :3], axis=1)))
        self._laid_n = n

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
        ghosts = {m: lp.plant.T_pb_se() for m, lp in self.loops.items() if m != self.shown}
        return SceneSnapshot(
            plant.part_poses(),
            truth.T_pb_se,
            truth.T_pb_sb,
            reflectors,
            seen,
            ghosts,
            self._laid,
            self._laid_version,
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
        return PlotData(t, e, el, np.array([x.dropout for x in s], dtype=bool), norms)
