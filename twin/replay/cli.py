"""The commands ``replay`` and ``identify`` (design.md §17).

``app.py replay LOG [--scenario FILE.toml] [--baseline LOG2] --out DIR`` writes DIR/summary.json
(schema ``REPLAY_SCHEMA``): the measured experiment table, the reductions against the baseline
log, and the twin's fidelity (``residual``) when its plant is driven by the log's commands against
the scenario's cell (the nominal one without ``--scenario``); DIR/residual.csv holds the residual
measurement by measurement.

``app.py identify LOG --out DIR`` writes DIR/summary.json with the estimates and DIR/identified.toml,
a scenario file of the identified cell (``run DIR/identified.toml`` runs any method on it; the
estimates the log cannot tell are left at their nominal value, and the file says so).

Exit codes as for a run: 0 done, 2 bad input (one ``error:`` line naming the file, topic, sample
and fix), 1 a bug.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

from twin.logs import CellLog, read_cell_log
from twin.model.errors import ScenarioError, TwinError
from twin.model.pose_error import AXES
from twin.run.cli import option_message
from twin.run.options import scenario_from_values, scenario_values
from twin.run.scenario_file import load_scenario_file, scenario_toml

__all__ = ["replay_main", "identify_main", "REPLAY_SCHEMA"]

REPLAY_SCHEMA = 1
"""Version of the replay's and the identification's summary.json."""


def _out(given: str | None, command: str) -> Path:
    if not given:
        raise TwinError(f"app.py {command} needs --out DIR (the folder for its results)")
    out = Path(given)
    if out.exists() and not out.is_dir():
        raise TwinError(f"--out {given}: is a file; give a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise TwinError(f"--out {given}: cannot make the folder ({e.strerror})") from None
    return out


def _guarded(body: Any) -> int:
    try:
        return int(body())
    except ScenarioError as e:
        print(f"error: {option_message(e)}", file=sys.stderr)
    except TwinError as e:
        print(f"error: {e}", file=sys.stderr)
    except OSError as e:
        print(f"error: {e.filename or ''}: {e.strerror}", file=sys.stderr)
    except KeyboardInterrupt:
        print("interrupted: nothing was written", file=sys.stderr)
        return 130
    return 2


def _warn(log: CellLog) -> None:
    for w in log.warnings:
        print(f"warning: {w}", file=sys.stderr)


def _table(title: str, rows: dict[str, dict[str, float]]) -> str:
    """A per-axis table of metrics, as the run's results table writes one."""
    head = f"{title:<28}" + "".join(f"{a:>14}" for a in AXES)
    lines = [head]
    for name, vals in rows.items():
        lines.append(f"{name:<28}" + "".join(f"{vals.get(a, math.nan):>14.4g}" for a in AXES))
    return "\n".join(lines)


def replay_main(args: argparse.Namespace) -> int:
    """``app.py replay``."""

    def body() -> int:
        from twin.replay.fidelity import PART_MM, fidelity
        from twin.replay.log_course import log_course
        from twin.replay.measured import measured_errors, reductions, stats_document

        out = _out(args.out, "replay")
        log = read_cell_log(args.log)
        _warn(log)
        values = load_scenario_file(args.scenario).values if args.scenario else {}
        lc = log_course(log, values)
        m = measured_errors(log, lc)
        doc: dict[str, Any] = {
            "schema": REPLAY_SCHEMA,
            "kind": "replay",
            "log": str(args.log),
            "header": log.header.document(),
            "warnings": list(log.warnings),
            "scenario": scenario_values(lc.scenario, reported=True),
            "measured": {
                "what": "measured, not true: the course's desired relative pose against the "
                "one the log's sensor measured (Eq. 16-18), over the course",
                **stats_document(m.stats),
                "measurements_used": m.used,
                "measurements_skipped": m.skipped,
            },
            "baseline": None,
            "reduction_vs_baseline_pct": None,
        }
        if args.baseline:
            blog = read_cell_log(args.baseline)
            _warn(blog)
            bm = measured_errors(blog, log_course(blog, values))
            doc["baseline"] = {"log": str(args.baseline), **stats_document(bm.stats)}
            doc["reduction_vs_baseline_pct"] = reductions(m.stats, bm.stats)
        part = PART_MM if args.part_mm is None else float(args.part_mm)
        if not (math.isfinite(part) and 0 < part <= 1000):
            raise TwinError(f"--part-mm must be in (0, 1000] mm, got {args.part_mm}")
        fid = fidelity(log, lc, part)
        doc["residual"] = fid.document()
        (out / "summary.json").write_text(json.dumps(doc, indent=1))
        with (out / "residual.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["exposure_time_s", *(f"{o}_{a}" for o in fid.residual for a in AXES)])
            for i, t in enumerate(fid.t):
                w.writerow(
                    [
                        repr(float(t)),
                        *(
                            repr(float(fid.residual[o][i, j]))
                            for o in fid.residual
                            for j in range(6)
                        ),
                    ]
                )
        rows = {
            "measured MAE": m.stats.mae,
            "measured RMSE": m.stats.rmse,
            "measured max": m.stats.max_abs,
        }
        print(_table("relative error (measured)", rows))
        res = fid.document()
        head = {a: res["head"][a.rsplit("_", 1)[0]][f"rmse_{a.rsplit('_', 1)[1]}"] for a in AXES}
        plat = {
            a: res["platform"][a.rsplit("_", 1)[0]][f"rmse_{a.rsplit('_', 1)[1]}"] for a in AXES
        }
        print(_table("twin's residual (RMSE)", {"head": head, "platform": plat}))
        parts = (
            f"the head's residual passes {part:g} mm at t = {fid.parts_at_s:.2f} s"
            if fid.parts_at_s is not None
            else f"the head's residual stays within {part:g} mm"
        )
        print(f"{parts}; wrote {out / 'summary.json'} and {out / 'residual.csv'}")
        return 0

    return _guarded(body)


def identify_main(args: argparse.Namespace) -> int:
    """``app.py identify``."""

    def body() -> int:
        from twin.model.cell import nominal_cell
        from twin.replay.identify import identify

        out = _out(args.out, "identify")
        log = read_cell_log(args.log)
        _warn(log)
        found = identify(log, nominal_cell())
        doc = {
            "schema": REPLAY_SCHEMA,
            "kind": "identification",
            "log": str(args.log),
            "header": log.header.document(),
            "warnings": list(log.warnings),
            "identified": found.document(),
        }
        (out / "summary.json").write_text(json.dumps(doc, indent=1))
        (out / "identified.toml").write_text(identified_toml(log, found), encoding="utf-8")
        for e in found.estimates:
            shown = (
                f"{e.value:+.4f} {e.unit} +- {e.sigma:.2g}"
                if e.value is not None
                else f"cannot tell ({e.why})"
            )
            print(f"{e.name:<10} {shown}")
        b, a = found.residual_before, found.residual_after
        print(
            f"head residual {b['head_position_mm']:.3f} mm before, {a['head_position_mm']:.3f} mm "
            f"after; wrote {out / 'identified.toml'} (app.py run {out / 'identified.toml'} "
            "--out DIR runs a method on the identified cell)"
        )
        return 0

    return _guarded(body)


def identified_toml(log: CellLog, found: Any) -> str:
    """The scenario file of the identified cell: the log's course, the base error and the
    latency identified (what cannot be told stays nominal, and a comment says so)."""
    h = log.header
    values: dict[str, Any] = {"trajectory": h.course, "mandrel": h.mandrel}
    if h.course_speed_mm_s is not None:
        values["speed"] = h.course_speed_mm_s
    if h.course_length_s is not None:
        values["duration"] = h.course_length_s
    base = [
        found.get(n) for n in ("base_dx", "base_dy", "base_dz", "base_rx", "base_ry", "base_rz")
    ]
    values["calib_error"] = [e.value if e.value is not None else 0.0 for e in base]
    lat = found.get("latency")
    if lat.value is not None:
        values["latency_ms"] = int(round(lat.value / 10.0)) * 10  # the twin's 10 ms physics step
    sc = scenario_from_values(values)
    notes = [f"identified from {log.source} ({found.measurements} measured poses)"]
    for e in found.estimates:
        if e.value is None:
            notes.append(f"{e.name}: cannot tell ({e.why}); nominal kept")
        else:
            notes.append(f"{e.name} = {e.value:.6g} {e.unit} +- {e.sigma:.3g} (1 sigma)")
    if lat.value is not None:
        notes.append(f"latency_ms is {lat.value:.1f} ms rounded to the twin's 10 ms step")
    text = scenario_toml(sc, note=notes[0])
    return "# " + "\n# ".join(notes[1:]) + "\n" + text
