"""Who gets which twin: one twin per visitor (the default), or one twin with a presenter.

*Visitors* (``Visitors``): each page gets its own twin (its own session, panel, scene and plots,
built on its own GUI and scene handles), so that nothing one visitor does shows on another page.
At most ``max_visitors`` twins at once; a page over the limit is told that the twin is full and
to try again in a minute. A page that leaves (closed or reloaded) keeps its twin, running, for
``rejoin_s``: the same browser tab reloaded in that time finds it again (``twin.web.page_tab``
names the tab), with a new panel and scene that show the session as it is and what the old panel
held (uploads, cut courses, the gains file, the replayed log). After that, or at once for a page
that named no tab, the twin is stopped and dropped; a waiting twin also gives its place to a new
visitor when the twin is full. A twin whose page sent no command for ``idle_s`` is ended (its
page says so and how to start again). Each twin's "as fast as possible" runs at most
``max_speed`` times real time, so that no visitor starves the others.

*Presenter* (``Presenter``, ``serve --shared``): one twin for every page, each page with its own
panel over the one scene. The first page to connect presents (or any page that gives the presenter
token printed at start); the others watch: what they click is refused with a message naming the
presenter, and every change the presenter makes is told to the watchers. The presenter's page,
reloaded within ``rejoin_s``, presents again.
"""

from __future__ import annotations

import contextlib
import math
import secrets
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import viser

from planner.mandrels import builtin_mandrel
from twin.model.cell import Cell
from twin.run.bug_log import log_bug
from twin.web.host import Host
from twin.web.page_tab import drop_if_silent, tab_of
from twin.web.panel import Panel
from twin.web.scene import CellScene
from twin.web.session import Session, Settings
from twin.web.session_commands import Command

__all__ = [
    "Twin",
    "Visitors",
    "Presenter",
    "VISITOR_SPEED",
    "REJOIN_S",
    "full_text",
    "idle_text",
    "back_text",
    "lost_text",
]

VISITOR_SPEED = 8.0
"""A visitor's twin runs at most this many times real time ("as fast as possible")."""
REJOIN_S = 60.0
"""A page that left finds its twin again if its tab comes back within this long [s] (default of
``serve --rejoin-seconds``)."""


def full_text(n: int) -> str:
    return (
        f"**The twin is full: {n} visitors** are using it now. Try again in a minute (reload "
        "this page)."
    )


def idle_text(minutes: float) -> str:
    return (
        f"**This twin has ended**: no command came from this page for {minutes:g} min, so its "
        "place went back to the other visitors. Reload the page for a new twin."
    )


def back_text(seconds: float) -> str:
    return (
        f"the page came back within {seconds:g} s: the run, its settings, uploads and results are "
        "as they were (values typed but not applied are not kept)"
    )


def lost_text(why: str) -> str:
    return (
        f"{why}, so this is a new twin: the earlier one's run, uploads and results are gone "
        "(download results before leaving a page for long)"
    )


ENDED_KEPT = 256
"""Tabs whose twin ended that are remembered, to tell their page if it comes back."""


def _drop(_: Any) -> None:
    """The publish hook of a twin whose page left: nowhere to show the snapshot."""


@dataclass
class Twin:
    """One twin: its session and what shows it."""

    session: Session
    panel: Panel
    scene: CellScene
    client_id: int | None

    def stop(self) -> None:
        self.panel.close()
        self.session.stop()


def _build(
    host: Host,
    cell: Cell,
    studies_root: Path | None,
    shadow: Any,
    max_speed: float,
    scene: CellScene | None = None,
    session: Session | None = None,
) -> Twin:
    """A panel on host; with a new scene and session unless given (presenter mode shares them)."""
    settings = Settings() if session is None else session.settings
    if scene is None:
        scene = CellScene(host, cell, builtin_mandrel(settings.scenario.mandrel, cell).mesh)
    panel = Panel(
        host, cell, scene, settings.scenario, Path(studies_root) if studies_root else None
    )
    if session is None:
        session = Session(cell, panel.on_scene, panel.on_panel, settings, max_speed=max_speed)
        panel.bind(session)
        if shadow is not None:
            panel.bind_shadow(shadow)
        session.start()
    else:
        panel.bind(session)
        if shadow is not None:
            panel.bind_shadow(shadow)
    return Twin(session, panel, scene, None if host.client is None else host.client.client_id)


def _rejoin(host: Host, cell: Cell, studies_root: Path | None, shadow: Any, old: Twin) -> Twin:
    """A new panel and scene on host for the running session of ``old`` (a reloaded page's
    twin): the snapshots show the session as it is, ``Panel.adopt`` what the old panel held."""
    s = old.session
    ld = s.latest.planned
    mesh = (
        ld.mandrel.mesh
        if ld is not None and ld.mandrel is not None
        else builtin_mandrel(s.settings.scenario.mandrel, cell).mesh
    )
    scene = CellScene(host, cell, mesh)
    panel = Panel(
        host,
        cell,
        scene,
        s.settings.scenario,
        Path(studies_root) if studies_root else None,
        method=s.settings.method,
    )
    panel.adopt(old.panel)
    panel.bind(s)
    if shadow is not None:
        panel.bind_shadow(shadow)
    old.panel.close()
    s.last_command_s = time.monotonic()  # a reload is the visitor at work
    s.rebind(panel.on_scene, panel.on_panel)
    return Twin(s, panel, scene, None if host.client is None else host.client.client_id)


class Visitors:
    """One twin per page (see the module's docstring)."""

    def __init__(
        self,
        server: viser.ViserServer,
        cell: Cell,
        studies_root: Path | None = None,
        max_visitors: int = 8,
        idle_s: float = 900.0,
        shadow: Any = None,
        max_speed: float = VISITOR_SPEED,
        rejoin_s: float = REJOIN_S,
    ) -> None:
        self.server = server
        self.cell = cell
        self.studies_root = studies_root
        self.max_visitors = max_visitors
        self.idle_s = idle_s
        self.rejoin_s = rejoin_s
        self.shadow = shadow
        self.max_speed = max_speed
        self.twins: dict[int, Twin] = {}
        self.turned_away = 0
        """Pages told that the twin was full."""
        self.ended_idle = 0
        """Twins ended for being idle."""
        self.waiting: dict[str, tuple[Twin, float]] = {}
        """Twins whose page left, by the page's tab token, with when they end
        (``time.monotonic``) unless the tab comes back."""
        self.rejoined = 0
        """Pages that found their twin again."""
        self._tabs: dict[int, str] = {}
        self._ended: dict[str, str] = {}  # tab -> why its twin ended, oldest first
        self._lock = threading.Lock()
        self._reserved: set[int] = set()
        self._stop = threading.Event()
        server.on_client_connect(self._join)
        server.on_client_disconnect(self._leave)
        self._idle = threading.Thread(target=self._watch_idle, name="idle twins", daemon=True)
        self._idle.start()

    def _join(self, client: viser.ClientHandle) -> None:
        tab = tab_of(self.server, client.client_id)
        if tab is not None:
            self._free_tab(tab, client.client_id)
        ending: list[Twin] = []
        with self._lock:
            back, end = self.waiting.pop(tab, (None, 0.0)) if tab is not None else (None, 0.0)
            if tab is not None and back is not None and time.monotonic() > end:  # too late
                ending.append(back)
                self._ended_for(tab, self._late_words())
                back = None
            if back is None and self._full() and self.waiting:
                # A visitor here outranks one who may come back: the twin waiting the least
                # time to go ends now.
                oldest = min(self.waiting, key=lambda k: self.waiting[k][1])
                ending.append(self.waiting.pop(oldest)[0])
                self._ended_for(oldest, "its place went to a new visitor while the twin was full")
            lost = self._ended.pop(tab, None) if back is None and tab is not None else None
            full = back is None and self._full()
            if full:
                self.turned_away += 1
            else:
                self._reserved.add(client.client_id)
        for t in ending:
            t.stop()
        if full:
            client.gui.add_markdown(full_text(self.max_visitors))
            return
        host = Host(self.server, client)
        try:
            if back is not None:
                twin = _rejoin(host, self.cell, self.studies_root, self.shadow, back)
            else:
                twin = _build(host, self.cell, self.studies_root, self.shadow, self.max_speed)
        except Exception as e:  # a bug of ours: the page says so, the server goes on
            log_bug("a visitor's twin", e)
            with self._lock:
                self._reserved.discard(client.client_id)
            if back is not None:
                back.stop()
            client.gui.add_markdown("The twin could not start (a bug, in the server's log).")
            return
        ended = None
        with self._lock:
            self._reserved.discard(client.client_id)
            gone = client.client_id not in self.server.get_clients()
            if gone:  # the page closed while its twin was built
                ended = self._park(twin, tab)
            else:
                self.twins[client.client_id] = twin
                if tab is not None:
                    self._tabs[client.client_id] = tab
                if back is not None:
                    self.rejoined += 1
        if ended is not None:
            ended.stop()
        elif back is not None and not gone:
            with contextlib.suppress(Exception):  # the page went meanwhile
                client.add_notification(
                    "Your twin is back", back_text(self.rejoin_s), color="green"
                )
        elif lost is not None and not gone:
            with contextlib.suppress(Exception):
                client.add_notification(
                    "Your earlier twin had ended", lost_text(lost), color="yellow"
                )

    def _ended_for(self, tab: str, why: str) -> None:
        """Keep why the twin of ``tab`` ended, for its page if it comes back (the last
        ``ENDED_KEPT``). The caller holds the lock."""
        self._ended.pop(tab, None)
        self._ended[tab] = why
        while len(self._ended) > ENDED_KEPT:
            self._ended.pop(next(iter(self._ended)))

    def _late_words(self) -> str:
        return f"its page was away for more than {self.rejoin_s:g} s"

    def _free_tab(self, tab: str, client_id: int, wait_s: float = 3.0) -> None:
        """If another page holds ``tab`` and is dead (it does not answer a ping: a reload before
        its close arrived, a network that dropped), close it and wait until its twin waits for
        the tab; a page that answers (a duplicated tab) keeps its twin."""
        with self._lock:
            holder = next((c for c, t in self._tabs.items() if t == tab and c != client_id), None)
        if holder is None or not drop_if_silent(self.server, holder):
            return
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            with self._lock:
                if holder not in self._tabs:
                    return
            time.sleep(0.02)

    def _full(self) -> bool:
        """No room for one more twin (the caller holds the lock)."""
        n = len(self.twins) + len(self._reserved) + len(self.waiting)
        return n >= self.max_visitors

    def _leave(self, client: viser.ClientHandle) -> None:
        with self._lock:
            twin = self.twins.pop(client.client_id, None)
            tab = self._tabs.pop(client.client_id, None)
            ended = None if twin is None else self._park(twin, tab)
        if ended is not None:
            ended.stop()

    def _park(self, twin: Twin, tab: str | None) -> Twin | None:
        """A twin whose page left waits for its tab for ``rejoin_s``; returned is the twin to
        stop now (this one: no tab, no grace, or the server stopping; or the one the same tab
        left before, a duplicated tab). The caller holds the lock, so that a page of the tab
        that joins meanwhile finds the twin waiting, its hooks already dropping snapshots."""
        if tab is None or self.rejoin_s <= 0 or self._stop.is_set():
            return twin
        twin.session.rebind(_drop, _drop)
        twin.panel.close()
        older = self.waiting.pop(tab, None)
        self.waiting[tab] = (twin, time.monotonic() + self.rejoin_s)
        return None if older is None else older[0]

    def _watch_idle(self) -> None:
        while not self._stop.wait(1.0):
            now = time.monotonic()
            with self._lock:
                idle = [
                    (cid, t)
                    for cid, t in self.twins.items()
                    if now - t.session.last_command_s > self.idle_s
                ]
                for cid, _ in idle:
                    del self.twins[cid]
                late = [k for k, (_, end) in self.waiting.items() if now > end]
                gone = [self.waiting.pop(k)[0] for k in late]
                for k in late:
                    self._ended_for(k, self._late_words())
            for twin in gone:  # its tab did not come back in time
                twin.stop()
            for cid, twin in idle:
                self.ended_idle += 1
                twin.stop()
                client = self.server.get_clients().get(cid)
                if client is not None:
                    with contextlib.suppress(Exception):  # the page went meanwhile
                        client.gui.reset()
                        client.gui.add_markdown(idle_text(self.idle_s / 60))

    def on_shadow(self, snap: Any) -> None:
        """A shadow snapshot to every visitor's Shadow folder."""
        with self._lock:
            panels = [t.panel for t in self.twins.values()]
        for p in panels:
            p.on_shadow(snap)

    def stop(self) -> None:
        self._stop.set()
        with self._lock:
            twins = [*self.twins.values(), *(t for t, _ in self.waiting.values())]
            self.twins.clear()
            self.waiting.clear()
        for t in twins:
            t.stop()


class _Watched:
    """The shared session as a watcher's panel sees it: everything read as it is, every command
    refused with a message naming the presenter."""

    def __init__(self, session: Session, presenter: Presenter, client: viser.ClientHandle) -> None:
        self._session = session
        self._presenter = presenter
        self._client = client

    def __getattr__(self, name: str) -> Any:
        return getattr(self._session, name)

    def post(self, cmd: Command) -> None:
        if self._presenter.presenting(self._client.client_id):
            self._presenter.told(self._client, cmd)
            self._session.post(cmd)
            return
        self._client.add_notification(
            "Only the presenter changes the twin",
            f"This page watches {self._presenter.who()}'s twin: what you click here changes "
            "nothing. Give the presenter token (Run folder) to present.",
            color="yellow",
            auto_close_seconds=8.0,
        )
        self._presenter.refused += 1


class Presenter:
    """One twin for every page; the presenter's page changes it (see the module's docstring)."""

    def __init__(
        self,
        server: viser.ViserServer,
        cell: Cell,
        studies_root: Path | None = None,
        shadow: Any = None,
        token: str | None = None,
        rejoin_s: float = REJOIN_S,
    ) -> None:
        self.server = server
        self.cell = cell
        self.studies_root = studies_root
        self.shadow = shadow
        self.token = token or secrets.token_urlsafe(12)
        """The token a page gives to present."""
        self.rejoin_s = rejoin_s
        """A presenter's page that comes back (its tab) within this long [s] presents again."""
        self.presenter_id: int | None = None
        self._tabs: dict[int, str] = {}
        self._returning: tuple[str, float] | None = None
        """The tab of the presenter's page that left, and until when it presents again if it
        comes back (``time.monotonic``)."""
        self.refused = 0
        """Commands refused from watchers."""
        self._lock = threading.Lock()
        self.panels: dict[int, Panel] = {}
        self.roles: dict[int, Any] = {}
        host = Host(server)
        settings = Settings()
        self.scene = CellScene(host, cell, builtin_mandrel(settings.scenario.mandrel, cell).mesh)
        self.session = Session(cell, self.scene.update, self._on_panel, settings)
        server.on_client_connect(self._join)
        server.on_client_disconnect(self._leave)
        self.session.start()

    def presenting(self, client_id: int) -> bool:
        return self.presenter_id == client_id

    def who(self) -> str:
        return "nobody" if self.presenter_id is None else f"page {self.presenter_id}"

    def told(self, client: viser.ClientHandle, cmd: Command) -> None:
        """Tell the watchers what the presenter did (every change names who made it; the plan
        preview's slider, dragged, would tell them at every step: not that one)."""
        what = type(cmd).__name__.removesuffix("Cmd")
        if what in ("Preview", "Noop"):
            return
        for cid, c in self.server.get_clients().items():
            if cid != client.client_id:
                c.add_notification(
                    f"{what} by the presenter",
                    f"page {client.client_id} (presenting) sent: {what}",
                    color="blue",
                    auto_close_seconds=5.0,
                )

    def _on_panel(self, snap: Any) -> None:
        with self._lock:
            panels = list(self.panels.values())
        for p in panels:
            p.on_panel(snap)

    def _join(self, client: viser.ClientHandle) -> None:
        tab = tab_of(self.server, client.client_id)
        with self._lock:
            holder = self.presenter_id
            same_tab = tab is not None and holder is not None and self._tabs.get(holder) == tab
        # The presenter's page reloaded before its close arrived: its old connection is silent
        # (dropped now rather than when the keepalive notices).
        reclaim = same_tab and holder is not None and drop_if_silent(self.server, holder)
        back = False
        with self._lock:
            if tab is not None:
                self._tabs[client.client_id] = tab
            r = self._returning
            came_back = r is not None and r[0] == tab and time.monotonic() <= r[1]
            if tab is not None and (came_back or (reclaim and self.presenter_id == holder)):
                # The presenter's page, reloaded: it presents again.
                self._returning = None
                back = self.presenter_id != client.client_id
                self.presenter_id = client.client_id
            elif self.presenter_id is None:
                self.presenter_id = client.client_id
        if back:
            self._tell_all("The presenter is back", f"page {client.client_id} presents again")
        self._show_roles()
        host = Host(self.server, client, shared_scene=True)
        watched: Any = _Watched(self.session, self, client)
        try:
            twin = _build(
                host, self.cell, self.studies_root, self.shadow, math.inf, self.scene, watched
            )
        except Exception as e:
            log_bug("a page of the presented twin", e)
            return
        self._token_field(client)
        with self._lock:
            if client.client_id in self.server.get_clients():
                self.panels[client.client_id] = twin.panel
                if self.presenter_id is None or self.presenter_id not in self.server.get_clients():
                    # The presenter left while this page's panel was built: this page presents.
                    self.presenter_id = client.client_id
        self._show_roles()

    def _token_field(self, client: viser.ClientHandle) -> None:
        """The page's role, and the token field that makes it the presenter."""
        gui = client.gui
        with gui.add_folder("Presenter", order=-1.0):
            self.roles[client.client_id] = gui.add_markdown(self._role_text(client.client_id))
            field: Any = gui.add_text("Presenter token", initial_value="")
            take = gui.add_button("Present from this page")

        @take.on_click
        def _(event: viser.GuiEvent) -> None:
            if not secrets.compare_digest(str(field.value).strip(), self.token):
                client.add_notification(
                    "Presenter token refused",
                    "not the token printed when the twin started (app.py serve --shared)",
                    color="red",
                    auto_close_seconds=8.0,
                )
                return
            with self._lock:
                self.presenter_id = client.client_id
                self._returning = None  # the seat went by the token
            field.value = ""
            self._tell_all("A new presenter", f"page {client.client_id} presents now")

    def _tell_all(self, title: str, body: str) -> None:
        """A notice to every page, and the roles shown anew."""
        for c in self.server.get_clients().values():
            with contextlib.suppress(Exception):  # a page that went meanwhile
                c.add_notification(title, body, color="blue", auto_close_seconds=6.0)
        self._show_roles()

    def _show_roles(self) -> None:
        with self._lock:
            roles = dict(self.roles)
        for cid, md in roles.items():
            with contextlib.suppress(Exception):  # a page that went meanwhile
                md.content = self._role_text(cid)

    def _role_text(self, client_id: int) -> str:
        if self.presenting(client_id):
            return "**You present**: the other pages watch what you do."
        return f"**You watch** {self.who()}'s twin (read-only)."

    def _leave(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.panels.pop(client.client_id, None)
            self.roles.pop(client.client_id, None)
            tab = self._tabs.pop(client.client_id, None)
            if self.presenter_id == client.client_id:
                # The first of the pages still here presents (or the next to come), until the
                # presenter's tab comes back within the grace.
                self.presenter_id = next(iter(self.panels), None)
                if tab is not None and self.rejoin_s > 0:
                    self._returning = (tab, time.monotonic() + self.rejoin_s)
        self._show_roles()

    def on_shadow(self, snap: Any) -> None:
        with self._lock:
            panels = list(self.panels.values())
        for p in panels:
            p.on_shadow(snap)

    def stop(self) -> None:
        self.session.stop()
