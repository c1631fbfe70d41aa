"""The Gains folder: a preset or edited gains, a gains file (a tuning's gains.json), and the
stability of every method with them: the follower law's own check and the delay check on the
timing in use, with each method's latency margin.

The gain fields come from the methods' own declarations (``twin.control.gains.GainSpec``: name,
range, help), so a registered method's gains have fields too.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import viser

from twin.control.gains import GAIN_PRESETS, Gains, gain_names, gain_spec, preset_name
from twin.control.gains_file import MAX_GAINS_BYTES, LoadedGains, gains_from_text
from twin.control.registry import METHODS
from twin.control.stability import stability_at_home
from twin.model.errors import TwinError
from twin.run.loop_stability import method_stability
from twin.web.panel.apply_folder import reshow
from twin.web.panel.context import MAX_SHOWN, PanelContext, client_of
from twin.web.panel.words import margin_words, stability_words, top_speed_mm_s, unbroken
from twin.web.plain_text import one_line, plain
from twin.web.session import Session
from twin.web.session_commands import SettingsCmd
from twin.web.upload_guard import Refusal, UploadGuard

__all__ = ["GainsFolder", "Verdicts", "EDITED", "GAINS_NOTE_CHARS"]

EDITED = "edited"
"""Gain preset dropdown entry for gains that match no preset (nor the gains file loaded)."""
FILE_ENTRY_CHARS = 48
"""The preset dropdown names a loaded gains file 'file: <name>' with its name cut here."""
GAINS_NOTE_CHARS = 560
"""A loaded gains file's notification is cut here (its file name at 80 characters): room for the
four methods' verdicts and the gains filled from a preset (the nine values are in the fields: a
notice that listed them too ran out of the page's top)."""

Verdicts = tuple[str, list[tuple[str, str, bool]]]
"""The delay check on a timing: the timing in words and, per method, (label, verdict with its
latency margin, unstable)."""


def _range_label(g: str) -> str:
    body = gain_spec(g).range.text().split("in ", 1)[1]
    return body[: body.rindex("]") + 1]


class GainsFolder:
    """The Gains folder's widgets (built inside it) and what they do."""

    def __init__(self, ctx: PanelContext, gui: Any, g: Gains, labels: dict[str, str]) -> None:
        """g: the gains the session starts with; labels: every method setting's label."""
        self.ctx, self.labels = ctx, labels
        self.preset = gui.add_dropdown(
            "Preset", [*GAIN_PRESETS, EDITED], initial_value=preset_name(g) or EDITED
        )
        self.fields: dict[str, Any] = {}
        for name in gain_names():
            spec = gain_spec(name)
            h = gui.add_number(
                f"{name} [-], {unbroken(_range_label(name))}",
                getattr(g, name),
                step=0.01,
                hint=f"{spec.help} Per sample, {spec.range.text()}.",
            )
            h.precision = 6
            self.fields[name] = h
        self.apply = gui.add_button("Apply gains (resets the run)")
        self.upload = gui.add_upload_button("Load gains (gains.json of a tuning)", mime_type="*/*")
        self.stability = gui.add_markdown("")
        self.file: tuple[str, Gains] | None = None
        """The last gains file loaded and its gains (the scenario line names it while they are
        the gains in use)."""

    def typed(self) -> Gains:
        """The gains the fields hold (``TwinError`` when they are not gains)."""
        return Gains(**{name: float(h.value) for name, h in self.fields.items()})

    def bind(self, s: Session, uploads: UploadGuard) -> None:
        """Connect the callbacks to a session."""
        ctx = self.ctx

        def too_big(r: Refusal) -> None:
            ctx.notify(
                r.client,
                "Gains refused",
                f"{r.name}: {r.size_bytes / 2**20:.1f} MiB is over the "
                f"{r.max_bytes // 2**20} MiB limit; nothing of it was kept",
                error=True,
            )

        uploads.cap(self.upload, MAX_GAINS_BYTES, too_big)

        @self.preset.on_update
        def _(_: Any) -> None:
            if ctx.syncing:
                return
            if self.preset.value in GAIN_PRESETS:
                g = GAIN_PRESETS[self.preset.value]
            elif self.file is not None and self.preset.value == self._file_entry():
                g = self.file[1]  # back to the loaded file's gains
            else:
                return
            with ctx.synced():
                for name, h in self.fields.items():
                    h.value = getattr(g, name)
            self.update_stability()

        @self.apply.on_click
        def _(event: Any) -> None:
            with ctx.apply_lock:
                try:
                    self._apply(s, client_of(event))
                finally:
                    reshow(ctx, list(self.fields.values()))

        def edited(_: Any) -> None:
            if ctx.syncing:
                return
            self.update_stability()
            try:
                name = self.entry_of(self.typed())
            except TwinError:
                name = EDITED
            with ctx.synced():
                self.preset.value = name

        for h in self.fields.values():
            h.on_update(edited)

        @self.upload.on_upload
        def _(event: Any) -> None:
            f = UploadGuard.take(self.upload)
            name = f.name
            try:
                text = f.content.decode("utf-8")
                loaded = gains_from_text(text, name)
            except (UnicodeDecodeError, TwinError) as e:
                why = (
                    f"{name}: not UTF-8 text (byte {e.start})"
                    if isinstance(e, UnicodeDecodeError)
                    else str(e)
                )
                self.show(s.settings.scenario.gains)  # a gain typed, not applied, is not in use
                uploads.hide_upload_note(self.upload, client_of(event))
                ctx.notify(
                    client_of(event),
                    "Gains refused",
                    f"{why}; the gains in use stay as they were, and the fields show them",
                    error=True,
                )
                return
            finally:
                del f
            g = loaded.gains
            stopped = s.running  # the new gains stop a run in progress
            with s.lock:
                s.settings.scenario = replace(s.settings.scenario, gains=g)
                in_use = s.settings.method
            self.file = (name, g)
            self.offer_file()
            checked = self.show(g)
            s.post(SettingsCmd("gains loaded"))
            client = client_of(event)
            ctx.close_note(client, "Run")  # a warning about the gains replaced
            title, body, red = self.loaded_words(name, loaded, in_use, checked, stopped)
            ctx.notify(client, title, body, red, max_len=GAINS_NOTE_CHARS)
            ctx.tell_others(
                client, "Gains", f"{one_line(name, 80)}: the gain fields show its gains"
            )

    def _apply(self, s: Session, client: viser.ClientHandle | None) -> None:
        typed = {name: float(h.value) for name, h in self.fields.items()}
        try:
            g = Gains(**typed)
        except TwinError as e:
            in_use = s.settings.scenario.gains.as_dict()
            said = []
            for n, v in typed.items():  # every refused gain, each over the gains in use
                try:
                    Gains(**{**in_use, n: v})
                except TwinError as one:
                    said.append(str(one))
            self.show(s.settings.scenario.gains)
            why = "; ".join(dict.fromkeys(said)) or str(e)
            self.ctx.refuse(client, "Gains", why, "the fields show the gains")
            return
        with s.lock:
            s.settings.scenario = replace(s.settings.scenario, gains=g)
        self.update_stability()
        s.post(SettingsCmd("gains applied"))
        self.ctx.applied(
            client,
            "Gains applied",
            f"{preset_name(g) or 'edited'}: "
            + ", ".join(f"{k} {v:g}" for k, v in g.as_dict().items()),
        )

    # ------------------------------------------------------------------ shown
    def show(self, g: Gains) -> Verdicts | None:
        """Put gains g into the gain fields and the preset dropdown (a typed, unapplied gain
        goes); their delay check (``update_stability``)."""
        with self.ctx.synced():
            for name, h in self.fields.items():
                h.value = getattr(g, name)
            self.preset.value = self.entry_of(g)
        return self.update_stability()

    def _file_entry(self) -> str:
        assert self.file is not None
        return f"file: {one_line(self.file[0], FILE_ENTRY_CHARS)}"

    def offer_file(self) -> None:
        """Offer the loaded gains file in the preset dropdown beside the presets and 'edited'."""
        entries = [*GAIN_PRESETS]
        if self.file is not None:
            entries.append(self._file_entry())
        with self.ctx.synced():
            self.preset.options = [*entries, EDITED]

    def entry_of(self, g: Gains) -> str:
        """The preset dropdown's entry for gains g: its preset's name, the loaded gains file's
        entry when they are its gains, else 'edited'."""
        if (p := preset_name(g)) is not None:
            return p
        if self.file is not None and self.file[1] == g:
            return self._file_entry()
        return EDITED

    def timing_verdicts(self, g: Gains) -> Verdicts | None:
        """The delay check of every method with gains g on the scenario's timing: the timing in
        words and, per method, (label, 'stable (up to M ms of latency)' or the like, unstable)."""
        sc = self.ctx.session.settings.scenario if self.ctx.session is not None else None
        if sc is None:
            return None
        t = sc.timing
        out = []
        for m, info in METHODS.items():
            r = method_stability(m, g, t, sc.noise_scale, sc.assumed_latency_ms)
            verdict = (
                "at the edge of stability" if r.at_edge else ("stable" if r.stable else "UNSTABLE")
            )
            out.append((info.label, f"{verdict} ({margin_words(r)})", not r.stable))
        words = (
            f"the {t.name} timing ({t.latency_ms} ms latency, {t.transport_ms} ms transport, "
            "drive lags)"
        )
        return words, out

    def update_stability(self) -> Verdicts | None:
        """Show the gain fields' stability checks; the delay check's verdicts (None when the
        fields are not valid gains or there is no scenario yet)."""
        try:
            g = self.typed()
        except TwinError as e:
            self.stability.content = f"invalid gains: {plain(str(e), MAX_SHOWN)}"
            return None
        session = self.ctx.session
        planned = session.latest.planned if session is not None else None
        speed = top_speed_mm_s(planned) if planned is not None else None
        text = stability_words(stability_at_home(self.ctx.cell, g), speed)
        sc = session.settings.scenario if session is not None else None
        if sc is not None and g != sc.gains:
            text = "**The gains typed, not applied yet** (Apply gains uses them): " + text
        checked = self.timing_verdicts(g)
        if checked is not None:
            words, verdicts = checked
            parts = [f"{label} {v.replace('UNSTABLE', '**UNSTABLE**')}" for label, v, _ in verdicts]
            text += f"\n\nWith {words}: " + "; ".join(parts) + "."
        self.stability.content = text
        return checked

    def loaded_words(
        self,
        name: str,
        loaded: LoadedGains,
        in_use: str,
        checked: Verdicts | None,
        stopped: bool = False,
    ) -> tuple[str, str, bool]:
        """The notification for a loaded gains file (title, plain-text body, whether red): the
        file, whether a run in progress was stopped, the method it was tuned for against the one
        in use, the delay check on the scenario's timing (``checked``, the method in use first),
        the gains its base preset filled in."""
        tuned = loaded.document.get("method")
        label = self.labels[in_use]
        parts = [f"{one_line(name, 80)}:"]
        if stopped:
            parts.append("the run in progress was stopped (Run starts it again with these gains);")
        one = in_use in METHODS  # else every method runs (Compare)
        if isinstance(tuned, str):
            same = tuned == in_use or not one
            parts.append(
                f"tuned for {self.labels.get(tuned, tuned)}"
                + ("." if same else f", but the method in use is {label} (Run folder).")
            )
        unstable = False
        if checked is not None:
            words, verdicts = checked
            verdicts.sort(key=lambda v: v[0] != label)  # the method in use first
            unstable = verdicts[0][2] if one else any(v[2] for v in verdicts)
            parts.append(
                f"With {words}: " + "; ".join(f"{lab} {v}" for lab, v, _ in verdicts) + "."
            )
        filled = [k for k in gain_names() if k not in loaded.document["gains"]]
        if filled:
            base = loaded.document.get("base", "sim")
            parts.append(f"{', '.join(filled)} from the {base} preset.")
        parts.append("The gain fields show its gains.")  # (all nine: a notice too tall to read)
        which = label if one else "a method"
        title = f"Gains loaded: {which} UNSTABLE on this timing" if unstable else "Gains loaded"
        return title, " ".join(parts), unstable
