"""What every folder of the panel shares: the server, the cell, the scene, the session once bound,
the notifications, and the flag that quiets callbacks while the panel sets fields itself.

Notifications replace the page's previous one on the same subject (the title's first word), so
the latest result is always in view; the panel is shared by every page, so what one page applies
is told to the others (``applied``, ``tell_others``).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import viser

from twin.model.cell import Cell
from twin.web.plain_text import one_line
from twin.web.scene import CellScene

if TYPE_CHECKING:
    from twin.web.host import Host
    from twin.web.session import Session

__all__ = ["PanelContext", "MAX_SHOWN", "REFUSAL_CHARS", "PLANNING_NOTE_MIN_S"]

MAX_SHOWN = 300
"""Most characters of user-supplied text (names, messages quoting files) shown in the page."""
REFUSAL_CHARS = 700
"""A refusal's notification is cut here: room for every refused field of a folder (the tow's
nine), each with its range and value."""
PLANNING_NOTE_MIN_S = 1.0
"""A 'planning...' notification stays at least this long once its course is planned [s]: one
planned before comes back in milliseconds, and its notice would never be seen (nor reach the
page at all)."""


def _take_down(note: viser.NotificationHandle | None) -> None:
    """Remove a notification from its page, if there is one to remove."""
    if note is not None:
        with contextlib.suppress(Exception):  # the page may have closed it already
            note.remove()


class PanelContext:
    """The panel's shared parts (one per panel; the folders hold a reference)."""

    def __init__(self, server: viser.ViserServer | Host, cell: Cell, scene: CellScene) -> None:
        """server: the server (one panel for every page) or a ``Host`` (one page's own)."""
        self.server = server
        self.cell = cell
        self.scene = scene
        self.session: Session | None = None
        """Set by ``Panel.bind``."""
        self.syncing = False
        """True while the panel itself sets widget values: their callbacks do nothing."""
        self.apply_lock = threading.Lock()
        """Held by an Apply handler until its fields are shown again."""
        self.on_marks: list[Callable[[], None]] = []
        """What marks the Apply buttons of folders holding values typed, not applied."""
        self._notes: dict[tuple[int, str], viser.NotificationHandle] = {}
        self._planning_notes: dict[tuple[int, str], float] = {}
        """The open 'planning...' notifications and when each was shown [s, monotonic]."""
        self._planned: set[tuple[int, str]] = set()
        """Those whose course is planned: taken down once shown ``PLANNING_NOTE_MIN_S``."""
        self._notes_lock = threading.Lock()

    @property
    def s(self) -> Session:
        """The session (bound)."""
        assert self.session is not None, "the panel is not bound to a session yet"
        return self.session

    @contextlib.contextmanager
    def synced(self) -> Iterator[None]:
        """Fields set by the panel itself: their update callbacks do nothing meanwhile."""
        self.syncing = True
        try:
            yield
        finally:
            self.syncing = False

    def mark_unapplied(self) -> None:
        """Each Apply button says whether its folder holds values typed but not applied."""
        if self.session is None:
            return
        for mark in self.on_marks:
            mark()

    # ------------------------------------------------------------------ notifications
    def notify(
        self,
        client: viser.ClientHandle | None,
        title: str,
        body: str,
        error: bool = False,
        max_len: int = MAX_SHOWN,
    ) -> None:
        """Show a notification on one page (all pages if None). It replaces the page's previous
        notification on the same subject (the title's first word: Trajectory, Mandrel, Course,
        Errors, Gains, Run), so the latest result is always the one in view; green ones close
        after 6 s, red ones after 30 s or when replaced."""
        targets = [client] if client is not None else list(self.server.get_clients().values())
        topic = title.split(" ", 1)[0]
        for c in targets:
            handle = c.add_notification(
                one_line(title, MAX_SHOWN),
                one_line(body, max_len),
                color="red" if error else "green",
                auto_close_seconds=30.0 if error else 6.0,
            )
            with self._notes_lock:
                old = self._notes.pop((c.client_id, topic), None)
                self._notes[(c.client_id, topic)] = handle
                key = (c.client_id, topic)
                self._planned.discard(key)  # a new notice: its course is not planned yet
                if not error and body.rstrip().endswith("planning..."):
                    self._planning_notes[key] = time.monotonic()
                else:
                    self._planning_notes.pop(key, None)
            _take_down(old)

    def notify_others(
        self, client: viser.ClientHandle, title: str, body: str, error: bool = False
    ) -> None:
        """``notify`` on every page but client's (news of a change that one page made)."""
        for c in self.server.get_clients().values():
            if c.client_id != client.client_id:
                self.notify(c, title, body, error)

    def applied(self, client: viser.ClientHandle | None, title: str, body: str) -> None:
        """Tell client's page what it applied, and the other pages that it was applied there:
        the panel is shared, so their fields and their next run changed too."""
        self.notify(client, title, body)
        if client is not None:
            self.notify_others(client, f"{title} on another page", body)

    def tell_others(self, client: viser.ClientHandle | None, what: str, body: str) -> None:
        """Tell the other pages that client's page loaded a file (the panel is shared)."""
        if client is not None:
            self.notify_others(client, f"{what} loaded on another page", body)

    def refuse(
        self,
        client: viser.ClientHandle | None,
        topic: str,
        why: str,
        shown: str = "the fields show the values",
    ) -> None:
        """The red '<topic> refused' notice of a value not applied: why, and that the fields
        went back (``shown``: what they show) to what is in use."""
        self.notify(
            client,
            f"{topic} refused",
            f"{why}; nothing was applied and {shown} in use again",
            error=True,
            max_len=REFUSAL_CHARS,
        )

    def close_note(self, client: viser.ClientHandle | None, topic: str) -> None:
        """Close the page's notification on this subject, if one is open."""
        if client is None:
            return
        with self._notes_lock:
            old = self._notes.pop((client.client_id, topic), None)
        _take_down(old)

    def close_planning_notes(self) -> None:
        """The course the 'planning...' notifications announce is planned: take them down, each
        once it has been shown ``PLANNING_NOTE_MIN_S`` (``take_down_planned``)."""
        with self._notes_lock:
            self._planned.update(self._planning_notes)
        self.take_down_planned()

    def take_down_planned(self) -> None:
        """Take down the 'planning...' notifications of planned courses shown long enough (the
        panel calls it with every snapshot). One taken down at once, when its course was planned
        before and came back in milliseconds, never reached the page: viser drops a notice's
        show when its removal is queued before the show was sent."""
        now = time.monotonic()
        with self._notes_lock:
            due = [
                key
                for key in self._planned
                if now - self._planning_notes.get(key, now - PLANNING_NOTE_MIN_S)
                >= PLANNING_NOTE_MIN_S
            ]
            handles = []
            for key in due:
                self._planned.discard(key)
                self._planning_notes.pop(key, None)
                handles.append(self._notes.pop(key, None))
        for h in handles:
            _take_down(h)


def client_of(event: Any) -> viser.ClientHandle | None:
    """The page an event came from (None for a change made by code)."""
    return getattr(event, "client", None)
