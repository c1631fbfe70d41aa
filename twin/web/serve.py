"""Serving the web twin: the viser server, scene, panel and simulation session, until stopped.

``app.py serve`` (and ``app.py`` with no command) ends here. One simulation thread owns pybullet;
the page only shows snapshots of it (design.md §14).
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["build_twin", "serve", "serving_address_problem", "page_url"]


def build_twin(
    host: str,
    port: int,
    allow_origin: Sequence[str] = (),
    studies_root: Path | None = None,
    allow_no_origin: bool = False,
    shadow: Any = None,
) -> tuple[Any, Any]:
    """The viser server, scene, panel and simulation session of the web twin (started).

    allow_origin: host names or origins accepted besides the bound address (design.md §14);
    studies_root: the folder the page opens study results from (default: the working folder);
    allow_no_origin: accept websockets without an Origin header (local tools; refused else);
    shadow: a ``twin.shadow.runner.ShadowConfig``: the page's Shadow folder follows that stream
    (the session's ``shadow`` attribute is then the ``ShadowSession``, stopped with it).
    """
    # Imported here, not at the top: --help and bad options answer without loading viser.
    import viser

    from planner.mandrels import builtin_mandrel
    from twin.model.cell import nominal_cell
    from twin.web.origin_guard import install_origin_guard
    from twin.web.panel import CELL_VIEW, Panel
    from twin.web.scene import CellScene
    from twin.web.session import Session, Settings

    cell = nominal_cell()
    server = viser.ViserServer(host=host, port=port, label="AFP twin", verbose=False)
    # Before anything is announced: refuse foreign origins and rebound host names.
    install_origin_guard(server, allowed=allow_origin, allow_no_origin=allow_no_origin)
    # The share button would publish the cell through a public relay: off.
    server.gui.configure_theme(show_share_button=False, dark_mode=False, control_width="large")
    # The whole cell from the sensor bar's side, left of the panel (View has a button back to it).
    server.initial_camera.position, server.initial_camera.look_at = CELL_VIEW
    server.initial_camera.up = (0.0, 0.0, 1.0)
    settings = Settings()
    scene = CellScene(server, cell, builtin_mandrel(settings.scenario.mandrel, cell).mesh)
    panel = Panel(server, cell, scene, settings.scenario, studies_root)
    session = Session(cell, panel.on_scene, panel.on_panel, settings)
    panel.bind(session)
    session.shadow = None
    if shadow is not None:
        from twin.shadow.runner import ShadowSession

        log = logging.getLogger("twin")
        try:
            session.shadow = ShadowSession(
                shadow,
                on_snapshot=panel.on_shadow,
                on_alarm=lambda a: log.warning("shadow: %s", a.text()),
            )
        except BaseException:
            server.stop()
            raise
        panel.bind_shadow(session.shadow)
    session.start()
    return server, session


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
) -> None:
    """Run the web twin until interrupted (or until ``stop`` is set); ``allow_no_origin``:
    accept websockets without an Origin header; ``shadow``: follow a cell's stream (see
    ``build_twin``)."""
    log = logging.getLogger("twin")
    if not log.handlers:  # one line per event on stderr, e.g. a refused foreign origin
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("%(asctime)s %(name)s: %(message)s", "%H:%M:%S"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
    server, session = build_twin(host, port, allow_origin, studies_root, allow_no_origin, shadow)
    print(f"AFP twin serving at {page_url(host, server.get_port())}", flush=True)
    if session.shadow is not None:
        print(
            f"shadow: listening on {session.shadow.feed.address} for a cell's stream, comparing "
            f"with {shadow.source}",
            flush=True,
        )
    stop = stop or threading.Event()
    try:
        while not stop.is_set():
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        if session.shadow is not None:
            session.shadow.stop()
        session.stop()
        server.stop()
