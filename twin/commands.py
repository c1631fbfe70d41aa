"""The commands of ``app.py`` and ``afp-twin``: serve, run, plan, study, tune (design.md §12).

    app.py [serve] [--host H] [--port P] [--allow-origin O] [--allow-no-origin] [--studies-root DIR]
    app.py run  [SCENARIO.toml] --out DIR [scenario options]
    app.py plan [SCENARIO.toml] --out DIR [scenario options]
    app.py study FILE.toml --out DIR [--workers N | --scheduler ADDR] [--dashboard]
    app.py tune  FILE.toml --out DIR [--workers N | --scheduler ADDR] [--dashboard]
    app.py replay LOG [--scenario FILE.toml] --out DIR;  app.py identify LOG --out DIR
    app.py shadow [ADDRESS] --out DIR [--record FILE.mcap];  app.py serve --shadow [ADDRESS]
    app.py fake-cell LOG --to ADDRESS [--speed X] [--loss P] [--jitter-ms J]

With no command the page is served, as before. The flags of the first command line
(``--headless``, ``--plan-only``, ``--study FILE``, ``--tune FILE``) still work: they are read as
the command they stand for, with one line on stderr naming the new form. An option a command
would ignore is refused with one line that says which command takes it.

This module sits above every layer (it dispatches to the web twin, the headless run and the
study engine) and imports each only when its command runs, so ``--help`` and bad options answer
at once.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse

    from twin.run.plot_helper import Helper

__all__ = ["COMMANDS", "build_parser", "modern_argv", "plots_headless", "main", "exit_with"]

COMMANDS = {
    "serve": "serve the web twin (the default command)",
    "run": "run a scenario headless and write its report, CSVs and scenario.toml to --out",
    "plan": "plan a scenario's course offline and check its feasibility, into --out/plan.json",
    "study": "run a study file (a sweep of runs on Dask) into --out",
    "tune": "tune a method's gains as a tuning file says (Optuna trials) into --out",
    "replay": "replay a cell's log: its measured errors, and the twin driven by its commands",
    "identify": "identify a cell's base error, bar pose and latency from its log",
    "shadow": "follow a cell's live stream headless: the twin beside it, residuals and alarms",
    "fake-cell": "play a cell log over the network as a cell would (to try shadow mode)",
}
"""Each command and what it does."""

WEB_FLAGS = (
    "--shared",
    "--max-visitors",
    "--idle-minutes",
    "--rejoin-seconds",
    "--host",
    "--port",
    "--allow-origin",
    "--allow-no-origin",
    "--studies-root",
    "--shadow",
)
ENGINE_FLAGS = ("--workers", "--scheduler", "--dashboard")
_LEGACY = {"--headless": "run", "--plan-only": "plan", "--study": "study", "--tune": "tune"}


def _serve_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    p.add_argument(
        "--port", type=int, default=8080, help="port to serve on (default 8080; 0 = any free)"
    )
    p.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="HOST[:PORT]",
        help="also accept web requests for this host name or origin (a reverse proxy, a LAN name); "
        "by default only the bound address is served (repeatable)",
    )
    p.add_argument(
        "--allow-no-origin",
        action="store_true",
        help="accept websocket connections that carry no Origin header (local tools and scripts; "
        "browsers always send one): by default they are refused, as any program that reaches "
        "the port would otherwise read the twin's state and drive it",
    )
    p.add_argument(
        "--shared",
        action="store_true",
        help="one twin for every page: the first page (or one given the presenter token printed "
        "at start) presents, the others watch; by default each page gets its own twin",
    )
    p.add_argument(
        "--max-visitors",
        type=int,
        metavar="N",
        help="at most N visitors' twins at once, [1, 256] (default: two per core); a page over "
        "the limit is told the twin is full",
    )
    p.add_argument(
        "--idle-minutes",
        type=float,
        metavar="M",
        default=15.0,
        help="a visitor's twin ends after M minutes without a command from its page, "
        "[1, 1440] min (default 15)",
    )
    p.add_argument(
        "--rejoin-seconds",
        type=float,
        metavar="S",
        help="a visitor's page that is reloaded (or left and come back to in the same browser "
        "tab) within S seconds finds its twin as it left it; with --shared, the presenter's "
        "page presents again; [0, 3600] s (default 60; 0: a reload is a new visitor)",
    )
    p.add_argument(
        "--studies-root",
        metavar="DIR",
        help="the page's Studies folder opens results folders only under this folder, and says "
        "nothing about paths outside it (default: the folder the twin is started in)",
    )


def _engine_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=int,
        help="worker processes of the local Dask cluster, [1, 64] (default: one per core)",
    )
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="submit the runs to this running Dask scheduler instead of a local cluster",
    )
    p.add_argument(
        "--dashboard",
        action="store_true",
        help="serve the local Dask cluster's dashboard (at http://127.0.0.1:8787) meanwhile",
    )


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command (each with its own ``--help``)."""
    from twin.run.cli import CommandParser, add_scenario_options

    top = CommandParser(
        prog="app.py",
        description="Digital twin of a two-robot AFP cell (PBLF). Without a command it serves "
        "the web twin.",
    )
    sub = top.add_subparsers(dest="command", metavar="COMMAND", parser_class=CommandParser)
    for name, what in COMMANDS.items():
        p = sub.add_parser(name, help=what, description=what[0].upper() + what[1:] + ".")
        p.prog = f"app.py {name}"
        if name == "serve":
            _serve_options(p)
            from twin.shadow.cli import add_shadow_options

            add_shadow_options(p, serve=True)
        elif name == "shadow":
            from twin.shadow.cli import add_shadow_options

            add_shadow_options(p, serve=False)
            p.add_argument("--out", metavar="DIR", help="the folder for summary.json")
            p.add_argument(
                "--record",
                metavar="FILE.mcap",
                help="keep the session as a cell log with its residuals and alarms",
            )
            p.add_argument("--duration", metavar="S", help="end after this long [s], (0, 1e6] s")
            p.add_argument(
                "--end-when-silent",
                metavar="S",
                help="end once the stream has been silent this long [s], (0, 3600] s",
            )
        elif name == "fake-cell":
            from twin.shadow.cli import add_fake_cell_options

            add_fake_cell_options(p)
        elif name in ("run", "plan"):
            p.add_argument(
                "scenario",
                nargs="?",
                metavar="SCENARIO.toml",
                help="a scenario file (e.g. the scenario.toml a run wrote); options override it",
            )
            p.add_argument("--out", metavar="DIR", help="the folder for the report")
            if name == "run":
                p.add_argument(
                    "--record",
                    metavar="FILE.mcap",
                    help="also write each method's run as a cell log (MCAP; opens in Foxglove "
                    "and Rerun): FILE.mcap for one method, FILE_<method>.mcap for several",
                )
            add_scenario_options(p)
        elif name in ("replay", "identify"):
            p.add_argument("log", metavar="LOG", help="a cell log: FILE.mcap or the wide FILE.csv")
            p.add_argument("--out", metavar="DIR", help="the folder for the results")
            if name == "replay":
                p.add_argument(
                    "--scenario",
                    metavar="FILE.toml",
                    help="the cell to replay against (e.g. identify's identified.toml); "
                    "default: the nominal cell",
                )
                p.add_argument(
                    "--baseline",
                    metavar="LOG2",
                    help="a second log of the same course: the reductions against it",
                )
                p.add_argument(
                    "--part-mm",
                    metavar="MM",
                    type=float,
                    help="the head's residual beyond which the twin and the cell part [mm], in "
                    "(0, 1000] (default 1)",
                )
        else:
            p.add_argument("file", metavar="FILE.toml", help=f"the {name} file")
            p.add_argument("--out", metavar="DIR", help="the folder for the results")
            _engine_options(p)
    return top


def modern_argv(argv: Sequence[str]) -> tuple[list[str], str]:
    """The command line in today's form, and a note naming that form when it was written in the
    first one's flags ('' otherwise); ``ValueError`` for both --study and --tune."""
    words = list(argv)
    if words and (words[0] in COMMANDS or words[0] in ("-h", "--help")):
        return words, ""
    legacy = [w for w in words if w.split("=", 1)[0] in _LEGACY]
    if not legacy:
        return ["serve", *words], ""
    flags = {w.split("=", 1)[0] for w in legacy}
    if {"--study", "--tune"} <= flags:
        raise ValueError("give --study or --tune, not both")
    command = next((_LEGACY[f] for f in ("--study", "--tune") if f in flags), None)
    rest: list[str] = []
    first = ""
    i = 0
    while i < len(words):
        w = words[i]
        key = w.split("=", 1)[0]
        if command in ("study", "tune") and key == f"--{command}":
            if "=" in w:
                first = w.split("=", 1)[1]
            elif i + 1 < len(words):
                first = words[i + 1]
                i += 1
        elif key in ("--headless", "--plan-only") and command is None:
            pass
        else:
            rest.append(w)
        i += 1
    if command is None:
        command = "plan" if "--plan-only" in flags else "run"
        new = [command, *rest]
    else:
        new = [command, first, *rest] if first else [command, *rest]
        # --headless or --plan-only beside a study: refused by the study's own parser.
    old = " ".join(sorted(flags))
    note = f"note: {old} is now `app.py {command}` (`app.py {command} --help`); the old form still works"
    return new, note


def plots_headless(argv: Sequence[str]) -> bool:
    """Whether the command line asks, as written, for a headless run that draws errors.png (a
    guess from the words alone, before any option is parsed: a wrong guess only starts, or does
    not start, the plot's helper process early)."""
    words = set(argv)
    if words & {"-h", "--help"}:
        return False
    if argv and argv[0] == "run":
        return True
    return "--headless" in words and not words & {"--study", "--tune", "--plan-only"}


def _leftovers(command: str, extra: list[str]) -> str:
    """The message for options a command does not take ('' when there are none)."""
    if not extra:
        return ""
    from twin.run.options import options

    flags = [w.split("=", 1)[0] for w in extra if w.startswith("-")] or extra
    scenario = {o.flag for o in options()} | {"--out"}
    names = ", ".join(dict.fromkeys(flags))
    if command == "serve":
        if set(flags) & scenario:
            return (
                f"{names}: the web twin takes only --host, --port, --allow-origin, "
                "--allow-no-origin, --studies-root and the --shadow options; the page sets its "
                "scenario in its own "
                "folders (scenario "
                "options are for `app.py run --out DIR`, or a study file's [base])"
            )
        return f"{names}: not an option of the web twin (see app.py serve --help)"
    if command in ("run", "plan"):
        if set(flags) & set(WEB_FLAGS):
            return f"{names}: options of the web twin (app.py serve), with nothing to do in a {command}"
        if set(flags) & set(ENGINE_FLAGS):
            return (
                f"{names}: options of a study or a tuning's Dask engine, with nothing to do in "
                f"a {command} (which runs its methods in its own processes); leave them out, "
                "or run a study file with `app.py study`"
            )
        return f"{names}: not an option of `app.py {command}` (see app.py {command} --help)"
    what = "study" if command == "study" else "tuning"
    if set(flags) & (scenario - {"--out"}) or set(flags) & {"--headless", "--plan-only"}:
        return (
            f"{names}: a {what}'s runs take their options from the file's [base] and [grid]; "
            "move them there"
        )
    if set(flags) & set(WEB_FLAGS):
        return f"{names}: options of the web twin (app.py serve), with nothing to do in a {what}"
    return f"{names}: not an option of `app.py {command}` (see app.py {command} --help)"


def main(argv: Sequence[str] | None = None, helper: Helper | None = None) -> int:
    """Run the command a command line names; its exit code (0 ok, 2 bad input, 1 a bug; a
    study's 3 when every run failed, 130 after Ctrl-C). helper: errors.png's helper process,
    started before this module's imports when the words asked for a plotting run."""
    try:
        words, note = modern_argv(sys.argv[1:] if argv is None else argv)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if note:
        print(note, file=sys.stderr)
    from twin.run.cli import join_negative_values
    from twin.run.options import options

    words = join_negative_values(words, {o.flag for o in options()})
    parser = build_parser()
    args, extra = parser.parse_known_args(words)
    if args.command is None:  # `app.py --help` exits inside; an empty command line serves
        args, extra = parser.parse_known_args(["serve", *words])
    problem = _leftovers(args.command, extra)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    if args.command == "serve":
        return _serve(args)
    if args.command in ("shadow", "fake-cell"):
        from twin.shadow.cli import fake_cell_main, shadow_main

        return shadow_main(args) if args.command == "shadow" else fake_cell_main(args)
    if args.command in ("replay", "identify"):
        from twin.replay.cli import identify_main, replay_main

        return replay_main(args) if args.command == "replay" else identify_main(args)
    if args.command in ("study", "tune"):
        from twin.study.cli import main as study_main
        from twin.study.cli import tune_main

        return study_main(args) if args.command == "study" else tune_main(args)
    from twin.run.cli import plan_main, run_main

    global _ENDED_HEADLESS
    code = run_main(args, helper) if args.command == "run" else plan_main(args)
    _ENDED_HEADLESS = True
    return code


def _serve(args: argparse.Namespace) -> int:
    from twin.model.errors import TwinError
    from twin.web.origin_guard import parse_allowed
    from twin.web.serve import serve, serving_address_problem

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
    where = serving_address_problem(args.host, args.port)
    if where:
        print(f"error: {where}", file=sys.stderr)
        return 2
    if args.max_visitors is not None and not 1 <= args.max_visitors <= 256:
        print(
            f"error: --max-visitors must be in [1, 256], got {args.max_visitors}", file=sys.stderr
        )
        return 2
    if not (math.isfinite(args.idle_minutes) and 1 <= args.idle_minutes <= 1440):
        print(
            f"error: --idle-minutes must be in [1, 1440] min, got {args.idle_minutes}",
            file=sys.stderr,
        )
        return 2
    if args.rejoin_seconds is not None and not (
        math.isfinite(args.rejoin_seconds) and 0 <= args.rejoin_seconds <= 3600
    ):
        print(
            f"error: --rejoin-seconds must be in [0, 3600] s, got {args.rejoin_seconds}",
            file=sys.stderr,
        )
        return 2
    if args.shared and args.max_visitors is not None:
        print(
            "error: --max-visitors limits the visitors' own twins; with --shared every page "
            "watches the one twin: leave one of them out",
            file=sys.stderr,
        )
        return 2
    shadow = None
    try:
        if args.shadow is not None:
            from twin.shadow.cli import shadow_config

            shadow = shadow_config(args, args.shadow)
        elif (
            any(
                getattr(args, k) is not None
                for k in vars(args)
                if k.startswith(("alarm_", "shadow_"))
            )
            or args.identified
        ):
            raise TwinError(
                "the shadow options need --shadow [ADDRESS] (where the cell's stream comes)"
            )
        serve(
            args.host,
            args.port,
            args.allow_origin,
            studies_root=root,
            allow_no_origin=args.allow_no_origin,
            shadow=shadow,
            shared=args.shared,
            max_visitors=args.max_visitors,
            idle_s=60.0 * args.idle_minutes,
            rejoin_s=args.rejoin_seconds,
        )
    except TwinError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


_ENDED_HEADLESS = False
"""Set when ``main`` has ended a headless run: everything it writes is written and closed, its
helper and worker processes are gone."""


def exit_with(code: int) -> None:
    """Leave the process with code. After a headless run, without the interpreter's teardown
    of every module and object (0.035 s of a 1.2 s run, which changes nothing it wrote)."""
    if _ENDED_HEADLESS:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def console(argv: Sequence[str] | None = None) -> None:
    """The ``afp-twin`` console script: ``main`` with the early plot helper, then leave."""
    words = list(sys.argv[1:] if argv is None else argv)
    helper = None
    if plots_headless(words):
        from twin.run.plot_helper import start_helper

        helper = start_helper(fork_only=True)
    try:
        code = main(words, helper)
    finally:
        if helper is not None:
            helper.stop()
    exit_with(code)
