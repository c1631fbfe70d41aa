"""The headless commands, ``run`` and ``plan``: options and a scenario file -> ``Scenario`` ->
run (or plan only) -> report; and the parser every command of ``app.py`` shares.

``python app.py run [SCENARIO.toml] --out DIR [options]`` runs without a UI and writes a report
with the scenario.toml that repeats it; ``plan`` writes DIR/plan.json (OTP and the feasibility
findings) and stops there. The options come from the table of ``twin.run.options`` (one argparse
option per entry, grouped as the page's folders are); their ranges, the exit codes and the files
are the headless contract of design.md §12:

* exit 0: success;
* exit 2: bad input: one ``error:`` line on stderr naming the option (or file, line, column,
  field), its range or the fix, and the value given; no traceback;
* exit 1: an internal failure (a bug).

This module is a thin face: it translates options into a scenario and library errors into option
names; the work is done by ``twin.run.build``, ``twin.run.experiment`` and ``twin.run.report``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from planner.feasibility import FeasibilityConfig, check_feasibility
from planner.mandrels import BUILTIN_MANDRELS
from twin.control.registry import METHOD_KEYS, METHODS
from twin.model.cell import nominal_cell
from twin.model.errors import CourseError, ScenarioError, TwinError
from twin.run.build import Prepared
from twin.run.course import load_course, plan_course
from twin.run.error_plot import ErrorPlotter
from twin.run.experiment import processes_for
from twin.run.loop_stability import scenario_stability, stability_warning
from twin.run.option import GROUPS
from twin.run.options import options, scenario_from_values, spelled
from twin.run.plot_helper import Helper
from twin.run.ply import prepare_ply, run_ply
from twin.run.recording import record_paths
from twin.run.report import (
    index_surfaces_meanwhile,
    plan_document,
    results_table,
    write_report,
)
from twin.run.scenario import Scenario
from twin.run.scenario_file import ScenarioFileError, load_scenario_file, scenario_toml

__all__ = [
    "CommandParser",
    "add_scenario_options",
    "given_values",
    "scenario_from_args",
    "option_message",
    "join_negative_values",
    "run_main",
    "plan_main",
    "refuse_file_as_out",
    "SCENARIO_FILE",
]

SCENARIO_FILE = "scenario.toml"
"""What a run writes beside its results: the scenario file that repeats it."""


class _Once(argparse.Action):
    """An option's value, refused when the option comes a second time (argparse would keep the
    last one without a word)."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        given = parser.given if isinstance(parser, CommandParser) else set()
        if self.dest in given:
            parser.error(f"{option_string} is given twice; give it once")
        given.add(self.dest)
        setattr(namespace, self.dest, values)


class CommandParser(argparse.ArgumentParser):
    """argparse with one-line errors ('error: ...' on stderr and exit 2, no usage dump), each
    option with a value at most once."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.register("action", None, _Once)  # the default action: store, once
        self.register("action", "store", _Once)
        self.given: set[str] = set()
        """The options with a value this parse has met (their dests)."""

    def parse_known_args(  # type: ignore[override]
        self, args: Any = None, namespace: Any = None
    ) -> tuple[argparse.Namespace, list[str]]:
        self.given = set()
        return super().parse_known_args(args, namespace)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def _help(opt: Any) -> str:
    rng = opt.range_text()
    unit = f" [{opt.unit}]" if opt.unit else ""
    text = f"{opt.help}; {rng}" if rng else f"{opt.help}{unit}"
    return text.replace("%", "%%")  # argparse formats help texts with %


def add_scenario_options(p: argparse.ArgumentParser) -> None:
    """One option per entry of the option table, in groups as the page's folders are."""
    groups = {g: p.add_argument_group(f"{title.lower()} options") for g, title in GROUPS.items()}
    for opt in options():
        metavar = opt.metavar or (
            "{" + ",".join(opt.choices()) + "}"
            if opt.kind == "choice" and opt.choices is not None
            else (
                opt.unit.strip("-").upper().replace("/", "_")
                or ("N" if opt.kind == "integer" else "X")
            )
        )
        groups.get(opt.group, p).add_argument(
            opt.flag, dest=opt.name, default=None, metavar=metavar, help=_help(opt)
        )


def given_values(args: argparse.Namespace) -> dict[str, str]:
    """The scenario options the command line gave, by name, as typed."""
    return {
        o.name: getattr(args, o.name) for o in options() if getattr(args, o.name, None) is not None
    }


_NEGATIVE = re.compile(r"^-(\d|\.\d)")


def join_negative_values(argv: Sequence[str], flags: set[str]) -> list[str]:
    """``--calib-error -20,20,0`` as ``--calib-error=-20,20,0``: argparse takes a value that
    starts with a dash for an option of its own, unless it is one plain negative number."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        word = argv[i]
        if word in flags and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{word}={argv[i + 1]}")
            i += 2
            continue
        out.append(word)
        i += 1
    return out


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario a command line describes: its scenario file (if it names one), then the
    options over it; ``ScenarioError`` naming the option or the file's key."""
    file_values: dict[str, Any] = {}
    if getattr(args, "scenario", None):
        file_values = load_scenario_file(args.scenario).values
    given = given_values(args)
    try:
        return scenario_from_values(file_values | given)
    except ScenarioError as e:
        if e.field in file_values and e.field not in given:
            raise ScenarioFileError(f"{args.scenario}, key {e.field}: {e}") from None
        raise


def _refuse_units_without_file(given: dict[str, str], sc: Scenario) -> None:
    """--mandrel-units without a mandrel file to apply it to (a study's grid may mix built-in
    and file mandrels under one unit, so a study's points are not refused)."""
    if "mandrel_units" in given and sc.mandrel in (*BUILTIN_MANDRELS, "", "none"):
        what = (
            f"the built-in mandrel {sc.mandrel}" if sc.mandrel in BUILTIN_MANDRELS else "no mandrel"
        )
        raise ScenarioError(
            "mandrel_units",
            f"mandrel_units is the length unit of a mandrel file, and {what} has no unit to "
            "set: leave the option out, or give --mandrel PATH",
        )


def option_message(e: ScenarioError) -> str:
    """A scenario error in the command line's words (the option instead of the field)."""
    return spelled(e, lambda o: o.flag)


def _warn(lines: tuple[str, ...]) -> None:
    for w in lines:
        print(f"warning: {w}", file=sys.stderr)


def _plan_only(sc: Scenario, out: Path) -> int:
    """OTP + feasibility; writes out/plan.json; prints a one-paragraph summary."""
    cell = nominal_cell()
    shown_at: dict[str, int] = {}

    def progress(stage: str, f: float) -> None:
        """Each stage's progress in tenths on stderr: a long course plans for a minute."""
        tenth = int(f * 10)
        if tenth > shown_at.get(stage, -1):
            shown_at[stage] = tenth
            print(f"  planning: {stage} {tenth * 10} %", file=sys.stderr, flush=True)

    planned = plan_course(cell, load_course(sc, cell), preview=True, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(plan_document(planned), indent=1))
    _warn(planned.warnings)
    report = planned.report
    assert report is not None
    ff = report.first_failure
    verdict = "feasible"
    if ff is not None:
        verdict = f"NOT feasible: first failure at sample {ff.k} (t = {ff.t:.2f} s), {ff.kind}: {ff.detail}"
    print(
        f"{planned.description}: {len(planned.trajectory)} samples, {verdict}; "
        f"{len(report.findings)} finding(s); wrote {out / 'plan.json'}"
    )
    return 0


def print_progress(method: str, done: int, total: int) -> None:
    """Progress of a run on stderr (module level: sent to the worker processes)."""
    print(f"  {method}: {done}/{total} samples ({100 * done / total:.0f} %)", file=sys.stderr)


def _run(sc: Scenario, out: Path, helper: Helper | None = None, record: Path | None = None) -> int:
    """The headless run: prepare, run every method, write the report, print the table (helper:
    errors.png's helper process, if the command started one; record: write each method's run as
    a cell log, ``twin.run.recording``)."""
    t0 = time.perf_counter()
    with ErrorPlotter(processes_busy=processes_for(len(sc.methods)), helper=helper) as plotter:
        summary, n_csv = _run_and_report(sc, out, plotter, record)
    print(results_table(summary))
    logs = ""
    if record is not None:
        names = [p.name for p in record_paths(record, sc.methods).values()]
        logs = f", the cell log(s) {', '.join(names)} beside {record.parent}"
    print(
        f"wrote {out / 'summary.json'}, {n_csv} CSV file(s) and errors.png{logs} "
        f"in {time.perf_counter() - t0:.1f} s"
    )
    stale = [f"{m}.csv" for m in METHOD_KEYS if m not in sc.methods and (out / f"{m}.csv").exists()]
    if stale:
        _warn(
            (
                f"{out} also holds {', '.join(stale)} of an earlier run, not of this one "
                "(summary.json names the methods of this run); give a new --out to keep runs "
                "apart",
            )
        )
    return 0


HEADLESS_CHECK_EVERY = 10
"""A headless run checks its plan's feasibility at every this many samples (the full preview,
--plan-only, checks them all): 0.17 s for the semicircle on the D-prism instead of 1.05 s."""


def _coarse_feasibility(prep: Prepared) -> tuple[str, ...]:
    """The warning for a plan that the nominal cell cannot follow (a head that digs into the
    part, an arm out of reach), from a check of every ``HEADLESS_CHECK_EVERY``-th sample: the
    run is made all the same, as the page's Run is after its warning, but not without a word."""
    pc = prep.planned
    mesh = pc.mandrel.mesh if pc.mandrel else None
    report = check_feasibility(
        prep.nominal,
        pc.trajectory,
        pc.plan,
        mesh,
        FeasibilityConfig(every=HEADLESS_CHECK_EVERY),
        arm=pc.arm,  # the planning's arm path, of every sample
    )
    ff = report.first_failure_before(prep.course_samples)  # in the part that runs
    if ff is None:
        return ()
    return (
        f"the plan is NOT feasible: at t = {ff.t:.2f} s, {ff.kind.value}: {ff.detail} (every "
        f"{HEADLESS_CHECK_EVERY}th sample checked; --plan-only writes the whole preview): the "
        "numbers below are of a course the cell cannot lay",
    )


def _run_and_report(
    sc: Scenario, out: Path, plotter: ErrorPlotter, record: Path | None = None
) -> tuple[dict[str, Any], int]:
    """Prepare, run every method and write the report; the summary and the CSV count."""
    preps = prepare_ply(sc)
    prep = preps[0]
    _warn(prep.planned.warnings)
    for i, p in enumerate(preps[1:], start=2):
        _warn(tuple(f"ply course {i}: {w}" for w in p.planned.warnings))
    print(
        f"running {', '.join(sc.methods)} on {prep.planned.description} "
        f"({prep.course_samples} course samples)",
        file=sys.stderr,
        flush=True,
    )
    index = index_surfaces_meanwhile(preps)  # the placement's, ready by the report
    runs = run_ply(preps, progress=print_progress, record=record)
    if index is not None:
        index.join()
    more = list(zip(preps[1:], runs[1:], strict=True))
    summary = write_report(out, prep, runs[0], more, plotter=plotter)
    # The plan's feasibility and the loops' stability change nothing of the run: they are
    # checked while the helper process draws errors.png (0.1 s that were the run's start-up)
    # and said just above the table whose numbers they qualify.
    _warn(_coarse_feasibility(prep))
    checks = scenario_stability(sc, prep.nominal)
    _warn(
        tuple(
            w
            for m, d in checks.items()
            if (
                w := stability_warning(
                    METHODS[m].label, d, sc.timing.latency_ms, sc.assumed_latency_ms
                )
            )
            is not None
        )
    )
    return summary, sum(len(r) for r in runs)


def refuse_file_as_out(given: str) -> Path:
    """--out as a path, refused when it is a file (a headless run's, a study's or a tuning's)."""
    out = Path(given)
    if out.exists() and not out.is_dir():
        raise ScenarioError(
            "out", f"--out {given}: is a file; give a folder (it is made if it does not exist)"
        )
    return out


def _out_folder(given: str) -> Path:
    """--out as a folder that exists and takes files, made and tried now (before any planning
    or running, so that a folder that cannot be written is said at once, by the option's name)."""
    out = refuse_file_as_out(given)
    probe = out / ".afp-twin-write-test"
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ScenarioError(
            "out", f"--out {given}: cannot write there ({e.strerror}); give a folder you can write"
        ) from None
    return out


def _headless(args: argparse.Namespace, body: Any, command: str) -> int:
    """A headless command's body with its bad input said in one line (exit 2)."""
    try:
        if not getattr(args, "out", None):
            raise ScenarioError("out", f"{command} needs --out DIR (the folder for the report)")
        sc = scenario_from_args(args)
        _refuse_units_without_file(given_values(args), sc)
        out = _out_folder(args.out)
        (out / SCENARIO_FILE).write_text(scenario_toml(sc), encoding="utf-8")
        return int(body(sc, out))
    except ScenarioError as e:
        print(f"error: {option_message(e)}", file=sys.stderr)
    except CourseError as e:
        print(f"error: {e} (run `app.py plan` with the same options to see it)", file=sys.stderr)
    except TwinError as e:
        print(f"error: {e}", file=sys.stderr)
    except OSError as e:
        print(f"error: {e.filename or ''}: {e.strerror}", file=sys.stderr)
    except KeyboardInterrupt:
        print("interrupted: the report is written only at the end of a run", file=sys.stderr)
        return 130
    return 2


def run_main(args: argparse.Namespace, helper: Helper | None = None) -> int:
    """``app.py run``: the run the parsed options describe (helper: errors.png's helper process,
    which the command started before it imported this module and stops after)."""
    record = _record_path(getattr(args, "record", None))
    return _headless(args, lambda sc, out: _run(sc, out, helper, record), "run")


def _record_path(given: str | None) -> Path | None:
    """--record FILE.mcap, checked before anything runs (its folder made and writable)."""
    if given is None:
        return None
    p = Path(given).expanduser()
    if p.suffix.lower() != ".mcap":
        raise SystemExit(
            f"error: --record {given}: a recording is an MCAP file; give a name ending in .mcap"
        )
    if p.is_dir():
        raise SystemExit(f"error: --record {given}: is a folder; give a file name (FILE.mcap)")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        probe = p.parent / ".afp-twin-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise SystemExit(f"error: --record {given}: cannot write there ({e.strerror})") from None
    return p


def plan_main(args: argparse.Namespace) -> int:
    """``app.py plan``: the offline plan and its feasibility only."""
    return _headless(args, _plan_only, "plan")
