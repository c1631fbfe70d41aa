"""The command line: options -> ``Scenario`` -> run (or plan only) -> report, and its exit codes.

``python app.py --headless --out DIR [options]`` runs without a UI and writes a report; with
``--plan-only`` it writes DIR/plan.json (OTP and the feasibility findings) and stops there. The
options, their ranges, the exit codes and the files are the headless contract of design.md §12:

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
import math
import sys
import time
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any, NoReturn

from planner.courses import BUILTIN_TRAJECTORIES
from planner.feasibility import FeasibilityConfig, check_feasibility
from planner.mandrels import BUILTIN_MANDRELS
from twin.control.gains import GAIN_PRESETS
from twin.control.gains_file import gains_option
from twin.control.registry import METHOD_KEYS, METHODS
from twin.model.cell import nominal_cell
from twin.model.control_interval import JOINT_MOTIONS
from twin.model.errors import CourseError, RangeError, ScenarioError, TwinError, shown
from twin.model.ranges import NumberRange
from twin.model.timing import (
    ACCEL_RANGE,
    LATENCY_MS_RANGE,
    PHYSICS_STEP_MS,
    TAU_RANGE_S,
    TIMING_PROFILES,
    TRANSPORT_MS_RANGE,
    DriveResponse,
    TimingProfile,
    timing_profile,
)
from twin.model.tow import TowSpec, tow_range
from twin.run.build import Prepared
from twin.run.course import load_course, plan_course
from twin.run.error_plot import ErrorPlotter
from twin.run.experiment import processes_for
from twin.run.loop_stability import scenario_stability, stability_warning
from twin.run.plot_helper import Helper
from twin.run.ply import prepare_ply, run_ply
from twin.run.report import (
    index_surfaces_meanwhile,
    plan_document,
    results_table,
    write_report,
)
from twin.run.scenario import (
    CALIB_AXES,
    MANDREL_UNITS,
    PLY_RANGE,
    PRESETS,
    Scenario,
    field_range,
)

__all__ = ["build_parser", "options_set", "scenario_from_args", "option_message", "main"]

TOW_OPTIONS = (
    "tow_width_mm",
    "roller_width_mm",
    "compaction_stroke_mm",
    "lateral_tol_mm",
    "fiber_angle_tol_deg",
    "tilt_tol_deg",
    "gap_tol_mm",
    "overlap_tol_mm",
)
"""TowSpec fields with an option each: --tow-width MM, ..., --fiber-angle-tol DEG."""

FIELD_OPTIONS = {
    "preset": "--preset",
    "trajectory": "--trajectory",
    "mandrel": "--mandrel",
    "mandrel_units": "--mandrel-units",
    "methods": "--methods",
    "calib_error_mm_deg": "--calib-error",
    **{a: "--calib-error" for a in CALIB_AXES},
    "arm_error_mm": "--arm-error",
    "noise_scale": "--noise-scale",
    "latency": "--latency",
    "latency_ms": "--latency-ms",
    "transport_ms": "--transport-ms",
    "arm_tau_ms": "--arm-tau-ms",
    "crank_tau_ms": "--crank-tau-ms",
    "stage_tau_ms": "--stage-tau-ms",
    "accel_max": "--accel-scale",
    "timing": "--timing",
    "controller_latency_ms": "--controller-latency-ms",
    "speed_mm_s": "--speed",
    "dropout": "--dropout",
    "seed": "--seed",
    "gains": "--gains",
    "duration_s": "--duration",
    "joint_motion": "--joint-motion",
    "ply": "--ply",
    "tow": "--tow-width",
    **{f"{name}": f"--{name.rsplit('_', 1)[0].replace('_', '-')}" for name in TOW_OPTIONS},
}
"""Scenario field -> the option that sets it."""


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
        given = parser.given if isinstance(parser, _Parser) else set()
        if self.dest in given:
            parser.error(f"{option_string} is given twice; give it once")
        given.add(self.dest)
        setattr(namespace, self.dest, values)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: 'error: ...' on stderr and exit 2, no usage dump; an
    option with a value may come once."""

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
        self.exit(2, f"error: {message} (see python app.py --help)\n")


def _ranged_help(text: str, field: str) -> str:
    return f"{text}, {field_range(field).text()}"


def options_set(
    args: argparse.Namespace, parser: argparse.ArgumentParser, keys: Iterable[str] | None = None
) -> list[str]:
    """The options the command line set (their value is not the parser's default), as
    ``--long-name``s, among keys (default: all). The one rule for refusing options that a mode
    would ignore (the web twin's, a study's and a tuning's)."""
    names = vars(args) if keys is None else keys
    return [
        f"--{k.replace('_', '-')}" for k in names if getattr(args, k, None) != parser.get_default(k)
    ]


def build_parser() -> argparse.ArgumentParser:
    """The options of the web twin and of the headless mode (design.md §12)."""
    p = _Parser(prog="app.py", description="Digital twin of a two-robot AFP cell (PBLF).")
    p.add_argument(
        "--host", default="127.0.0.1", help="address of the web twin (default 127.0.0.1)"
    )
    p.add_argument(
        "--port", type=int, default=8080, help="port of the web twin (default 8080; 0 = any free)"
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
        "--studies-root",
        metavar="DIR",
        help="the page's Studies folder opens results folders only under this folder, and says "
        "nothing about paths outside it (default: the folder the twin is started in)",
    )
    p.add_argument(
        "--headless", action="store_true", help="run without the UI, write a report to --out, exit"
    )
    p.add_argument("--out", help="output folder of a headless run, a study or a tuning")
    p.add_argument(
        "--study",
        metavar="FILE.toml",
        help="run the study this file describes (a sweep of headless runs on Dask) into --out",
    )
    p.add_argument(
        "--tune",
        metavar="FILE.toml",
        help="tune a method's gains as this file says (Optuna trials on the study engine) into --out",
    )
    p.add_argument(
        "--workers",
        type=int,
        help="worker processes of the study's local Dask cluster, [1, 64] (default: one per core)",
    )
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="submit the study to this running Dask scheduler instead of a local cluster",
    )
    p.add_argument(
        "--dashboard",
        action="store_true",
        help="serve the local Dask cluster's dashboard (at http://127.0.0.1:8787) during a study",
    )
    p.add_argument(
        "--preset", choices=sorted(PRESETS), help="scenario preset (explicit options override it)"
    )
    p.add_argument(
        "--trajectory", help=f"{' | '.join(BUILTIN_TRAJECTORIES)} | PATH.csv | PATH.json"
    )
    p.add_argument(
        "--mandrel", help=f"{' | '.join(BUILTIN_MANDRELS)} | none | PATH.stl|.obj|.ply|.glb"
    )
    p.add_argument(
        "--mandrel-units", choices=MANDREL_UNITS, help="length unit of a mandrel file (default mm)"
    )
    p.add_argument(
        "--methods",
        help=f"comma-separated subset of {','.join(METHOD_KEYS)} (default all of them)",
    )
    p.add_argument(
        "--calib-error",
        help="serial base error DX,DY,DZ[,RX,RY,RZ] [mm, deg]: mm in [-500, 500], deg in [-30, 30]",
    )
    p.add_argument(
        "--arm-error",
        type=float,
        help=_ranged_help(
            "scale of the serial arm's kinematic error [mm] (0 = none)", "arm_error_mm"
        ),
    )
    p.add_argument(
        "--noise-scale",
        type=float,
        help=_ranged_help("multiplies the photogrammetry pixel noise [-]", "noise_scale"),
    )
    p.add_argument(
        "--timing",
        choices=sorted(TIMING_PROFILES),
        help="the cell's timing: cell (a real cell's latency, transport and drives; the default) "
        "or ideal (none of it); the options below change single figures",
    )
    p.add_argument(
        "--latency-ms",
        type=float,
        help=f"photogrammetry latency, exposure to controller [ms], {LATENCY_MS_RANGE.text()}, "
        f"a multiple of {PHYSICS_STEP_MS} ms",
    )
    p.add_argument(
        "--latency",
        type=int,
        help="photogrammetry latency [samples of 30 ms] (--latency N is --latency-ms 30N)",
    )
    p.add_argument(
        "--transport-ms",
        type=float,
        help=f"controller-to-drives delay [ms], {TRANSPORT_MS_RANGE.text()}, a multiple of "
        f"{PHYSICS_STEP_MS} ms",
    )
    for who in ("arm", "crank", "stage"):
        p.add_argument(
            f"--{who}-tau-ms",
            type=float,
            help=f"time constant of the {who} drives' velocity lag [ms], "
            f"[0, {TAU_RANGE_S.hi * 1e3:g}] (0: none)",
        )
    p.add_argument(
        "--accel-scale",
        type=float,
        help="multiplies every drive's acceleration cap of the timing profile [-], in (0, 100]",
    )
    p.add_argument(
        "--controller-latency-ms",
        type=float,
        help="the latency the controllers are configured for [ms] (default: the true one)",
    )
    p.add_argument(
        "--speed",
        type=float,
        help=_ranged_help("speed of a built-in course [mm/s] (default 20)", "speed_mm_s"),
    )
    p.add_argument(
        "--dropout",
        type=float,
        help=_ranged_help(
            "probability of losing an object's measurement per sample [-]", "dropout"
        ),
    )
    p.add_argument("--seed", type=int, help=_ranged_help("seed of every random draw", "seed"))
    p.add_argument(
        "--gains",
        metavar="PRESET|PATH.json",
        help=f"gain preset ({' | '.join(sorted(GAIN_PRESETS))}; default sim) or a gains file, "
        "e.g. the gains.json of a tuning (--tune)",
    )
    p.add_argument(
        "--duration",
        type=float,
        help=_ranged_help(
            "cut the course after this long [s] (settle and hold still run)", "duration_s"
        ),
    )
    p.add_argument(
        "--joint-motion",
        choices=JOINT_MOTIONS,
        help="how the plant's physics steps move the joints: kinematic (by their velocities; the "
        "default) or pybullet (its velocity motors and solver, within 1e-5 rad of it)",
    )
    p.add_argument(
        "--ply",
        type=int,
        help=f"lay this many courses side by side, each one tow width across from the last, "
        f"{PLY_RANGE.text()} (default 1)",
    )
    for name in TOW_OPTIONS:
        option, unit = name.rsplit("_", 1)
        doc = TowSpec.__dataclass_fields__[name]
        p.add_argument(
            f"--{option.replace('_', '-')}",
            type=float,
            metavar=unit.upper(),
            help=f"{option.replace('_', ' ')} [{unit}], {tow_range(name).text()} "
            f"(default {doc.default:g})",
        )
    p.add_argument(
        "--plan-only", action="store_true", help="offline planning and feasibility only, no control"
    )
    return p


def _calib_floats(text: str, option: str) -> tuple[float, ...]:
    """--calib-error's DX,DY,DZ[,RX,RY,RZ]: three numbers or six (four were read as a turn
    about x alone, without a word)."""
    parts = [s.strip() for s in text.split(",")]
    if len(parts) not in (3, 6):
        raise ScenarioError(
            "calib_error_mm_deg",
            f"{option} takes 3 comma-separated numbers (DX,DY,DZ in mm) or 6 (and RX,RY,RZ in "
            f"deg), got {len(parts)}: {shown(text)}",
        )
    out = []
    for i, s in enumerate(parts, start=1):
        try:
            v = float(s)
        except ValueError:
            raise ScenarioError(
                "calib_error_mm_deg", f"{option}: value {i} ({shown(s)}) is not a number"
            ) from None
        out.append(v)
    return tuple(out)


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario the options describe (preset first, then explicit options); ScenarioError."""
    fields: dict[str, Any] = {}
    if args.trajectory is not None:
        fields["trajectory"] = args.trajectory
        if args.mandrel is None and args.trajectory in BUILTIN_TRAJECTORIES:
            fields["mandrel"] = BUILTIN_TRAJECTORIES[args.trajectory][0]
    if args.mandrel is not None:
        fields["mandrel"] = args.mandrel
    if args.mandrel_units is not None:
        fields["mandrel_units"] = args.mandrel_units
    if args.methods is not None:
        fields["methods"] = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if args.calib_error is not None:
        v = _calib_floats(args.calib_error, "--calib-error")
        fields["calib_error_mm_deg"] = tuple(list(v) + [0.0] * (6 - len(v)))
    for name, value in (
        ("arm_error_mm", args.arm_error),
        ("noise_scale", args.noise_scale),
        ("dropout", args.dropout),
        ("seed", args.seed),
        ("duration_s", args.duration),
        ("speed_mm_s", args.speed),
    ):
        if value is not None:
            fields[name] = value
    if args.controller_latency_ms is not None:
        fields["controller_latency_ms"] = _whole_ms(
            "controller_latency_ms", args.controller_latency_ms
        )
    if args.gains is not None:
        fields["gains"] = gains_option(args.gains)
    if args.ply is not None:
        fields["ply"] = args.ply
    if args.joint_motion is not None:
        fields["joint_motion"] = args.joint_motion
    tow = {n: getattr(args, n.rsplit("_", 1)[0]) for n in TOW_OPTIONS}
    tow = {n: v for n, v in tow.items() if v is not None}
    sc = (
        Scenario.from_preset(args.preset, **fields)
        if args.preset
        else replace(Scenario(), **fields)
    )
    if tow:
        sc = replace(sc, tow=replace(sc.tow, **tow))
    return replace(sc, timing=_timing(args, sc.timing))


def _refuse_units_without_file(args: argparse.Namespace, sc: Scenario) -> None:
    """A headless run's --mandrel-units without a mandrel file to apply it to (a study's grid may
    mix built-in and file mandrels under one unit, so the study's points are not refused)."""
    if args.mandrel_units is not None and sc.mandrel in (*BUILTIN_MANDRELS, "", "none"):
        what = (
            f"the built-in mandrel {sc.mandrel}" if sc.mandrel in BUILTIN_MANDRELS else "no mandrel"
        )
        raise ScenarioError(
            "mandrel_units",
            f"--mandrel-units is the length unit of a mandrel file, and {what} has no unit to "
            "set: leave the option out, or give --mandrel PATH",
        )


def _whole_ms(name: str, value: float) -> int:
    """A delay option as whole milliseconds (the profile then checks its range and step)."""
    if not math.isfinite(value) or value != round(value):
        raise RangeError(name, "a whole number of ms", shown(value))
    return int(round(value))


def _timing(args: argparse.Namespace, base: TimingProfile) -> TimingProfile:
    """The timing the options describe: the profile (--timing, or the scenario's), then single
    figures over it."""
    t = timing_profile(args.timing) if args.timing is not None else base
    changes: dict[str, Any] = {}
    if args.latency is not None and args.latency_ms is not None:
        raise ScenarioError("latency_ms", "give --latency or --latency-ms, not both")
    if args.latency is not None:
        n_max = int(LATENCY_MS_RANGE.hi // 30)
        NumberRange(0, n_max, "samples", integer=True).check("latency", args.latency)
        changes["latency_ms"] = 30 * args.latency
    if args.latency_ms is not None:
        changes["latency_ms"] = _whole_ms("latency_ms", args.latency_ms)
    if args.transport_ms is not None:
        changes["transport_ms"] = _whole_ms("transport_ms", args.transport_ms)
    for who, field in (("arm", "arm"), ("crank", "cranks"), ("stage", "stage")):
        tau = getattr(args, f"{who}_tau_ms")
        if tau is not None:
            NumberRange(0, TAU_RANGE_S.hi * 1e3, "ms").check(f"{who}_tau_ms", tau)
            changes[field] = DriveResponse(
                tau * 1e-3, changes.get(field, getattr(t, field)).accel_max
            )
    if args.accel_scale is not None:
        if not (0 < args.accel_scale <= 100):
            raise RangeError("accel_max", "in (0, 100]", shown(args.accel_scale))
        k = args.accel_scale
        caps = {f: changes.get(f, getattr(t, f)) for f in ("arm", "cranks", "stage")}
        every = [a for d in caps.values() for a in d.accel_max]
        if not every:
            raise ScenarioError(
                "accel_max",
                f"--accel-scale: the {t.name} timing's drives have no acceleration caps to scale; "
                "leave it out, or give --timing cell",
            )
        lowest, highest = min(every), max(every)
        if not ACCEL_RANGE.contains(lowest * k) or not ACCEL_RANGE.contains(highest * k):
            raise ScenarioError(
                "accel_max",
                f"--accel-scale {k:g} takes the drives' acceleration caps to "
                f"[{lowest * k:.3g}, {highest * k:.3g}] rad/s^2, not all "
                f"{ACCEL_RANGE.text()} as the drives' model takes them; with the {t.name} timing the "
                f"scale must be in [{ACCEL_RANGE.lo / lowest:.3g}, "
                f"{min(100.0, ACCEL_RANGE.hi / highest):.3g}]",
            )
        for field, d in caps.items():
            changes[field] = DriveResponse(d.tau_s, tuple(a * k for a in d.accel_max))
    return t.with_changes(**changes) if changes else t


def option_message(e: ScenarioError) -> str:
    """A scenario error in the command line's words (the option instead of the field)."""
    option = FIELD_OPTIONS.get(e.field)
    if option is None:
        return str(e)
    if isinstance(e, RangeError):
        name = f"{option} {e.field}" if e.field in CALIB_AXES else option
        return f"{name} must be {e.range_text}, got {e.value_text}"
    text = str(e)
    if text.startswith(f"{e.field} "):  # 'latency_ms must be ...' -> '--latency-ms must be ...'
        return option + text[len(e.field) :]
    text = text.removeprefix(f"{e.field}: ")
    return text if text.startswith(option) else f"{option}: {text}"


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


def _run(sc: Scenario, out: Path, helper: Helper | None = None) -> int:
    """The headless run: prepare, run every method, write the report, print the table (helper:
    errors.png's helper process, if the command started one)."""
    t0 = time.perf_counter()
    with ErrorPlotter(processes_busy=processes_for(len(sc.methods)), helper=helper) as plotter:
        summary, n_csv = _run_and_report(sc, out, plotter)
    print(results_table(summary))
    print(
        f"wrote {out / 'summary.json'}, {n_csv} CSV file(s) and errors.png "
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
    ff = report.first_failure
    if ff is None or ff.k >= prep.course_samples:  # none in the part that runs (a cut course)
        return ()
    return (
        f"the plan is NOT feasible: at t = {ff.t:.2f} s, {ff.kind.value}: {ff.detail} (every "
        f"{HEADLESS_CHECK_EVERY}th sample checked; --plan-only writes the whole preview): the "
        "numbers below are of a course the cell cannot lay",
    )


def _run_and_report(sc: Scenario, out: Path, plotter: ErrorPlotter) -> tuple[dict[str, Any], int]:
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
    runs = run_ply(preps, progress=print_progress)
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
            if (w := stability_warning(METHODS[m].label, d, sc.timing.latency_ms)) is not None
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
    """--out as a folder that exists, made now (before any planning or running, so that a
    folder that cannot be made is said at once, by the option's name)."""
    out = refuse_file_as_out(given)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ScenarioError(
            "out", f"--out {given}: cannot make the folder ({e.strerror}); give one you can write"
        ) from None
    return out


def main(argv: list[str] | None = None, helper: Helper | None = None) -> int:
    """Headless entry point (called by app.py when --headless is given; helper: errors.png's
    helper process, which the command started before it imported this module and stops after)."""
    args = build_parser().parse_args(argv)
    try:
        if not args.out:
            raise ScenarioError("out", "--headless needs --out DIR (the folder for the report)")
        sc = scenario_from_args(args)
        _refuse_units_without_file(args, sc)
        out = _out_folder(args.out)
        return _plan_only(sc, out) if args.plan_only else _run(sc, out, helper)
    except ScenarioError as e:
        print(f"error: {option_message(e)}", file=sys.stderr)
    except CourseError as e:
        print(f"error: {e} (run with --plan-only to see it)", file=sys.stderr)
    except TwinError as e:
        print(f"error: {e}", file=sys.stderr)
    except OSError as e:
        print(f"error: {e.filename or ''}: {e.strerror}", file=sys.stderr)
    except KeyboardInterrupt:
        print("interrupted: the report is written only at the end of a run", file=sys.stderr)
        return 130
    return 2
