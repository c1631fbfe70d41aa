"""Serving the web twin: the viser server, scene, panel and simulation session, until stopped.

``app.py serve`` (and ``app.py`` with no command) ends here. One simulation thread owns pybullet;
the page only shows snapshots of it (design.md §14).
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "build_twin",
    "build_site",
    "serve",
    "serving_address_problem",
    "page_url",
    "CLOSED_CONNECTION",
]

CLOSED_CONNECTION = r"Queued a \w+ on a closed connection"
"""viser's warning for a message to a page that has left (ignored, see ``_viser_server``)."""


def build_twin(
    host: str,
    port: int,
    allow_origin: Sequence[str] = (),
    studies_root: Path | None = None,
    allow_no_origin: bool = False,
    shadow: Any = None,
) -> tuple[Any, Any]:
    """The viser server, scene, panel and simulation session of one twin whose panel every page
    shares (started): the benchmarks' and some tests' twin; ``app.py serve`` serves
    ``build_site``'s.

    allow_origin: host names or origins accepted besides the bound address (design.md §14);
    studies_root: the folder the page opens study results from (default: the working folder);
    allow_no_origin: accept websockets without an Origin header (local tools; refused else);
    shadow: a ``twin.shadow.runner.ShadowConfig``: the page's Shadow folder follows that stream
    (the session's ``shadow`` attribute is then the ``ShadowSession``, stopped with it).
    """
    # Imported here, not at the top: --help and bad options answer without loading viser.
    from planner.mandrels import builtin_mandrel
    from twin.model.cell import nominal_cell
    from twin.web.host import Host
    from twin.web.panel import Panel
    from twin.web.scene import CellScene
    from twin.web.session import Session, Settings

    cell = nominal_cell()
    server = _viser_server(host, port, allow_origin, allow_no_origin)
    settings = Settings()
    scene = CellScene(server, cell, builtin_mandrel(settings.scenario.mandrel, cell).mesh)
    panel = Panel(Host(server), cell, scene, settings.scenario, studies_root)
    session = Session(cell, panel.on_scene, panel.on_panel, settings)
    panel.bind(session)
    session.shadow = _shadow_session(shadow, panel.on_shadow, server.stop)
    if session.shadow is not None:
        panel.bind_shadow(session.shadow)
    session.start()
    return server, session


def _shadow_session(config: Any, on_snapshot: Any, undo: Any) -> Any:
    """The ``ShadowSession`` following config (None without one), its alarms in the server's
    log; ``undo`` (stopping what was started) runs if it cannot start, before the error goes on."""
    if config is None:
        return None
    from twin.shadow.runner import ShadowSession

    log = logging.getLogger("twin")
    try:
        return ShadowSession(
            config,
            on_snapshot=on_snapshot,
            on_alarm=lambda a: log.warning("shadow: %s", a.text()),
        )
    except BaseException:
        undo()
        raise


def _viser_server(host: str, port: int, allow_origin: Sequence[str], allow_no_origin: bool) -> Any:
    """The viser server, its guards on before anything is announced, its look and camera."""
    import viser

    from twin.web import viser_threads
    from twin.web.origin_guard import install_origin_guard
    from twin.web.page_tab import install_page_tab
    from twin.web.panel import CELL_VIEW

    viser_threads.install()
    # A snapshot on its way when a page leaves reaches that page's handles a moment too late;
    # viser drops it and says so each time: an expected race, not news for the server's log.
    warnings.filterwarnings("ignore", CLOSED_CONNECTION, UserWarning)

    server = viser.ViserServer(host=host, port=port, label="AFP twin", verbose=False)
    # Before anything is announced: refuse foreign origins and rebound host names.
    guard = install_origin_guard(server, allowed=allow_origin, allow_no_origin=allow_no_origin)
    # Each page names its tab (after the guard: every request is checked first), so that a
    # reloaded page can find its twin again.
    install_page_tab(guard.ws_server)
    # The share button would publish the cell through a public relay: off.
    server.gui.configure_theme(show_share_button=False, dark_mode=False, control_width="large")
    # The whole cell from the sensor bar's side, left of the panel (View has a button back to it).
    server.initial_camera.position, server.initial_camera.look_at = CELL_VIEW
    server.initial_camera.up = (0.0, 0.0, 1.0)
    return server


def default_visitors() -> int:
    """At most this many visitors' twins at once: two per core (measured on 2 cores with
    websocket visitors: 4 twins at real time each kept 1.00x, 8 fell to 0.64x;
    tests/bench/bench_visitors.py)."""
    return 2 * (os.cpu_count() or 1)


def build_site(
    host: str,
    port: int,
    allow_origin: Sequence[str] = (),
    studies_root: Path | None = None,
    allow_no_origin: bool = False,
    shadow: Any = None,
    shared: bool = False,
    max_visitors: int | None = None,
    idle_s: float = 900.0,
    rejoin_s: float | None = None,
) -> tuple[Any, Any]:
    """The server and its twins: one per visitor (``twin.web.visitors.Visitors``), or with
    ``shared`` one for every page with a presenter (``Presenter``). Its ``shadow`` attribute is
    the ``ShadowSession`` following ``shadow`` (a ``ShadowConfig``), or None. ``rejoin_s``: how
    long a visitor's twin waits for its reloaded page, or with ``shared`` how long a reloaded
    presenter's page takes its seat back (None: ``visitors.REJOIN_S``)."""
    from twin.model.cell import nominal_cell
    from twin.web.visitors import REJOIN_S, Presenter, Visitors

    cell = nominal_cell()
    server = _viser_server(host, port, allow_origin, allow_no_origin)
    site: Any
    if shared:
        site = Presenter(
            server, cell, studies_root, rejoin_s=REJOIN_S if rejoin_s is None else rejoin_s
        )
    else:
        site = Visitors(
            server,
            cell,
            studies_root,
            max_visitors or default_visitors(),
            idle_s=idle_s,
            rejoin_s=REJOIN_S if rejoin_s is None else rejoin_s,
        )
    site.shadow_session = _shadow_session(
        shadow, site.on_shadow, lambda: (site.stop(), server.stop())
    )
    site.shadow = site.shadow_session
    return server, site


def serving_address_problem(host: str, port: int) -> str:
    """Why the page cannot be served at --host/--port ('' when it can): a port outside
    [0, 65535], a host that is not an address of this machine, or a port already taken there.
    viser itself would try the next port on any bind failure: a foreign host made it count ports
    up to an overflow in its thread (the command hung), and a taken port moved the page to
    another one without a word."""
    if not 0 <= port <= 65535:
        return f"--port must be in [0, 65535] (0: any free port), got {port}"
    try:
        infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)
    except (OSError, UnicodeError) as e:
        return f"--host {host!r} is not an address or a known name ({e}); e.g. 127.0.0.1"
    family, kind, proto, _, address = infos[0]
    try:
        with socket.socket(family, kind, proto) as probe:
            probe.bind(address)
    except OSError as e:
        return (
            f"--host {host!r} is not an address of this machine ({e.strerror or e}); give one "
            "of its own, e.g. 127.0.0.1, or 0.0.0.0 for all"
        )
    if port:
        try:
            with socket.socket(family, kind, proto) as probe:
                probe.bind((address[0], port, *address[2:]))
        except OSError:
            return (
                f"--port {port} is taken on {host} (another twin or program listens there); "
                "give another port, or --port 0 for any free one"
            )
    return ""


def page_url(host: str, port: int) -> str:
    """The page's address as a browser takes it (an IPv6 address in brackets)."""
    shown = f"[{host}]" if ":" in host and not host.startswith("[") else host
    return f"http://{shown}:{port}"


def serve(
    host: str,
    port: int,
    allow_origin: Sequence[str] = (),
    stop: threading.Event | None = None,
    studies_root: Path | None = None,
    allow_no_origin: bool = False,
    shadow: Any = None,
    shared: bool = False,
    max_visitors: int | None = None,
    idle_s: float = 900.0,
    rejoin_s: float | None = None,
) -> None:
    """Run the web twin until interrupted (or until ``stop`` is set); ``allow_no_origin``:
    accept websockets without an Origin header; ``shadow``: follow a cell's stream; ``shared``:
    one twin with a presenter instead of one per visitor (see ``build_site``)."""
    log = logging.getLogger("twin")
    if not log.handlers:  # one line per event on stderr, e.g. a refused foreign origin
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("%(asctime)s %(name)s: %(message)s", "%H:%M:%S"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
    server, site = build_site(
        host,
        port,
        allow_origin,
        studies_root,
        allow_no_origin,
        shadow,
        shared,
        max_visitors,
        idle_s,
        rejoin_s,
    )
    print(f"AFP twin serving at {page_url(host, server.get_port())}", flush=True)
    if shared:
        print(
            f"one twin for every page (--shared): the first page presents; presenter token "
            f"{site.token}",
            flush=True,
        )
    else:
        again = (
            f"; a reloaded page finds its twin within {site.rejoin_s:g} s"
            if site.rejoin_s > 0
            else "; a reloaded page is a new visitor"
        )
        print(
            f"each page its own twin, at most {site.max_visitors} at once, ended after "
            f"{idle_s / 60:g} min without a command{again}",
            flush=True,
        )
    if site.shadow_session is not None:
        print(
            f"shadow: listening on {site.shadow_session.feed.address} for a cell's stream, "
            f"comparing with {shadow.source}",
            flush=True,
        )
    stop = stop or threading.Event()
    try:
        while not stop.is_set():
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        if site.shadow_session is not None:
            site.shadow_session.stop()
        site.stop()
        server.stop()
