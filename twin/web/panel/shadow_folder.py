"""The Shadow folder: a live cell's stream followed by the twin beside it (``app.py serve
--shadow``), as the shadow session's snapshots tell it.

The shadow session (``twin.shadow.runner.ShadowSession``) owns its plant in a thread of its own
and hands the panel an immutable ``ShadowSnapshot`` up to 20 times a second; this folder only
copies what those say into widgets, and talks back only by the session's ``post`` (new alarm
limits, a recording started or stopped). The alarms standing are shown at every snapshot that
changes them (the cell's silence shows within a snapshot of being judged); the status and the
stream's health at most every ``TEXT_EVERY_S``, the plots at most every ``PLOT_EVERY_S``, the
translucent cell as measured and the twin's prediction in the scene at the snapshots' own rate.
An update that fails is a bug of ours: logged once, never raised into the shadow thread.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import Field, fields
from typing import TYPE_CHECKING, Any

import numpy as np
import viser
from numpy.typing import NDArray

from twin.model.errors import RangeError, TwinError, shown
from twin.run.bug_log import log_bug
from twin.shadow.alarms import AlarmLimits, limit_range
from twin.web.panel.apply_folder import UNAPPLIED, reshow
from twin.web.panel.context import PanelContext, client_of
from twin.web.panel.plots import fitted_scales, plot_scales, time_plot
from twin.web.panel.words import unbroken
from twin.web.plain_text import plain

if TYPE_CHECKING:
    from twin.shadow.runner import ShadowSession
    from twin.shadow.tracker import ShadowSnapshot

__all__ = [
    "ShadowFolder",
    "SHADOW_OFF",
    "RECORDING_NAME",
    "NO_ALARM",
    "TEXT_EVERY_S",
    "PLOT_EVERY_S",
    "SHOWN_EVENTS",
]

Vec = NDArray[np.float64]

SHADOW_OFF = (
    "Shadow mode is off. To follow a cell's live stream beside the twin: `app.py serve --shadow "
    "[udp://HOST:PORT]`; to try it without a cell: `app.py fake-cell LOG --to ADDRESS`."
)
"""The folder's one line when the page follows no cell."""
RECORDING_NAME = "shadow.mcap"
"""The finished recording's download name."""
NO_ALARM = "no alarm standing"
TEXT_EVERY_S = 0.2
"""The status and the stream's health are shown again at most this often [s]."""
PLOT_EVERY_S = 0.25
"""The plots are sent again at most this often [s] (4 Hz: the page stays light)."""
SHOWN_EVENTS = 10
"""Alarm events listed, newest first."""
_XYZ = ("#d62728", "#2ca02c", "#1f77b4")
_MARGIN = "the method's margin"
"""What an unset optional limit (0 in its field) stands for."""
_RECORD = "Record the shadow session (MCAP)"
_STOP = "Stop recording"


def _range_body(name: str) -> str:
    """A limit's accepted values without 'in' and its unit: '[0.01, 1000]'."""
    r = limit_range(name)
    body = r.text().split("in ", 1)[1]
    return body[: body.rindex("]") + 1]


def _optional(f: Field[Any]) -> bool:
    """The limit may be unset (None: the method's own value)."""
    return f.default is None


def _label(f: Field[Any]) -> str:
    """A limit's field label, from its metadata and range: 'Alarm when ... [mm], [0.01, 1000]'."""
    unit = limit_range(f.name).unit
    if _optional(f):
        return f"{f.metadata['text']} [{unit}] (0: {_MARGIN}), 0 or {unbroken(_range_body(f.name))}"
    return f"{f.metadata['text']} [{unit}], {unbroken(_range_body(f.name))}"


def _step(name: str) -> float:
    """A limit's field step: the decade of its smallest accepted value."""
    return float(10.0 ** math.floor(math.log10(limit_range(name).lo)))


def _axes_text(values: Vec, units: tuple[str, str]) -> str:
    """Six pose components as 'x 0.12, y -0.03, z 0.50 mm; gamma 0.010, ... deg' ('-': NaN)."""

    def part(names: tuple[str, ...], vs: Vec, digits: int) -> str:
        return ", ".join(
            f"{n} {v:.{digits}f}" if math.isfinite(v) else f"{n} -"
            for n, v in zip(names, vs, strict=True)
        )

    return (
        f"{part(('x', 'y', 'z'), values[:3], 2)} {units[0]}; "
        f"{part(('gamma', 'beta', 'alpha'), values[3:], 3)} {units[1]}"
    )


def _latest_finite(rows: Vec) -> Vec | None:
    """The last row of (K, 6) with a finite position (None: none)."""
    if not len(rows):
        return None
    ok = np.flatnonzero(np.all(np.isfinite(rows[:, :3]), axis=1))
    return rows[ok[-1]] if len(ok) else None


class ShadowFolder:
    """The Shadow folder's widgets (built inside it) and their updates from shadow snapshots."""

    def __init__(self, ctx: PanelContext, gui: Any, shadow: ShadowSession) -> None:
        """shadow: the running session (its config, feed and ``post``; never its twin)."""
        self.ctx = ctx
        self.shadow = shadow
        cfg = shadow.config
        self.intro = gui.add_markdown(
            f"Following the cell's stream on {plain(str(shadow.feed.address), 80)}, compared "
            f"with {plain(cfg.source, 120)}: its plant is driven by the cell's commands, its "
            "sensor compared with the cell's. Residual: the cell as measured minus the twin; "
            "relative error: desired minus measured."
        )
        self.status = gui.add_markdown("**Shadow**: waiting for the shadow twin")
        self.alarms = gui.add_markdown(NO_ALARM)
        self.events = gui.add_markdown("")
        self.health = gui.add_markdown("")
        self.show_scene = gui.add_checkbox(
            "Show the cell as measured and the twin in the scene",
            True,
            hint="purple: the cell's platform and head as its sensor measured them last; teal: "
            "the twin's, driven by the cell's commands",
        )
        self.plot_res_pos = time_plot(
            gui,
            "shadow: the head's residual, cell minus twin [mm]",
            [(f"{a} [mm]", c) for a, c in zip("xyz", _XYZ, strict=True)],
        )
        self.plot_res_ang = time_plot(
            gui,
            "shadow: the head's residual, cell minus twin [deg]",
            [(f"{a} [deg]", c) for a, c in zip(("gamma", "beta", "alpha"), _XYZ, strict=True)],
        )
        self.plot_rel_pos = time_plot(
            gui,
            "shadow: relative error as measured, desired minus measured [mm]",
            [(f"{a} [mm]", c) for a, c in zip("xyz", _XYZ, strict=True)],
        )
        self.plot_rel_ang = time_plot(
            gui,
            "shadow: relative error as measured, desired minus measured [deg]",
            [(f"{a} [deg]", c) for a, c in zip(("gamma", "beta", "alpha"), _XYZ, strict=True)],
        )
        self.limits = cfg.limits
        """The limits in use (the config's, then the last applied)."""
        self.fields: dict[str, Any] = {}
        for f in fields(AlarmLimits):
            r = limit_range(f.name)
            default = f"default: {_MARGIN}" if _optional(f) else f"default {f.default:g} {r.unit}"
            h = gui.add_number(
                _label(f),
                self._shown(f.name),
                step=_step(f.name),
                hint=f"{f.metadata['text']} this many {r.unit}; {r.text()} ({default})",
            )
            h.precision = 6
            self.fields[f.name] = h
        self.apply = gui.add_button("Apply alarm limits")
        self.record = gui.add_button(
            _RECORD,
            hint="keep what the stream brings, with the residuals and the alarms, as a cell log "
            "(it opens in Foxglove and Rerun, and replays like any other)",
        )
        self.download = gui.add_button(f"Download the recording ({RECORDING_NAME})", disabled=True)
        self._text_at = self._plot_at = -math.inf
        self._sent: dict[str, str] = {}
        self._plot_key: object = None
        self._plot_fit: dict[int, object] = {}
        self._poses: tuple[object, object] = (None, None)
        self._was_recording = False
        self._failed = False
        self._lock = threading.Lock()
        self._bind()

    def _shown(self, name: str) -> float:
        """A limit in use as its field shows it (an unset one as 0)."""
        v = getattr(self.limits, name)
        return 0.0 if v is None else float(v)

    # ------------------------------------------------------------------ callbacks
    def _bind(self) -> None:
        ctx = self.ctx

        @self.apply.on_click
        def _(event: Any) -> None:
            with ctx.apply_lock:
                try:
                    self._apply(client_of(event))
                finally:
                    reshow(ctx, list(self.fields.values()))
                    self.mark()

        for h in self.fields.values():
            h.on_update(lambda _: None if ctx.syncing else self.mark())
        ctx.on_marks.append(self.mark)

        @self.record.on_click
        def _(event: Any) -> None:
            on = not self.shadow.recording
            self.shadow.post("record" if on else "stop recording")
            ctx.notify(
                client_of(event),
                "Recording " + ("started" if on else "stopped"),
                f"the shadow session is being recorded; stop it to download {RECORDING_NAME}"
                if on
                else f"download {RECORDING_NAME} with the button below",
            )

        @self.download.on_click
        def _(event: Any) -> None:
            data = self.shadow.recorded
            if data and event.client is not None:
                event.client.send_file_download(RECORDING_NAME, data, save_immediately=True)

        @self.show_scene.on_update
        def _(_: Any) -> None:
            self._poses = (None, None)
            if not self.show_scene.value:
                for key in ("shadow_cell", "shadow_twin"):
                    ctx.scene.set_pair_ghost(key, None, None)

    def typed(self) -> dict[str, float]:
        """What the limit fields hold."""
        return {name: float(h.value) for name, h in self.fields.items()}

    def mark(self) -> None:
        """The Apply button says when its fields hold limits typed but not applied."""
        typed = self.typed()
        same = all(
            math.isclose(v, self._shown(k), rel_tol=1e-9, abs_tol=1e-9) for k, v in typed.items()
        )
        want = "Apply alarm limits" if same else f"Apply alarm limits: {UNAPPLIED}"
        if self.apply.label != want:
            self.apply.label = want

    def limits_from(self, typed: dict[str, float]) -> tuple[AlarmLimits | None, str]:
        """The limits the typed values describe, or None and every refused field named with its
        range (in the page's words: the field's text)."""
        said: list[str] = []
        values: dict[str, float | None] = {}
        for f in fields(AlarmLimits):
            v = typed[f.name]
            r = limit_range(f.name)
            if _optional(f) and v == 0:
                values[f.name] = None
                continue
            try:
                values[f.name] = r.check(f.name, v)
            except RangeError as e:
                either = f"0 ({_MARGIN}) or " if _optional(f) else ""
                said.append(f"{f.metadata['text']} must be {either}{e.range_text}, got {shown(v)}")
        if said:
            return None, "; ".join(said)
        try:
            return AlarmLimits(**values), ""  # type: ignore[arg-type]
        except TwinError as e:
            return None, str(e)

    def _apply(self, client: viser.ClientHandle | None) -> None:
        new, why = self.limits_from(self.typed())
        if new is None:
            with self.ctx.synced():
                for name, h in self.fields.items():
                    h.value = self._shown(name)
            self.ctx.refuse(client, "Alarm limits", why, "the fields show the limits")
            return
        self.limits = new
        self.shadow.post("limits", new)
        latency = "the method's margin" if new.latency_ms is None else f"{new.latency_ms:g} ms"
        self.ctx.applied(
            client,
            "Alarm limits applied",
            f"residual {new.residual_mm:g} mm, hidden {new.hidden_s:g} s, silent "
            f"{new.silent_s:g} s, latency {latency}",
        )

    # ------------------------------------------------------------------ snapshots (shadow thread)
    def show(self, snap: ShadowSnapshot) -> None:
        """Copy a shadow snapshot into the folder and the scene; never raises (a failure is a bug
        of ours: logged once, the shadow twin goes on)."""
        if not self._lock.acquire(blocking=False):
            return  # an update still under way: this one is skipped, the next comes soon
        try:
            self._show(snap)
        except Exception as e:
            if not self._failed:
                self._failed = True
                log_bug("the Shadow folder's update", e)
        finally:
            self._lock.release()

    def _set(self, handle: Any, key: str, content: str) -> None:
        """A markdown's content, sent only when it changed."""
        if self._sent.get(key) != content:
            self._sent[key] = content
            handle.content = content

    def _show(self, snap: ShadowSnapshot) -> None:
        now = time.monotonic()
        self._set(self.alarms, "alarms", self.alarm_markdown(snap))
        self._set(self.events, "events", self.events_markdown(snap))
        if now - self._text_at >= TEXT_EVERY_S:
            self._text_at = now
            self._set(self.status, "status", self.status_markdown(snap))
            self._set(self.health, "health", self.health_markdown(snap))
            self._show_recording()
        if now - self._plot_at >= PLOT_EVERY_S:
            self._plot_at = now
            self._show_plots(snap)
        if self.show_scene.value:
            self._show_scene(snap)

    def alarm_markdown(self, snap: ShadowSnapshot) -> str:
        """The alarms standing now, each in bold, or that none stands."""
        if not snap.standing:
            return NO_ALARM
        return "  \n".join(f"**ALARM: {plain(a, 160)}**" for a in snap.standing)

    def events_markdown(self, snap: ShadowSnapshot) -> str:
        """The last alarm events, newest first."""
        if not snap.events:
            return "Alarm events: none yet."
        recent = list(reversed(snap.events))[:SHOWN_EVENTS]
        return "Alarm events, newest first:\n\n" + "\n".join(f"- {plain(e, 200)}" for e in recent)

    def status_markdown(self, snap: ShadowSnapshot) -> str:
        """The status line, the twin's lag, the latest residual and relative error, the counts."""
        lag = (
            "-"
            if snap.lag_ms is None or not math.isfinite(snap.lag_ms)
            else f"{snap.lag_ms:.0f} ms"
        )
        lines = [f"**Shadow**: {plain(snap.status, 200)}", f"the twin's lag behind the cell: {lag}"]
        res = _latest_finite(snap.residual["head"]) if "head" in snap.residual else None
        if res is not None:
            lines.append(f"head residual now (cell minus twin): {_axes_text(res, ('mm', 'deg'))}")
        rel = _latest_finite(snap.relative_error)
        if rel is not None:
            lines.append(f"relative error now (measured): {_axes_text(rel, ('mm', 'deg'))}")
        c = snap.counts
        if c:
            lines.append(
                f"joint samples {c.get('joints', 0):,} (filled in {c.get('filled', 0):,}, late "
                f"{c.get('late_joints', 0):,}); measurements compared {c.get('compared', 0):,} "
                f"(too old {c.get('too_old', 0):,}, waiting {c.get('waiting', 0):,})"
            )
        return "  \n".join(lines)

    def health_markdown(self, snap: ShadowSnapshot) -> str:
        """The stream's health in its own words (rate, lost, latency, bad messages)."""
        if snap.health is None:
            return "stream: no feed"
        return "  \n".join(plain(line, 260) for line in snap.health.lines())

    def _show_recording(self) -> None:
        s = self.shadow
        recording = s.recording
        want = _STOP if recording else _RECORD
        if self.record.label != want:
            self.record.label = want
            self.record.color = "red" if recording else None
        ready = s.recorded is not None
        if self.download.disabled == ready:
            self.download.disabled = not ready
        if self._was_recording and not recording and not ready:
            self.ctx.notify(
                None,
                "Recording not kept",
                "the recording grew past the largest cell log the twin reads; record a shorter "
                "stretch, or record headless (app.py shadow --record FILE.mcap)",
                error=True,
            )
        self._was_recording = recording

    def _show_plots(self, snap: ShadowSnapshot) -> None:
        t = snap.t
        key = (len(t), float(t[-1]) if len(t) else None)
        if key == self._plot_key:
            return
        self._plot_key = key
        head = snap.residual.get("head")
        plots = (
            (self.plot_res_pos, None if head is None else head[:, :3]),
            (self.plot_res_ang, None if head is None else head[:, 3:]),
            (self.plot_rel_pos, snap.relative_error[:, :3]),
            (self.plot_rel_ang, snap.relative_error[:, 3:]),
        )
        for plot, cols in plots:
            ok = (
                np.all(np.isfinite(cols), axis=1)
                if cols is not None and len(cols) == len(t)
                else np.zeros(len(t), bool)
            )
            if ok.sum() >= 1:
                assert cols is not None
                data = (t[ok], *(cols[ok, j] for j in range(3)))
                plot.data = data
                scales = fitted_scales(data, None)
                fit = (scales["x"].get("range"), scales["y"].get("range"))
                if self._plot_fit.get(id(plot)) != fit:
                    self._plot_fit[id(plot)] = fit
                    plot.scales = scales
            elif self._plot_fit.pop(id(plot), None) is not None:
                # Back to the one-sample data a plot starts with (uPlot given no data never
                # draws again): a new course, nothing compared yet.
                plot.data = tuple(np.zeros(1) for _ in plot.data)
                plot.scales = plot_scales(None, empty=True)

    def _show_scene(self, snap: ShadowSnapshot) -> None:
        poses = (snap.cell_pb, snap.twin_pb)
        if poses[0] is self._poses[0] and poses[1] is self._poses[1]:
            return
        self._poses = poses
        for key, T in (("shadow_cell", snap.cell_pb), ("shadow_twin", snap.twin_pb)):
            if T is None:
                self.ctx.scene.set_pair_ghost(key, None, None)
            else:
                self.ctx.scene.set_pair_ghost(key, T.get("platform"), T.get("head"))
