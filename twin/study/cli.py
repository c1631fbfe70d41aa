"""``app.py study FILE.toml --out DIR [--workers N | --scheduler ADDR] [--dashboard]``, and
``app.py tune`` with the same options.

Exit codes as for a headless run: 0 done (failed runs are recorded in results.csv and counted in
the last line, they do not fail the study), 2 bad input (one ``error:`` line: the study file,
line and key, or the option), 3 every run failed (results.csv says why, run by run), 130
interrupted by Ctrl-C (what finished is kept), 1 a bug.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path

from twin.model.errors import TwinError
from twin.run.cli import refuse_file_as_out

__all__ = ["main", "tune_main"]


def _front(args: argparse.Namespace, what: str, out_holds: str) -> Path:
    """The options a study and a tuning share, checked; the output folder."""
    from twin.study.engine import WORKERS_MAX

    command = "study" if what == "study" else "tune"
    if not args.out:
        raise TwinError(f"app.py {command} needs --out DIR (the folder for {out_holds})")
    out = refuse_file_as_out(args.out)
    if args.workers is not None and not 1 <= args.workers <= WORKERS_MAX:
        raise TwinError(f"--workers must be in [1, {WORKERS_MAX}], got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise TwinError("--workers sizes a local cluster; a --scheduler's cluster has its own")
    return out


ALL_FAILED = 3
"""Exit code of a study whose every run failed."""


def _first_reason(trials_csv: Path) -> str:
    """The reason column's first entry in a tuning's trials.csv ('' if none)."""
    import csv

    try:
        with trials_csv.open(newline="", encoding="utf-8") as f:
            for row in csv.DictReader(f):
                if row.get("reason"):
                    return str(row["reason"])
    except OSError:
        pass
    return ""


def _guarded(body: Callable[[], int]) -> int:
    """Run a command's body; its bad input as one ``error:`` line and exit 2."""
    try:
        return body()
    except TwinError as e:
        print(f"error: {e}", file=sys.stderr)
    except OSError as e:
        print(f"error: {e.filename or ''}: {e.strerror}", file=sys.stderr)
    return 2


def _ended(interrupted: bool, resume: str) -> int:
    """The exit code of a finished command: 130 after Ctrl-C, saying that the same command will
    ``resume``; else 0."""
    if interrupted:
        print(f"interrupted: run the same command again to {resume}", file=sys.stderr)
        return 130
    return 0


def main(args: argparse.Namespace) -> int:
    """Run the study the parsed options name."""
    from twin.study.engine import run_study
    from twin.study.spec import load_study

    def body() -> int:
        out = _front(args, "study", "the results")
        spec = load_study(args.file)
        res = run_study(
            spec, out, workers=args.workers, scheduler=args.scheduler, dashboard=args.dashboard
        )
        fast = res.computed and res.wall_s > 0 and math.isfinite(res.sim_s) and res.sim_s > 0
        factor = f", {res.sim_s / res.wall_s:.1f}x real time in aggregate" if fast else ""
        print(
            f"{res.runs} run(s): {res.computed} computed, {res.reused} reused, {res.failed} "
            f"failed ({res.engine}; {res.wall_s:.1f} s{factor}); wrote {out / 'results.csv'}"
        )
        if res.runs and res.failed == res.runs and not res.interrupted:
            print(
                f"error: every run of the study failed; the status column of "
                f"{out / 'results.csv'} says why, run by run",
                file=sys.stderr,
            )
            return ALL_FAILED
        return _ended(res.interrupted, "finish")

    return _guarded(body)


def tune_main(args: argparse.Namespace) -> int:
    """Run the tuning the parsed options name."""
    from twin.study.tune import OBJECTIVES, load_tune, run_tune

    def body() -> int:
        out = _front(args, "tuning", "gains.json and the trials")
        spec = load_tune(args.file)
        res = run_tune(
            spec, out, workers=args.workers, scheduler=args.scheduler, dashboard=args.dashboard
        )
        if res.best_gains is None:
            why = _first_reason(out / "trials.csv")
            print(
                f"{res.trials} trial(s), none complete"
                + (f"; the first was refused: {why}" if why else "")
                + f" (every trial's reason is in {out / 'trials.csv'}); change [tune.space] or "
                "the gains it leaves fixed ([base] gains) so that the trials can pass"
            )
        else:
            tuned = ", ".join(f"{k} = {getattr(res.best_gains, k):.4g}" for k in spec.space)
            print(
                f"{res.trials} trial(s) ({res.new_trials} new, {res.wall_s:.1f} s): best "
                f"{OBJECTIVES[spec.objective][0]} = {res.best_value:.4g} with {tuned}; "
                f"wrote {out / 'gains.json'}"
            )
        return _ended(res.interrupted, "go on")

    return _guarded(body)
