"""The web twin's simulation thread: the only code that touches pybullet while the page is up.

GUI callbacks never call the plant, the filters or the controllers. They put commands on a
lock-guarded queue (``Session.post``); the thread takes them between samples, steps the closed
loop(s), and publishes what the page shows: scene poses (through ``CellScene.update``, inside
``server.atomic()``), rolling plot buffers, a status line and, when a run ends, the results.

One session serves every connected page: they all see the same simulation.
"""

from __future__ import annotations

import io
import json
import math
import queue
import tempfile
import threading
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from planner.feasibility import FeasibilityReport, check_feasibility
from planner.mandrels import Mandrel
from planner.otp import OtpParams, plan_otp
from planner.trajectory import RelativeTrajectory
from twin.control.gains import Gains
from twin.model.cell import Cell
from twin.run.cli import Loaded, Scenario, load_scenario
from twin.run.experiment import Prepared, _write_csv, prepare, sensing_config, summarize
from twin.run.loop import METHODS, ClosedLoop, LoopConfig, Record, Sample
from twin.run.metrics import pose_errors

__all__ = ["Settings", "Session", "SPEEDS"]

SPEEDS = {"real time": 1.0, "x5": 5.0, "as fast as possible": math.inf}
"""Simulation speed choices: simulated seconds per wall second."""
BUFFER = 2000
"""Samples kept in the rolling plot buffers (60 s)."""


@dataclass
class Settings:
    """What the panel sets (written under the session's lock, read by the thread)."""

    scenario: Scenario = field(
        default_factory=lambda: Scenario(calib_error_mm_deg=(20.0, 20.0, 0.0, 0.0, 0.0, 0.0))
    )
    gains: Gains = field(default_factory=Gains)
    method: str = "pblf"
    """One of METHODS, or 'compare' (all four side by side)."""
    compare_shown: str = "pblf"
    """In Compare: the method whose robots and plots the page shows (the others are ghost heads)."""
    speed: str = "real time"


class Session:
    """One simulation for all pages. ``start()`` launches the thread; ``post(cmd, arg)`` commands it."""

    def __init__(
        self, cell: Cell, on_scene: Callable[[Session], None], on_plots: Callable[[Session], None]
    ) -> None:
        self.cell = cell
        self.settings = Settings()
        self.lock = threading.Lock()
        self._cmds: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._on_scene = on_scene
        self._on_plots = on_plots
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="simulation", daemon=True)
        # Published state (read by the GUI side; replaced, never mutated in place).
        self.status = "loading"
        self.loaded: Loaded | None = None
        self.report: FeasibilityReport | None = None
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
        self.playing_plan = False  # the plan preview is playing, one sample per 30 ms
        self.errors: list[str] = []

    # ------------------------------------------------------------------ GUI side
    def post(self, cmd: str, arg: Any = None) -> None:
        """Queue a command for the simulation thread ('run', 'pause', 'step', 'reset', ...)."""
        self._cmds.put((cmd, arg))

    def start(self) -> None:
        """Start the simulation thread."""
        self.thread.start()

    def stop(self) -> None:
        """Stop the thread (joins it)."""
        self._stop.set()
        self.post("noop")
        self.thread.join(timeout=10)

    @property
    def shown(self) -> str:
        """The method whose robots the scene shows."""
        m = self.settings.method
        return self.settings.compare_shown if m == "compare" else m

    @property
    def sim_time(self) -> float:
        """Simulated time of the shown run [s]."""
        s = self.samples.get(self.shown)
        return s[-1].t if s else 0.0

    # ------------------------------------------------------------------ thread
    def _run(self) -> None:
        try:
            self._load(None, None)
        except Exception as e:  # pragma: no cover - the built-ins always load
            self.status = f"error: {e}"
        last_scene = last_plot = 0.0
        sim_clock = time.perf_counter()
        while not self._stop.is_set():
            self._handle_commands(block=not (self.running or self.playing_plan))
            if self.playing_plan:
                self._play_plan_step()
            if self._stop.is_set():
                break
            if self.running:
                speed = SPEEDS.get(self.settings.speed, 1.0)
                self._step_all()
                now = time.perf_counter()
                if math.isfinite(speed):
                    sim_clock += 0.03 / speed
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
            if now - last_plot >= 0.1 or not self.running:
                self._on_plots(self)
                last_plot = now
            if not self.running:
                sim_clock = time.perf_counter()

    def _publish_scene(self) -> None:
        try:
            self._on_scene(self)
            self.scene_ticks += 1
        except Exception as e:  # a scene glitch must not stop the simulation
            self.errors.append(f"scene: {e}")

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
        if cmd == "run":
            if self.finished or not self.loops or self._previewed:
                self._reset()
            self.running = True
        elif cmd == "pause":
            self.running = False
            self.status = f"paused at t = {self.sim_time:.2f} s"
        elif cmd == "step":
            self.running = False
            if self.finished or not self.loops or self._previewed:
                self._reset()
            self._step_all()
            if self.finished:
                self._finish()
            self.status = f"stepped to t = {self.sim_time:.2f} s"
        elif cmd == "reset":
            self.running = False
            self._reset()
        elif cmd == "settings":
            # A new scenario/method/gains: stop, rebuild the loops (the loaded course stays).
            self.running = False
            self._reset()
        elif cmd == "trajectory":
            self.running = False
            self._load(arg, self.loaded.mandrel if self.loaded else None)
        elif cmd == "mandrel":
            self.running = False
            self._load(self.loaded.trajectory if self.loaded else None, arg)
        elif cmd == "builtin":
            self.running = False
            self._load(None, None)
        elif cmd == "preview":
            self.playing_plan = False
            self.preview_k = int(arg)
            self._pose_preview()
        elif cmd == "play_plan":
            self.running = False
            self.playing_plan = True
            self.preview_k = 0

    # ------------------------------------------------------------------ scenario
    def _load(self, traj: RelativeTrajectory | None, mandrel: Mandrel | None) -> None:
        """(Re)load trajectory and mandrel: built-ins from the settings where None; then plan, preview, reset."""
        with self.lock:
            sc = self.settings.scenario
        self.status = "planning (OTP and feasibility)"
        base = load_scenario(sc, self.cell)
        t = traj if traj is not None else base.trajectory
        m = base.mandrel if mandrel is None else mandrel
        ld = Loaded(self.cell, t, m or None, plan_otp(t, OtpParams()), base.warnings)
        self.loaded = ld
        self.report = check_feasibility(
            self.cell, t, ld.plan, ld.mandrel.mesh if ld.mandrel else None
        )
        self._reset()

    def _reset(self) -> None:
        for loop in self.loops.values():
            loop.close()
        self.loops = {}
        self.samples = {}
        self.finished = False
        self._previewed = False
        self.summary = None
        self.downloads = {}
        if self.loaded is None:
            return
        with self.lock:
            st = self.settings
            sc = replace(
                st.scenario, methods=tuple(METHODS) if st.method == "compare" else (st.method,)
            )
            gains = st.gains
        try:
            # The feasibility preview already chose the arm's start: do not sweep the course again.
            q0 = self.report.q_arm[0] if self.report is not None else None
            self.prep = prepare(sc, self.loaded, q0)
        except Exception as e:
            self.status = f"cannot run this course: {e}"
            self.prep = None
            return
        for m in sc.methods:
            cfg = LoopConfig(method=m, gains=gains, settle_s=sc.settle_s, hold_s=sc.hold_s)
            mesh = self.loaded.mandrel.mesh if self.loaded.mandrel else None
            self.loops[m] = ClosedLoop(
                self.prep.true,
                self.prep.nominal,
                self.prep.run_plan,
                cfg,
                mandrel_mesh=mesh,
                sensing=sensing_config(sc),
            )
            self.samples[m] = []
        self.status = f"ready: {self.loaded.trajectory.name} on {self.loaded.mandrel.name if self.loaded.mandrel else 'no mandrel'}"

    def _step_all(self) -> None:
        for m, loop in self.loops.items():
            if not loop.done:
                s = loop.step()
                buf = self.samples[m]
                buf.append(s)
        self.finished = bool(self.loops) and all(loop.done for loop in self.loops.values())
        n = len(self.samples.get(self.shown, []))
        total = self.loops[self.shown].n_total if self.shown in self.loops else 0
        self.status = f"running: t = {self.sim_time:.2f} s, sample {n} of {total}"

    def _finish(self) -> None:
        assert self.prep is not None
        results = {m: (Record.from_samples(s), 0.0) for m, s in self.samples.items()}
        summary = summarize(self.prep, results)
        methods = summary["methods"]
        assert isinstance(methods, dict)
        for d in methods.values():  # wall time means nothing when the page paces the run
            d["wall_s"], d["realtime_factor"] = None, None
        self.summary = summary
        buf = io.BytesIO()
        with (
            zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z,
            tempfile.TemporaryDirectory() as tmp,
        ):
            for m, (rec, _) in results.items():
                p = Path(tmp) / f"{m}.csv"
                _write_csv(p, rec)
                z.write(p, p.name)
        self.downloads = {
            "summary.json": json.dumps(summary, indent=1).encode(),
            "runs.zip": buf.getvalue(),
        }
        self.status = f"finished: t = {self.sim_time:.2f} s; results below"

    def _play_plan_step(self) -> None:
        """Advance the plan preview by one sample (paced at real time by a 30 ms sleep)."""
        n = len(self.loaded.trajectory) if self.loaded is not None else 0
        if self.preview_k >= n - 1:
            self.playing_plan = False
            return
        self._pose_preview()
        self.preview_k += 1
        time.sleep(0.03)

    def _pose_preview(self) -> None:
        """Pose the shown plant kinematically at plan sample preview_k (while not running)."""
        if (
            self.running
            or self.report is None
            or self.shown not in self.loops
            or self.loaded is None
        ):
            return
        k = min(max(self.preview_k, 0), len(self.loaded.trajectory) - 1)
        q = self.report.q_arm[k]
        if not np.all(np.isfinite(q)):
            return
        plan = self.loaded.plan
        try:
            self.loops[self.shown].plant.reset(q, plan.p_dp[k], float(plan.theta_d[k]))
        except Exception as e:
            self.status = f"preview: {e}"
            return
        self._previewed = True
        self.status = f"plan preview: sample {k}, t = {plan.t[k]:.2f} s (nominal plan, posed kinematically; Run starts afresh)"

    # ------------------------------------------------------------------ plot data
    def plot_arrays(self) -> dict[str, np.ndarray]:
        """Rolling buffers of the shown method (and every method's error norm in Compare)."""
        out: dict[str, np.ndarray] = {}
        s = self.samples.get(self.shown, [])[-BUFFER:]
        if s:
            t = np.array([x.t for x in s])
            e = pose_errors(np.array([x.p_rs_d for x in s]), np.array([x.p_rs_true for x in s]))
            el = pose_errors(np.array([x.p_dp_plan for x in s]), np.array([x.p_p_true for x in s]))
            drop = np.array([x.dropout for x in s])  # (N, 2): platform, head
            out = {"t": t, "e": e, "leader": el, "dropout": drop}
        for m, ss in self.samples.items():
            ss = ss[-BUFFER:]
            if ss:
                e = pose_errors(
                    np.array([x.p_rs_d for x in ss]), np.array([x.p_rs_true for x in ss])
                )
                out[f"norm_{m}"] = np.linalg.norm(e[:, :3], axis=1)
        return out
