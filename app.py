"""The AFP cell digital twin: ``python app.py`` serves the web twin at http://127.0.0.1:8080.

One simulation thread owns pybullet; the viser page only shows snapshots of it.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from twin.model.errors import TwinError

if TYPE_CHECKING:
    from twin.run.plot_helper import Helper


def build_twin(
    host: str, port: int, allow_origin: Sequence[str] = (), studies_root: Path | None = None
) -> tuple[Any, Any]:
    """The viser server, scene, panel and simulation session of the web twin (started).

    allow_origin: host names or origins accepted besides the bound address (design.md §14);
    studies_root: the folder the page opens study results from (default: the working folder).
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
    install_origin_guard(server, allowed=allow_origin)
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
    session.start()
    return server, session


def _serving_address_problem(host: str, port: int) -> str:
    """Why the page cannot be served at --host/--port ('' when it can): a port outside
    [0, 65535], or a host that is not an address of this machine. viser itself would try the
    next port on any bind failure, so a foreign host made it count ports up to an overflow
    in its thread, and the command hung."""
    import socket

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
    return ""


def serve(
    host: str,
    port: int,
    allow_origin: Sequence[str] = (),
    stop: threading.Event | None = None,
    studies_root: Path | None = None,
) -> None:
    """Run the web twin until interrupted (or until ``stop`` is set)."""
    log = logging.getLogger("twin")
    if not log.handlers:  # one line per event on stderr, e.g. a refused foreign origin
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("%(asctime)s %(name)s: %(message)s", "%H:%M:%S"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
    server, session = build_twin(host, port, allow_origin, studies_root)
    print(f"AFP twin serving at http://{host}:{server.get_port()}", flush=True)
    stop = stop or threading.Event()
    try:
        while not stop.is_set():
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        session.stop()
        server.stop()


WEB_OPTIONS = frozenset({"host", "port", "allow_origin", "studies_root"})
"""The options of the web twin itself; any other on its command line would be ignored, so it is
refused."""


ENGINE_OPTIONS = frozenset({"workers", "scheduler", "dashboard"})
"""The options of a study's or a tuning's engine; a headless run would ignore them."""


def _plots_headless(argv: Sequence[str]) -> bool:
    """Whether the command line asks, as written, for a headless run that draws errors.png (a
    guess from the words alone, before any option is parsed: a wrong guess only starts, or does
    not start, the plot's helper process early)."""
    words = set(argv)
    return "--headless" in words and not words & {
        "--study",
        "--tune",
        "--plan-only",
        "-h",
        "--help",
    }


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit code (0 ok, 2 bad input, 1 internal failure)."""
    argv = sys.argv[1:] if argv is None else argv
    helper = None
    if _plots_headless(argv):
        # Before the run's imports: forked now, the helper shares nothing but the interpreter and
        # has matplotlib loaded by the time the run needs it (twin/run/plot_helper.py).
        from twin.run.plot_helper import start_helper

        helper = start_helper(fork_only=True)
    try:
        return _main(argv, helper)
    finally:
        if helper is not None:
            helper.stop()  # done with, or never used (a bad option, an error)


def _main(argv: list[str], helper: Helper | None) -> int:
    from twin.run.cli import build_parser, options_set
    from twin.run.cli import main as headless_main

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.study or args.tune or args.headless:
        web = options_set(args, parser, sorted(WEB_OPTIONS))
        if web:
            mode = "--study" if args.study else "--tune" if args.tune else "--headless"
            print(
                f"error: {', '.join(web)}: options of the web twin, with nothing to do in a "
                f"{mode} run; leave them out (or leave out {mode} to serve the page)",
                file=sys.stderr,
            )
            return 2
    if args.headless and not (args.study or args.tune):
        engine = options_set(args, parser, sorted(ENGINE_OPTIONS))
        if engine:
            print(
                f"error: {', '.join(engine)}: options of a study or a tuning's Dask engine, with "
                "nothing to do in a --headless run (which runs its methods in its own processes); "
                "leave them out, or run a study file with --study",
                file=sys.stderr,
            )
            return 2
    if args.study or args.tune:
        from twin.study.cli import main as study_main
        from twin.study.cli import tune_main

        return tune_main(args) if args.tune else study_main(args)
    if args.headless:
        code = headless_main(argv, helper)
        global _ENDED_HEADLESS
        _ENDED_HEADLESS = True
        return code
    beside = options_set(args, parser, [k for k in vars(args) if k not in WEB_OPTIONS])
    if beside:
        print(
            f"error: {', '.join(beside)}: the web twin takes only --host, --port, "
            "--allow-origin and --studies-root; the page sets its scenario in its own folders "
            "(these options are for a headless run, with --headless --out DIR, or a study "
            "file's [base])",
            file=sys.stderr,
        )
        return 2
    from twin.web.origin_guard import parse_allowed

    try:
        parse_allowed(args.allow_origin)
    except ValueError as e:
        print(f"error: --allow-origin: {e}", file=sys.stderr)
        return 2
    root = None
    if args.studies_root is not None:
        root = Path(args.studies_root).expanduser()
        if not root.is_dir():
            print(
                f"error: --studies-root: {args.studies_root} is not a folder on this machine; "
                "give the folder that holds the studies' results folders",
                file=sys.stderr,
            )
            return 2
    where = _serving_address_problem(args.host, args.port)
    if where:
        print(f"error: {where}", file=sys.stderr)
        return 2
    try:
        serve(args.host, args.port, args.allow_origin, studies_root=root)
    except TwinError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


_ENDED_HEADLESS = False
"""Set when ``main`` has ended a headless run: everything it writes is written and closed, its
helper and worker processes are gone."""


def _exit(code: int) -> None:
    """Leave the process with code. After a headless run, without the interpreter's teardown
    of every module and object (0.035 s of a 1.2 s run, which changes nothing it wrote)."""
    if _ENDED_HEADLESS:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    _exit(main())
