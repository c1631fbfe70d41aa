"""The results of a finished run as the page shows them: readable tables from summary.json.

Two tables of the relative error (true), positions in mm and orientations in deg, one row per
method and statistic, method names from the registry; the reductions against Non-C with what a
negative number means; the SOTS note only when SOTS ran. Numbers come from the same summary
document the download offers.
"""

from __future__ import annotations

from typing import Any

from twin.control.registry import METHODS
from twin.model.pose_error import AXES

__all__ = ["results_markdown"]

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


def results_markdown(summary: dict[str, Any]) -> str:
    """The results folder's text for a summary.json document."""
    lines = [
        "**Relative error** of the true head in the true F_ref (desired minus true): course MAE "
        "and RMSE, and steady = mean signed error over the last second of the hold.",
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
            "| method | MAE pos | MAE ori | RMSE pos | RMSE ori |",
            "|---|---:|---:|---:|---:|",
        ]
        for m, r in red.items():
            cells = " | ".join(
                f"{r[k]:.1f} %"
                for k in ("mae_position", "mae_orientation", "rmse_position", "rmse_orientation")
            )
            lines.append(f"| {METHODS[m].label} | {cells} |")
    if "sots" in summary["methods"]:
        lines += [
            "",
            "SOTS is our reconstruction of the method (its paper is not available to us).",
        ]
    return "\n".join(lines)
