"""The page's scenario files: download the scenario in use as the scenario.toml that ``app.py run``
repeats, and load one (a run's scenario.toml, a file written by hand) into every folder.

A loaded file is untrusted: it is read as the command line reads one (every key checked, every
problem named with its line), and it may name built-in courses and mandrels only, since the page
cannot read the serving machine's files (a course or mesh file is uploaded in Course and mandrel).
A refused file changes nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from twin.control.registry import METHODS
from twin.model.errors import TwinError
from twin.run.options import scenario_from_values
from twin.run.scenario import Scenario
from twin.run.scenario_file import (
    FILE_VALUED,
    names_file,
    scenario_file_from_text,
    scenario_toml,
)
from twin.web.panel.context import REFUSAL_CHARS, PanelContext, client_of
from twin.web.panel.run_folder import method_labels
from twin.web.plain_text import one_line
from twin.web.session import COMPARE, Session
from twin.web.session_commands import ReloadBuiltinCmd
from twin.web.upload_guard import Refusal, UploadGuard

__all__ = ["ScenarioFiles", "MAX_SCENARIO_BYTES", "page_method"]

MAX_SCENARIO_BYTES = 1 << 20
"""Largest scenario file the page takes [bytes]."""


def page_method(methods: tuple[str, ...]) -> str | None:
    """The page's Method setting for a scenario's methods: the one method, Compare for all of
    them, None for another set (the page runs one method or all)."""
    if set(methods) == set(METHODS):
        return COMPARE
    return methods[0] if len(methods) == 1 else None


class ScenarioFiles:
    """Download and load buttons for scenario files (built inside the Run folder)."""

    def __init__(self, ctx: PanelContext, gui: Any) -> None:
        self.ctx = ctx
        self.save = gui.add_button("Download the scenario (scenario.toml)")
        self.load = gui.add_upload_button("Load a scenario (scenario.toml)", mime_type="*/*")

    def bind(
        self, s: Session, uploads: UploadGuard, show_all: Callable[[Scenario], object]
    ) -> None:
        """Connect the callbacks; show_all(sc): every folder shows a loaded scenario."""
        ctx = self.ctx

        def too_big(r: Refusal) -> None:
            ctx.notify(
                r.client,
                "Scenario refused",
                f"{r.name}: {r.size_bytes / 2**20:.1f} MiB is over the "
                f"{r.max_bytes // 2**20} MiB limit; nothing of it was kept",
                error=True,
            )

        uploads.cap(self.load, MAX_SCENARIO_BYTES, too_big)

        @self.save.on_click
        def _(event: Any) -> None:
            client = client_of(event)
            if client is None:
                return
            with s.lock:
                sc = s.settings.scenario
                method = s.settings.method
            # The methods the page runs: its method, or every one in Compare.
            sc = replace(sc, methods=tuple(METHODS) if method == COMPARE else (method,))
            ld = s.latest.planned
            text = scenario_toml(sc, note="downloaded from the page")
            client.send_file_download("scenario.toml", text.encode(), save_immediately=True)
            own = ld is not None and ld.trajectory.name == sc.trajectory
            ctx.notify(
                client,
                "Scenario downloaded",
                "scenario.toml: `python app.py run scenario.toml --out DIR` repeats it"
                + (
                    ""
                    if own or ld is None
                    else f"; the course in use ({one_line(ld.trajectory.name, 60)}) is an "
                    f"upload or a cut, which a scenario file cannot hold: it names the built-in "
                    f"course {sc.trajectory}"
                ),
            )

        @self.load.on_upload
        def _(event: Any) -> None:
            f = UploadGuard.take(self.load)
            name = f.name
            client = client_of(event)
            try:
                try:
                    text = f.content.decode("utf-8-sig")
                except UnicodeDecodeError as e:
                    raise TwinError(f"{name}: not UTF-8 text (byte {e.start})") from None
                values = scenario_file_from_text(text, Path(name)).values
                files = [
                    k
                    for k in FILE_VALUED
                    if isinstance(values.get(k), str) and names_file(values[k])
                ]
                if files:
                    raise TwinError(
                        f"{name}: {', '.join(files)} names a file, which the page cannot read "
                        "on the serving machine: give a built-in name (or gains as a [gains] "
                        "table), and upload a course or mesh in Course and mandrel"
                    )
                sc = scenario_from_values(values)
            except TwinError as e:
                uploads.hide_upload_note(self.load, client)
                ctx.notify(
                    client,
                    "Scenario refused",
                    f"{e}; nothing was changed",
                    error=True,
                    max_len=REFUSAL_CHARS,
                )
                return
            finally:
                del f
            method = page_method(sc.methods)
            with s.lock:
                s.settings.scenario = sc
                if method is not None:
                    s.settings.method = method
                method_now = s.settings.method
            show_all(sc)
            if method is None:
                ran = ", ".join(METHODS[m].label for m in sc.methods)
                shown = (
                    f"every folder shows it; its methods ({ran}) are neither one method nor all "
                    f"of them, which the page runs: the Method stays "
                    f"{method_labels()[method_now]}"
                )
            else:
                shown = f"every folder shows it, the Method too ({method_labels()[method]})"
            s.post(ReloadBuiltinCmd())
            ctx.applied(
                client,
                "Scenario loaded",
                f"{one_line(name, 80)}: {shown}; {sc.trajectory} on {sc.mandrel}: planning...",
            )
