"""The results of a finished run as the page shows them: readable tables from summary.json.

What ran first (the course and its mandrel, by names that may be uploaded file names and are
therefore shown as plain text, and how far the course length cut the course), then two tables of
the relative error (true), positions in mm and orientations in deg, one row per method and
statistic, method names from the registry; the reductions against Non-C with what a negative
number means; the tow as laid and, for a ply, its gaps and overlaps; the SOTS note only when SOTS
ran. Numbers come from the same summary document the download offers.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from twin.control.registry import METHODS
from twin.model.pose_error import AXES
from twin.web.plain_text import plain

__all__ = ["cut_phrase", "results_markdown", "short_label"]

_STATS = (("mae", "MAE"), ("rmse", "RMSE"), ("steady", "steady"))


def _table(summary: dict[str, Any], axes: tuple[str, ...], unit: str) -> list[str]:
    names = [f"{a.split('_')[0]} [{unit}]" for a in axes]
    lines = [f"| method | {' | '.join(names)} |", "|---|" + "---:|" * len(axes)]
    for m, d in summary["methods"].items():
        rel = d["relative"]
        for key, label in _STATS:
            vals = " | ".join(
                f"{rel[key][a]:+.3f}" if key == "steady" else f"{rel[key][a]:.3f}" for a in axes
            )
            lines.append(f"| {METHODS[m].label} {label} | {vals} |")
    return lines


def _by_method(
    per_method: dict[str, dict[str, Any]], cols: tuple[tuple[str, Callable[[Any], str]], ...]
) -> list[str]:
    """A table of a row per method (its short name, ``short_label``) and at most four columns of
    quantities, each header with its unit, each cell a bare number: the page's panel is narrow.
    A column per method (four of them and the quantities' names beside) left each column the
    width of its text: the method names broke and the numbers ran together; a quantity's name
    may break between its words instead."""
    lines = [
        f"| method | {' | '.join(label for label, _ in cols)} |",
        "|---|" + "---:|" * len(cols),
    ]
    for m, p in per_method.items():
        lines.append(f"| {short_label(m)} | {' | '.join(cell(p) for _, cell in cols)} |")
    return lines


def short_label(method: str) -> str:
    """A method's label without its parenthesis ('SOTS (reconstruction)' -> 'SOTS'), its hyphens
    non-breaking (a narrow column broke 'PBLF-FF' after the hyphen): a table's row name."""
    return METHODS[method].label.split(" (", 1)[0].replace("-", "\u2011")


def cut_phrase(cut_s: float, whole_s: float, whose: str = "its") -> str:
    """'cut after 4.0 s of its 23.0 s': how the page says that the course length cut a course
    (in the status line and in the results)."""
    return f"cut after {cut_s:.1f} s of {whose} {whole_s:.1f} s"


def _what_ran(summary: dict[str, Any]) -> str:
    """'**Course**: semicircle on d_prism, cut after 4.0 s of its 23.0 s' (or its whole length)."""
    sc = summary["scenario"]
    dt = float(sc["dt_s"])
    n, whole = int(sc["course_samples"]), int(sc.get("course_whole_samples", sc["course_samples"]))
    course = plain(str(sc.get("course", sc["trajectory"])), 80)  # a file's name when uploaded
    mandrel = sc.get("mandrel_name", sc.get("mandrel"))
    on = f" on {plain(str(mandrel), 80)}" if mandrel and mandrel != "none" else ""
    ply = int(sc.get("ply", 1))
    what = f"a ply of {ply} courses of {course}{on}" if ply > 1 else course + on
    if n < whole:
        each = "each " if ply > 1 else ""
        whose = "the first course's" if ply > 1 else "its"
        length = each + cut_phrase((n - 1) * dt, (whole - 1) * dt, whose)
    else:
        length = f"the whole course ({(n - 1) * dt:.1f} s)"
    return f"**Course**: {what}, {length}; settle {sc['settle']:g} s and hold {sc['hold']:g} s."


_PBLF_BEHIND = (
    "*Why PBLF can lose to Non-C:* the published PBLF law steers the head from the measured "
    "relative error alone, with no feedforward of the mandrel's own motion, so on a moving course "
    "it trails the mandrel; its error grows with the course speed and the latency. Non-C's error "
    "comes from the calibration error instead. A lower course speed (Course and mandrel) shrinks "
    "PBLF's lag, a larger base error (Injected errors) grows Non-C's error; PBLF-FF adds the "
    "missing feedforward."
)
"""Said under the reductions when PBLF's is negative (the default scenario's case)."""

NONC_TRAILS_DEG = 0.5
"""Non-C's course MAE in gamma [deg] above which the results say where it comes from."""


def _nonc_trails(summary: dict[str, Any]) -> str | None:
    """Where Non-C's gamma error comes from, when its course MAE in gamma is above
    ``NONC_TRAILS_DEG``: Eq. 52 as published has no feedforward, so its set-point moving at v
    is followed v dt / k_s3 behind (the default course turns the head at up to 57 deg/s: 5.7 deg
    at k_s3 = 0.30, the peaks of its CSV's gamma error)."""
    try:
        gamma = float(summary["methods"]["nonc"]["relative"]["mae"]["gamma_deg"])
        k_s3 = float(summary["scenario"]["gains"]["values"]["k_s3"])
        dt = float(summary["scenario"]["dt_s"])
    except (KeyError, TypeError, ValueError):
        return None
    if not gamma > NONC_TRAILS_DEG or not k_s3 > 0.0:
        return None
    return (
        f"*Where Non-C's gamma error ({gamma:.2f} deg MAE) comes from:* its follower law (Eq. "
        "52, as published) has no feedforward either, so a set-point that moves is followed "
        f"about dt / k_s3 = {dt / k_s3:.2f} s behind ({10 * dt / k_s3:.1f} deg for each 10 "
        "deg/s the head turns), and the leader's PD law trails the stage's plan as well."
    )


def _position_maes(
    summary: dict[str, Any], m: str
) -> tuple[dict[str, float], dict[str, float]] | None:
    """The per-axis position MAE [mm] of method m and of Non-C; None without both."""
    try:
        mine, theirs = (
            {a: float(summary["methods"][k]["relative"]["mae"][a]) for a in AXES[:3]}
            for k in (m, "nonc")
        )
    except (KeyError, TypeError, ValueError):
        return None
    return mine, theirs


def _summed_position(summary: dict[str, Any], m: str) -> tuple[float, float, float] | None:
    """(1 - sum m / sum Non-C [%], sum m, sum Non-C [mm]) of the position MAE over x, y and z;
    None without both methods' numbers."""
    maes = _position_maes(summary, m)
    if maes is None:
        return None
    mine, theirs = (sum(d.values()) for d in maes)
    if not theirs > 0.0:
        return None
    return 100.0 * (1.0 - mine / theirs), mine, theirs


def _summed_note(summary: dict[str, Any], m: str, red: dict[str, float]) -> str | None:
    """A note when the mean of the per-axis position reductions and the reduction of the summed
    position MAE disagree in sign (one axis where Non-C's error is small outweighs the rest)."""
    summed = _summed_position(summary, m)
    maes = _position_maes(summary, m)
    mean = red.get("mae_position")
    if summed is None or maes is None or mean is None or not (mean * summed[0] < 0.0):
        return None  # the signs agree
    mae, base = maes
    worst = max(mae, key=lambda a: mae[a] / base[a] if base[a] else float("-inf"))
    return (
        f"*The mean over the axes can mislead:* {METHODS[m].label}'s position MAE summed over x, "
        f"y and z is {summed[1]:.3g} mm against Non-C's {summed[2]:.3g} mm "
        f"({summed[0]:+.1f} %), while the mean of the per-axis reductions is {mean:+.1f} %: "
        f"{worst.split('_')[0]}, where Non-C's error is {base[worst]:.3g} mm, weighs as "
        "much as the other axes."
    )


def results_markdown(summary: dict[str, Any]) -> str:
    """The results folder's text for a summary.json document."""
    ply = int(summary["scenario"].get("ply", 1))
    first = (
        f" **Of the ply's first course** (of {ply}; every course's MAE is in summary.json, "
        "ply.relative_mae, and each course's samples in runs.zip)."
        if ply > 1
        else ""
    )
    lines = [
        _what_ran(summary),
        "",
        "**Relative error** of the true head in the true F_ref (desired minus true): course MAE "
        "and RMSE, and steady = mean signed error over the last second of the hold." + first,
        "",
        *_table(summary, AXES[:3], "mm"),
        "",
        *_table(summary, AXES[3:], "deg"),
    ]
    red = summary.get("reduction_vs_nonc_pct") or {}
    if red:
        lines += [
            "",
            "**Reduction against Non-C** (the paper's way: mean over the axes of 1 - m / m_Non-C; "
            "negative means worse than Non-C):",
            "",
            "| method | MAE pos [%] | MAE ori [%] | RMSE pos [%] | RMSE ori [%] |",
            "|---|---:|---:|---:|---:|",
        ]
        for m, r in red.items():
            cells = " | ".join(
                f"{r[k]:.1f}"
                for k in ("mae_position", "mae_orientation", "rmse_position", "rmse_orientation")
            )
            lines.append(f"| {METHODS[m].label} | {cells} |")
        misled = [n for m in red if (n := _summed_note(summary, m, red[m])) is not None]
        lines += [line for n in misled for line in ("", n)]
        pblf = red.get("pblf") or {}
        summed = _summed_position(summary, "pblf")
        if min(pblf.get("mae_position", 0.0), pblf.get("mae_orientation", 0.0)) < 0.0 and (
            summed is None or summed[0] <= 0.0
        ):
            lines += ["", _PBLF_BEHIND]
    if (trails := _nonc_trails(summary)) is not None:
        lines += ["", trails]
    placed = {m: d.get("placement") for m, d in summary["methods"].items() if d.get("placement")}
    if placed:
        tow = summary["scenario"]  # the tow options by name (summary.json schema 8)
        lines += [
            "",
            f"**The tow as laid** ({tow.get('tow_width', 0):g} mm tow; within tolerance = "
            f"lateral within +-{tow.get('lateral_tol', 0):g} mm, normal within the "
            f"+-{tow.get('compaction_stroke', 0) / 2:g} mm the stroke absorbs, fiber angle "
            f"+-{tow.get('fiber_angle_tol', 0):g} deg, tilt +-{tow.get('tilt_tol', 0):g} "
            "deg; shares of the course length, and the largest deviations"
            + ("; the first course" if ply > 1 else "")
            + "):",
            "",
            *_by_method(
                placed,
                (
                    ("within tolerance [%]", lambda p: f"{p['within_tolerance_pct']:.1f}"),
                    ("lift-off [%]", lambda p: f"{p['lift_off_pct']:.1f}"),
                    ("into the part [%]", lambda p: f"{p['into_part_pct']:.1f}"),
                ),
            ),
            "",
            *_by_method(
                placed,
                (
                    ("lateral max [mm]", lambda p: f"{p['lateral_mm']['max_abs']:.2f}"),
                    ("normal max [mm]", lambda p: f"{p['normal_mm']['max_abs']:.2f}"),
                    ("fiber angle max [deg]", lambda p: f"{p['fiber_angle_deg']['max_abs']:.2f}"),
                    ("tilt max [deg]", lambda p: f"{p['tilt_deg']['max_abs']:.2f}"),
                ),
            ),
        ]
    plies = {m: d.get("ply") for m, d in summary["methods"].items() if d.get("ply")}
    if plies:
        lines += [
            "",
            "**The ply** (neighbouring tows as laid; a gap is bare part, an overlap doubled tow):",
            "",
            *_by_method(
                plies,
                (
                    ("courses", lambda p: f"{p['courses']}"),
                    ("max gap [mm]", lambda p: f"{p['max_gap_mm']:.3f}"),
                    ("max overlap [mm]", lambda p: f"{p['max_overlap_mm']:.3f}"),
                    ("within gap/overlap tol. [%]", lambda p: f"{p['within_gap_overlap_pct']:.1f}"),
                ),
            ),
        ]
    if "sots" in summary["methods"]:
        lines += [
            "",
            "SOTS is our reconstruction of the method (its paper is not available to us).",
        ]
    return "\n".join(lines)
