"""Write docs/results.md and the README's headline table from fresh runs:
``python -m docs.gen_results`` (about 20 s on 2 cores).

It runs the default scenario and the paper's presets headless, as a user would
(``python app.py run [--preset P] --out DIR``: the default run, ``paper-sim``, ``paper-sim`` on
the cell's timing and ``paper-exp``), reads each run's summary.json and prints their figures:
the paper's comparison (steady and course errors per axis beside the paper's Tables 2 and 4,
the reductions against Non-C), the same scenario on the cell's timing, the tow as laid and the
delay check's verdicts. The latency sweep's table comes from docs/latency_sweep.csv, which
``python -m tests.bench.bench_latency`` writes (4 min, part of ``make bench``).

``--from DIR`` renders from run folders already in DIR (one per name in ``RUNS``) instead of
running; ``--check`` writes nothing and exits 1 when a printed figure differs from the fresh
runs' by more than one unit of its last printed digit (what tests/docs/test_results_page.py
asserts). Runs are deterministic for their seed; on another kind of machine the last bits of a
run move (summary.json's ``computed_on``), far below the printed digits.
"""

from __future__ import annotations

import csv
import json
import math
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from docs.sections import section, with_section

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
PAGE = DOCS / "results.md"
README = ROOT / "README.md"
LATENCY_CSV = DOCS / "latency_sweep.csv"
COMMAND = "python -m docs.gen_results"

RUNS: dict[str, list[str]] = {
    "default": [],
    "paper-sim": ["--preset", "paper-sim"],
    "paper-sim-cell": ["--preset", "paper-sim", "--timing", "cell"],
    "paper-exp": ["--preset", "paper-exp"],
}
"""Run name -> the options of ``app.py run`` that make it."""

AXES = ("x_mm", "y_mm", "z_mm", "gamma_deg", "beta_deg", "alpha_deg")
HEAD = ("x [mm]", "y [mm]", "z [mm]", "gamma [deg]", "beta [deg]", "alpha [deg]")

PAPER_TABLE2 = {
    "pblf": ("0.0673", "-0.0397", "0.0435", "0.02-0.05", "", ""),
    "nonc": ("17.516", "18.352", "0.4610", "", "", ""),
    "sots": ("-8.1370", "-6.2445", "-0.1394", "", "", ""),
}
"""The paper's Table 2: steady relative errors of its simulation (its own sign convention)."""
PAPER_TABLE4 = {
    "pblf": ("0.3692", "0.2364", "0.2419", "0.1487", "0.2149", "0.1493"),
    "nonc": ("0.7710", "0.5954", "0.9319", "0.4251", "0.2336", "0.4423"),
    "sots": ("0.6173", "0.2714", "0.3654", "0.2864", "0.1843", "0.2761"),
}
"""The paper's Table 4: course MAE of its experiment."""
PAPER_REDUCTION = {"pblf": ("62.15", "46.42", "61.20", "45.26")}
"""The paper's reductions of PBLF against Non-C [%]: MAE position, orientation, RMSE position,
orientation."""
PAPER_LABEL = {"pblf": "paper PBLF", "nonc": "paper Non-C", "sots": "paper SOTS"}


# ---------------------------------------------------------------------------- the runs
def run_all(where: Path) -> dict[str, dict[str, Any]]:
    """Every run of ``RUNS`` into where/<name>; their summaries."""
    out = {}
    for name, opts in RUNS.items():
        folder = where / name
        cmd = [sys.executable, str(ROOT / "app.py"), "run", *opts, "--out", str(folder)]
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd[1:])} failed:\n{done.stderr}")
        out[name] = json.loads((folder / "summary.json").read_text())
    return out


def read_runs(where: Path) -> dict[str, dict[str, Any]]:
    """The summaries of run folders already in where."""
    return {n: json.loads((where / n / "summary.json").read_text()) for n in RUNS}


# ---------------------------------------------------------------------------- numbers
def num(v: float | None, unit: str = "") -> str:
    """A figure as printed here: three significant digits down to 0.001, ``-`` for none."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    a = abs(v)
    digits = 0 if a >= 100 else 1 if a >= 10 else 2 if a >= 1 else 3
    text = f"{v:.{digits}f}"
    if text.startswith("-") and float(text) == 0:
        text = text[1:]
    return f"{text} {unit}".rstrip()


def pct(v: float) -> str:
    """A share or reduction [%] with one decimal."""
    return f"{v:.1f}"


def _label(s: dict[str, Any], m: str) -> str:
    return str(s["methods"][m]["label"])


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out + [""]


def _rel(s: dict[str, Any], m: str, stat: str) -> dict[str, float]:
    return dict(s["methods"][m]["relative"][stat])


def _g(v: float) -> str:
    return f"{v:g}"


def _scenario_line(s: dict[str, Any], name: str) -> str:
    sc = s["scenario"]
    e = sc["calib_error"]
    timing = sc["timing"]
    gains = sc["gains"]["preset"] or "tuned"
    words = " ".join(["python app.py run", *RUNS[name], "--out DIR"])
    return (
        f"`{words}`: the {sc['course']} course on the {sc['mandrel_name']} mandrel"
        + (f" at {_g(sc['speed'])} mm/s" if sc["speed"] else "")
        + f", the serial base off by ({_g(e['x_mm'])}, {_g(e['y_mm'])}, {_g(e['z_mm'])}) mm"
        + f" and ({_g(e['rx_deg'])}, {_g(e['ry_deg'])}, {_g(e['rz_deg'])}) deg"
        + (f", an arm error of {_g(sc['arm_error'])} mm" if sc["arm_error"] else "")
        + f", the {gains} gains, the {timing['profile']} timing"
        + f" ({timing['latency_ms']} ms of latency, {timing['transport_ms']} ms of transport)"
        + f", seed {sc['seed']}; {num(sc['duration_s'], 's')} simulated."
    )


def _steady_table(s: dict[str, Any], paper: dict[str, tuple[str, ...]]) -> list[str]:
    rows = []
    for m in s["methods"]:
        if m in paper:
            rows.append([PAPER_LABEL[m] + " (Table 2)", *paper[m]])
        st = _rel(s, m, "steady")
        rows.append([f"**{_label(s, m)}**", *(num(st[a]) for a in AXES)])
    return _table(["steady relative error", *HEAD], rows)


def _course_table(s: dict[str, Any]) -> list[str]:
    rows = []
    for m in s["methods"]:
        mae, rmse = _rel(s, m, "mae"), _rel(s, m, "rmse")
        rows.append([_label(s, m), *(f"{num(mae[a])} / {num(rmse[a])}" for a in AXES)])
    return _table(["course MAE / RMSE", *HEAD], rows)


def _mae_table(s: dict[str, Any], paper: dict[str, tuple[str, ...]], what: str) -> list[str]:
    rows = []
    for m in s["methods"]:
        if m in paper:
            rows.append([PAPER_LABEL[m] + " (Table 4)", *paper[m]])
        mae = _rel(s, m, "mae")
        rows.append([f"**{_label(s, m)}**", *(num(mae[a]) for a in AXES)])
    return _table([what, *HEAD], rows)


def _reduction_table(s: dict[str, Any], paper: dict[str, tuple[str, ...]]) -> list[str]:
    keys = ("mae_position", "mae_orientation", "rmse_position", "rmse_orientation")
    rows = []
    for m, red in s["reduction_vs_nonc_pct"].items():
        if m in paper:
            rows.append([PAPER_LABEL[m], *paper[m]])
        rows.append([f"**{_label(s, m)}**", *(pct(red[k]) for k in keys)])
    head = ["reduction vs Non-C", "MAE position [%]", "MAE orientation [%]"]
    return _table([*head, "RMSE position [%]", "RMSE orientation [%]"], rows)


def _leader_table(s: dict[str, Any]) -> list[str]:
    rows = []
    for m in s["methods"]:
        mae = dict(s["methods"][m]["leader"]["mae"])
        rows.append([_label(s, m), *(num(mae[a]) for a in AXES)])
    return _table(["leader's course MAE", *HEAD], rows)


def _cell_table(s: dict[str, Any]) -> list[str]:
    rows = []
    for m in s["methods"]:
        st, mae, rmse = _rel(s, m, "steady"), _rel(s, m, "mae"), _rel(s, m, "rmse")
        rows.append(
            [
                _label(s, m),
                " / ".join(num(st[a]) for a in AXES[:3]),
                *(f"{num(mae[a])} / {num(rmse[a])}" for a in AXES[:4]),
            ]
        )
    head = ["cell timing", "steady x / y / z [mm]", "course MAE / RMSE x [mm]", "y [mm]"]
    return _table([*head, "z [mm]", "gamma [deg]"], rows)


def _placement_table(runs: dict[str, dict[str, Any]]) -> list[str]:
    rows = []
    for name, s in runs.items():
        for m, d in s["methods"].items():
            p = d["placement"]
            if not p:
                continue
            rows.append(
                [
                    f"`{name}`",
                    _label(s, m),
                    pct(p["within_tolerance_pct"]),
                    num(p["lateral_mm"]["max_abs"]),
                    num(p["normal_mm"]["max_abs"]),
                    f"{pct(p['lift_off_pct'])} / {pct(p['into_part_pct'])}",
                    num(p["fiber_angle_deg"]["max_abs"]),
                    num(p["tilt_deg"]["max_abs"]),
                ]
            )
    head = ["run", "method", "within tolerance [%]", "lateral max [mm]", "normal max [mm]"]
    return _table(
        [*head, "lift-off / into part [%]", "fiber angle max [deg]", "tilt max [deg]"], rows
    )


def _stability_table(runs: dict[str, dict[str, Any]]) -> list[str]:
    names = list(runs)
    methods = list(next(iter(runs.values()))["methods"])
    rows = []
    for m in methods:
        cells = []
        for n in names:
            v = runs[n]["stability"][m]
            margin = v["latency_margin_ms"]
            words = "stable" if v["stable"] else "NOT stable"
            cells.append(
                f"{words}, {v['spectral_radius']:.4f}, "
                + ("beyond 1 s" if margin is None else f"{margin} ms")
            )
        rows.append([_label(runs[names[0]], m), *cells])
    return _table(["verdict, spectral radius, latency margin", *(f"`{n}`" for n in names)], rows)


def _latency_rows() -> list[dict[str, str]]:
    with LATENCY_CSV.open(newline="") as f:
        return list(csv.DictReader(f))


def _latency_table() -> list[str]:
    from twin.control.gains import GAIN_PRESETS
    from twin.control.registry import METHOD_KEYS, METHODS
    from twin.model.timing import TIMING_PROFILES
    from twin.run.loop_stability import method_stability

    rows = _latency_rows()
    latencies = list(dict.fromkeys(r["latency_ms"] for r in rows))
    out_rows = []
    for course in dict.fromkeys(r["course"] for r in rows):
        for m in METHOD_KEYS:
            by = {r["latency_ms"]: float(r[f"{m}_rmse_mm"]) for r in rows if r["course"] == course}
            out_rows.append([f"{course}, {METHODS[m].label}", *(num(by[lat]) for lat in latencies)])
    margins = []
    for m in METHOD_KEYS:
        lm = method_stability(m, GAIN_PRESETS["sim"], TIMING_PROFILES["cell"]).latency_margin_ms
        margins.append(f"{METHODS[m].label} {'beyond 1 s' if lm is None else f'{lm} ms'}")
    head = ["course RMSE [mm] at latency [ms]", *latencies]
    return [
        *_table(head, out_rows),
        "The delay check's latency margins for these gains (simulation gains, the cell's drives): "
        + ", ".join(margins)
        + ".",
        "",
    ]


def _pblf_note(s: dict[str, Any]) -> list[str]:
    red = s["reduction_vs_nonc_pct"].get("pblf")
    if not red or red["mae_position"] >= 0:
        return []
    return [
        "Without a calibration error Non-C has little to lose, while the published PBLF, which",
        "has no feedforward of the mandrel's motion, trails the moving course: on this run it",
        "comes out worse than Non-C (a negative reduction).",
        "",
    ]


def _tolerances(s: dict[str, Any]) -> str:
    sc = s["scenario"]
    return (
        f"lateral {_g(sc['lateral_tol'])} mm, normal within half the "
        f"{_g(sc['compaction_stroke'])} mm compaction stroke, fiber angle "
        f"{_g(sc['fiber_angle_tol'])} deg, roller tilt {_g(sc['tilt_tol'])} deg"
    )


# ---------------------------------------------------------------------------- the page
def render(runs: dict[str, dict[str, Any]]) -> str:
    """docs/results.md from the runs' summaries."""
    sim, cell, exp, default = (
        runs["paper-sim"],
        runs["paper-sim-cell"],
        runs["paper-exp"],
        runs["default"],
    )
    lines = [
        "# Results",
        "",
        f"<!-- written by {COMMAND} from fresh runs; do not edit by hand -->",
        "",
        f"Every figure on this page comes from runs made by `{COMMAND}`, which runs the",
        "commands named in each section and prints what their summary.json holds.",
        "`tests/docs/test_results_page.py` makes the same runs again and fails when a printed",
        "figure no longer matches them. Errors are desired minus true relative pose (the sign",
        "of the paper's Eq. 35), judged against the plant's truth; *steady* is the mean over",
        "the last second of the hold after the course, *course* the MAE or RMSE over the",
        "course itself.",
        "",
        f"{COMPUTED_ON} `{sim['computed_on']}`.",
        "",
        "## The paper's simulation: `paper-sim`",
        "",
        _scenario_line(sim, "paper-sim"),
        "The paper's simulation has no latency and no drive dynamics, so this preset uses the",
        "ideal timing. Table 2 of the paper gives steady errors only:",
        "",
        *_steady_table(sim, PAPER_TABLE2),
        "Our Non-C and SOTS carry the opposite sign to the paper's Non-C: we report desired",
        "minus true, and the paper does not say which sign its Table 2 uses (design.md §11).",
        "Non-C keeps the whole calibration error; SOTS, a proportional correction, keeps about",
        "e_cal / (1 + w_f + w_l) of it. Over the course:",
        "",
        *_course_table(sim),
        "![Relative and leader errors of the four methods, paper-sim](paper_sim_errors.png)",
        "",
        "The figure is the run's own `DIR/errors.png` (relative position and orientation error",
        "norms on a log scale and the leader's position error, the course shaded).",
        "",
        "## The same scenario on the cell's timing",
        "",
        _scenario_line(cell, "paper-sim-cell"),
        "",
        *_cell_table(cell),
        "## The paper's experiment: `paper-exp`",
        "",
        _scenario_line(exp, "paper-exp"),
        "The paper does not give its experiment's speed; `python -m docs.exp_speed_search`",
        "chose 2 mm/s (the guide's command-line page shows its search). Course MAE beside",
        "the paper's Table 4:",
        "",
        *_mae_table(exp, PAPER_TABLE4, "course MAE"),
        "Reductions against Non-C, computed as the paper does (the mean over the axes of",
        "1 - m / m_NonC):",
        "",
        *_reduction_table(exp, PAPER_REDUCTION),
        "Steady errors and course RMSE of the same runs:",
        "",
        *_steady_table(exp, {}),
        *_course_table(exp),
        "The leader's own error (its plan minus the platform's true pose; the paper's Table 3",
        "gives 0.5-0.8 mm for its experiment's leader, which our kinematically perfect 6-RSS",
        "does not model):",
        "",
        *_leader_table(exp),
        "## The default run",
        "",
        _scenario_line(default, "default")
        + " This is what `python app.py run --out DIR` and the page's first Run do:",
        "",
        *_steady_table(default, {}),
        *_course_table(default),
        "Reductions against Non-C:",
        "",
        *_reduction_table(default, {}),
        *_pblf_note(default),
        "## The tow as laid",
        "",
        "For each run on a mandrel: the share of the course length within every placement",
        "tolerance (" + _tolerances(default) + "), the largest deviations and the shares",
        "of the length where the roller lifts off the part or presses into it.",
        "",
        *_placement_table(runs),
        "## Stability with delay",
        "",
        "The linear check with delay (design.md §9) for each run's gains and timing: the",
        "verdict, the spectral radius of the error recursion and the latency margin, the",
        "latency up to which the loop stays stable.",
        "",
        *_stability_table(runs),
        "## Course error against measurement latency",
        "",
        "`python -m tests.bench.bench_latency` (4 min on 2 cores, part of `make bench`): each",
        "built-in course on its mandrel, the simulation gains, no calibration or arm error, the",
        "cell's drives, the measurement latency from 0 to 200 ms (PBLF-FF configured for the",
        "latency it meets); the course RMSE of the position error's norm, from",
        "docs/latency_sweep.csv as that command last wrote it:",
        "",
        *_latency_table(),
        "![Course RMSE against measurement latency, per method, both built-in courses, "
        "predicted margins dashed](latency_sweep.png)",
        "",
    ]
    return "\n".join(lines)


def headline(runs: dict[str, dict[str, Any]]) -> str:
    """The README's table: the paper's two scenarios per method."""
    sim, exp = runs["paper-sim"], runs["paper-exp"]
    p2, p4 = PAPER_TABLE2["pblf"], PAPER_TABLE4["pblf"]
    rows = [
        [
            "paper's PBLF (Tables 2, 4)",
            f"{p2[0]} / {p2[1]}",
            "-",
            "-",
            " / ".join(p4[:3]),
            PAPER_REDUCTION["pblf"][0],
        ]
    ]
    for m in sim["methods"]:
        st, rmse = _rel(sim, m, "steady"), _rel(sim, m, "rmse")
        mae = _rel(exp, m, "mae")
        red = exp["reduction_vs_nonc_pct"].get(m)
        place = sim["methods"][m]["placement"]
        rows.append(
            [
                _label(sim, m),
                f"{num(st['x_mm'])} / {num(st['y_mm'])}",
                f"{num(rmse['x_mm'])} / {num(rmse['y_mm'])}",
                pct(place["within_tolerance_pct"]) if place else "-",
                " / ".join(num(mae[a]) for a in AXES[:3]),
                pct(red["mae_position"]) if red else "(the reference)",
            ]
        )
    head = [
        "method",
        "paper-sim steady x / y [mm]",
        "paper-sim course RMSE x / y [mm]",
        "paper-sim tow within tolerance [%]",
        "paper-exp course MAE x / y / z [mm]",
        "paper-exp position MAE vs Non-C [%]",
    ]
    return "\n".join(_table(head, rows)).rstrip() + "\n"


def with_headline(readme: str, runs: dict[str, dict[str, Any]]) -> str:
    """The README with its headline table rewritten."""
    return with_section(readme, "results", COMMAND, headline(runs))


# ---------------------------------------------------------------------------- checking
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?")
COMPUTED_ON = "The runs were computed on:"
"""The start of the line naming the machine and library versions, which a fresh run on another
machine or installation changes without changing a figure: left out of the comparison."""


def _compared(text: str) -> str:
    return "\n".join(ln for ln in text.split("\n") if not ln.startswith(COMPUTED_ON))


def differences(printed: str, fresh: str) -> list[str]:
    """Where printed text and freshly rendered text disagree: their words apart from the
    numbers, or a number off by more than one unit of its last printed digit."""
    printed, fresh = _compared(printed), _compared(fresh)
    a, b = _NUMBER.split(printed), _NUMBER.split(fresh)
    if a != b:
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            if x != y:
                return [
                    f"the words differ near {x.strip()[:60]!r} / {y.strip()[:60]!r} (piece {i})"
                ]
        return ["one text is longer than the other"]
    out = []
    context = printed.split("\n")
    for x, y in zip(_NUMBER.findall(printed), _NUMBER.findall(fresh), strict=True):
        unit = max(_unit(x), _unit(y))
        if abs(float(x) - float(y)) > unit * 1.001:
            line = next((ln for ln in context if x in ln), "")
            out.append(f"{x} printed, {y} now ({line.strip()[:90]})")
    return out


def _unit(text: str) -> float:
    return 10.0 ** -len(text.split(".")[1]) if "." in text else 1.0


def main(argv: list[str] | None = None) -> int:
    """Run, then write (or with --check compare) the page and the README's table."""
    args = list(sys.argv[1:] if argv is None else argv)
    check = "--check" in args
    with tempfile.TemporaryDirectory(prefix="gen_results_") as tmp:
        if "--from" in args:
            where = Path(args[args.index("--from") + 1])
            runs = read_runs(where)
        else:
            where = Path(tmp)
            runs = run_all(where)
        if not check:  # the page's figure is the paper-sim run's own errors.png
            shutil.copyfile(where / "paper-sim" / "errors.png", DOCS / "paper_sim_errors.png")
    page, readme = render(runs), README.read_text()
    if check:
        problems = differences(PAGE.read_text(), page)
        problems += differences(
            section(readme, "results"), section(with_headline(readme, runs), "results")
        )
        for p in problems:
            print(p, file=sys.stderr)
        return 1 if problems else 0
    PAGE.write_text(page)
    README.write_text(with_headline(readme, runs))
    print(f"wrote {PAGE.relative_to(ROOT)} and the README's results table")
    return 0


if __name__ == "__main__":
    sys.exit(main())
