"""The Cell log folder: a cell's log uploaded (MCAP or the wide CSV), replayed against the page's
scenario, and shown beside the twin (design.md §17).

The log is read and checked in the upload's callback (no physics; a refused log changes nothing
and what was shown stays); the replay (the measured experiment table, and the twin's plant driven
by the log's commands on the scenario's cell, in a thread and a pybullet client of its own, as the
course planning's job) follows, and the folder then shows both tables, the head's residual along
the log, and a slider (with play and stop) over the log's time that places a translucent platform
and head where the cell's sensor measured them.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
import viser

from twin.logs import CellLog, CellLogError, log_from_bytes
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import TwinError
from twin.model.pose_error import AXES
from twin.replay.fidelity import Fidelity, fidelity
from twin.replay.log_course import log_course
from twin.replay.measured import MeasuredErrors, measured_errors, transforms
from twin.run.bug_log import log_bug
from twin.run.options import scenario_values
from twin.web.panel.context import MAX_SHOWN, REFUSAL_CHARS, PanelContext, client_of
from twin.web.panel.plots import plot_scales, time_plot
from twin.web.plain_text import one_line, plain
from twin.web.session import Session
from twin.web.upload_guard import Refusal, UploadGuard

__all__ = ["LogFolder", "MAX_LOG_UPLOAD_BYTES"]

MAX_LOG_UPLOAD_BYTES = 200 << 20
"""The largest log the page takes [bytes] (about an hour of a cell at 30 ms)."""
_NO_LOG = (
    "No log loaded. Load a cell's log (MCAP or the wide CSV: `app.py run --record` writes one); it "
    "is replayed against the scenario in use (load an identified.toml in Run to replay it against "
    "an identified cell)."
)


def _table(title: str, rows: dict[str, dict[str, float]], digits: int = 3) -> str:
    head = "| " + title + " | " + " | ".join(a.replace("_", " [", 1) + "]" for a in AXES) + " |"
    lines = [head, "| --- " * (len(AXES) + 1) + "|"]
    for name, vals in rows.items():
        cells = " | ".join(
            f"{vals[a]:.{digits}g}" if math.isfinite(vals.get(a, math.nan)) else "-" for a in AXES
        )
        lines.append(f"| {name} | {cells} |")
    return "\n".join(lines)


class LogFolder:
    """The Cell log folder's widgets (built inside it) and what they do."""

    def __init__(self, ctx: PanelContext, gui: Any) -> None:
        self.ctx = ctx
        self.upload = gui.add_upload_button("Load a cell log (MCAP or CSV)", mime_type="*/*")
        self.summary = gui.add_markdown(_NO_LOG)
        self.plot = time_plot(
            gui,
            "replay: the head's residual, log minus twin [mm]",
            [
                (f"{a} [mm]", c)
                for a, c in zip("xyz", ("#d62728", "#2ca02c", "#1f77b4"), strict=True)
            ],
        )
        self.slider = gui.add_slider(
            "Log time [s] (places the cell as measured)", min=0.0, max=1.0, step=CONTROL_DT,
            initial_value=0.0, disabled=True,
        )  # fmt: skip
        self.play = gui.add_button("Play the log (real time)", disabled=True)
        self.stop = gui.add_button("Stop playing", disabled=True)
        self.hide = gui.add_button("Hide the log", disabled=True)
        self.log: CellLog | None = None
        self.replayed: tuple[CellLog, MeasuredErrors, Fidelity, tuple[float, ...]] | None = None
        """What the folder shows of the last log replayed (a reloaded page shows it again)."""
        self.moved_to: LogFolder | None = None
        """The folder of the panel that took over from this one (a reloaded page)."""
        self._poses: dict[str, np.ndarray] = {}
        self._playing = threading.Event()
        self._job: threading.Thread | None = None

    # ------------------------------------------------------------------ callbacks
    def bind(self, s: Session, uploads: UploadGuard) -> None:
        """Connect the callbacks to a session."""
        ctx = self.ctx

        def too_big(r: Refusal) -> None:
            ctx.notify(
                r.client,
                "Cell log refused",
                f"{r.name}: {r.size_bytes / 2**20:.1f} MiB is over the "
                f"{r.max_bytes // 2**20} MiB limit; nothing of it was kept",
                error=True,
            )

        uploads.cap(self.upload, MAX_LOG_UPLOAD_BYTES, too_big)

        @self.upload.on_upload
        def _(event: Any) -> None:
            f = UploadGuard.take(self.upload)
            name = f.name
            client = client_of(event)
            try:
                log = log_from_bytes(f.content, name)
            except TwinError as e:
                kept = "; the log shown before stays" if self.log is not None else ""
                uploads.hide_upload_note(self.upload, client)
                ctx.notify(
                    client, "Cell log refused", f"{e}{kept}", error=True, max_len=REFUSAL_CHARS
                )
                return
            finally:
                del f
            if self._job is not None and self._job.is_alive():
                uploads.hide_upload_note(self.upload, client)
                ctx.notify(
                    client, "Cell log refused", "a log is being replayed: load this one after it",
                    error=True,
                )  # fmt: skip
                return
            with s.lock:
                values = scenario_values(s.settings.scenario)
            warned = "; ".join(log.warnings)
            ctx.notify(
                client,
                "Cell log loaded",
                f"{one_line(name, 80)}: {log.n_measurements} measurements, "
                f"{log.n_joint_samples} joint samples"
                + (f" ({one_line(warned, 200)})" if warned else "")
                + "; replaying it against the scenario in use...",
            )
            self._job = threading.Thread(
                target=self._replay, args=(log, values, client), name="log replay", daemon=True
            )
            self._job.start()

        @self.slider.on_update
        def _(_: Any) -> None:
            if not ctx.syncing:
                self._place(float(self.slider.value))

        @self.play.on_click
        def _(_: Any) -> None:
            if self.log is None or self._playing.is_set():
                return
            self._playing.set()
            threading.Thread(target=self._play_loop, name="log player", daemon=True).start()

        self.stop.on_click(lambda _: self.stop_playing())

        @self.hide.on_click
        def _(_: Any) -> None:
            self._playing.clear()
            ctx.scene.set_log_ghost(None, None)

    # ------------------------------------------------------------------ replay
    def _replay(
        self, log: CellLog, values: dict[str, Any], client: viser.ClientHandle | None
    ) -> None:
        """The replay's work (its own thread and pybullet client), then what it shows (in the
        folder of the page's reloaded panel if the page was reloaded meanwhile)."""

        def tell(title: str, body: str, error: bool = False, max_len: int = MAX_SHOWN) -> None:
            folder = self._latest()
            folder.ctx.notify(client if folder is self else None, title, body, error, max_len)

        try:
            lc = log_course(log, values)
            m = measured_errors(log, lc)
            fid = fidelity(log, lc)
        except (CellLogError, TwinError) as e:
            tell("Cell log not replayed", str(e), error=True, max_len=REFUSAL_CHARS)
            return
        except Exception as e:  # a bug of ours: said and logged, the page goes on
            log_bug("log replay", e)
            tell("Cell log not replayed", "internal error (in the server's log)", True)
            return
        self._latest()._show(log, m, fid, lc.scenario.calib_error_mm_deg)
        tell("Cell log replayed", "the tables, the residual and the slider are in Cell log")

    def _latest(self) -> LogFolder:
        """This folder, or the one of the panel that took over from it (a reloaded page)."""
        folder = self
        while folder.moved_to is not None:
            folder = folder.moved_to
        return folder

    def _show(
        self, log: CellLog, m: MeasuredErrors, fid: Fidelity, calib: tuple[float, ...]
    ) -> None:
        self.replayed = (log, m, fid, calib)
        T_pb_ps = self.ctx.cell.sensor.T_pb_ps
        self._poses = {}
        for o in ("platform", "head"):
            p = log.pose_ps[o].copy()
            lost = ~log.measured(o)
            p[lost] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
            T = T_pb_ps @ transforms(p)
            T[lost] = np.nan
            self._poses[o] = T
        self.log = log
        h = log.header
        doc = fid.document()
        res = {
            "head (RMSE)": {a: doc["head"][a.rsplit("_", 1)[0]][f"rmse_{a.rsplit('_', 1)[1]}"] for a in AXES},
            "head (max)": {a: doc["head"][a.rsplit("_", 1)[0]][f"max_{a.rsplit('_', 1)[1]}"] for a in AXES},
            "platform (RMSE)": {a: doc["platform"][a.rsplit("_", 1)[0]][f"rmse_{a.rsplit('_', 1)[1]}"] for a in AXES},
        }  # fmt: skip
        parts = (
            f"the head's residual passes {fid.part_mm:g} mm at t = {fid.parts_at_s:.2f} s"
            if fid.parts_at_s is not None
            else f"the head's residual stays within {fid.part_mm:g} mm"
        )
        c = calib
        self.summary.content = "\n\n".join(
            [
                f"**Log**: {plain(h.course, 60)} on {plain(h.mandrel, 60)}, method "
                f"{plain(h.method or '?', 30)}, {log.n_measurements} measurements ({m.skipped} "
                f"without both objects), from {plain(h.source, 60)}.",
                "**Measured** (not true: the desired relative pose against the one the log's "
                "sensor measured), over the course:",
                _table(
                    "measured", {"MAE": m.stats.mae, "RMSE": m.stats.rmse, "max": m.stats.max_abs}
                ),
                f"**The twin driven by the log's commands**, on the scenario's cell (base error "
                f"({c[0]:g}, {c[1]:g}, {c[2]:g}) mm, ({c[3]:g}, {c[4]:g}, {c[5]:g}) deg): its "
                f"sensor against the log's; {parts}.",
                _table("residual", res),
            ]
        )[: 20 * MAX_SHOWN]
        head = fid.residual["head"]
        ok = np.all(np.isfinite(head[:, :3]), axis=1)
        data = (fid.t[ok], head[ok, 0], head[ok, 1], head[ok, 2])
        if len(data[0]):
            self.plot.data = data
            self.plot.scales = plot_scales(None, empty=False)
        with self.ctx.synced():
            self.slider.min = float(log.t_s[0])
            self.slider.max = float(max(log.t_s[-1], log.t_s[0] + CONTROL_DT))
            self.slider.value = float(log.t_s[0])
        for b in (self.slider, self.play, self.stop, self.hide):
            b.disabled = False
        self._place(float(log.t_s[0]))

    def stop_playing(self) -> None:
        """Stop the log's playback (its thread ends at its next step)."""
        self._playing.clear()

    def adopt(self, old: LogFolder) -> None:
        """Show what ``old`` (a reloaded page's folder) showed of its last replay; a replay still
        running there shows here when it ends."""
        old.moved_to = self  # first: a replay that ends from now on shows here
        self._job = old._job
        if old.replayed is not None:
            self._show(*old.replayed)

    # ------------------------------------------------------------------ the cell as measured
    def _place(self, t: float) -> None:
        """The translucent platform and head where the log's sensor saw them nearest t."""
        log = self.log
        if log is None or not self._poses:
            return
        i = int(np.clip(np.searchsorted(log.exposure_s, t), 0, log.n_measurements - 1))
        poses = [self._poses[o][i] for o in ("platform", "head")]
        self.ctx.scene.set_log_ghost(*(None if np.isnan(T[0, 0]) else T for T in poses))

    def _play_loop(self) -> None:
        log = self.log
        if log is None:
            return
        t = float(self.slider.value)
        if t >= float(log.t_s[-1]) - CONTROL_DT:
            t = float(log.t_s[0])
        start, t0 = time.monotonic(), t
        while self._playing.is_set() and t <= float(log.t_s[-1]):
            self._place(t)
            with self.ctx.synced():
                self.slider.value = t
            time.sleep(CONTROL_DT)
            t = t0 + (time.monotonic() - start)
        self._playing.clear()
