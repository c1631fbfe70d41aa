"""twin/web/results_view.py: the results tables name methods as the registry does, keep signs
apart, explain the reductions and mention the SOTS reconstruction only when SOTS ran."""

from __future__ import annotations

from typing import Any

from twin.model.pose_error import AXES
from twin.web.results_view import results_markdown


def _summary(methods: tuple[str, ...]) -> dict[str, Any]:
    stats = {
        k: {a: -19.984 if k == "steady" else 1.5 for a in AXES} for k in ("mae", "rmse", "steady")
    }
    out: dict[str, Any] = {"methods": {m: {"relative": stats} for m in methods}}
    if "nonc" in methods:
        out["reduction_vs_nonc_pct"] = {
            m: dict.fromkeys(
                ("mae_position", "mae_orientation", "rmse_position", "rmse_orientation"), -160.5
            )
            for m in methods
            if m != "nonc"
        }
    return out


def test_labels_signs_and_notes() -> None:
    """Registry labels, separated signed cells, a note on negative reductions, SOTS note if run."""
    text = results_markdown(_summary(("pblf_ff", "nonc", "sots")))
    assert "| PBLF-FF MAE |" in text and "| Non-C steady |" in text and "pblf_ff" not in text
    assert "| -19.984 | -19.984 | -19.984 |" in text
    assert "negative means worse than Non-C" in text and "-160.5 %" in text
    assert "SOTS is our reconstruction" in text


def test_a_single_method_run_has_no_sots_note_and_no_reductions() -> None:
    """A PBLF-only run shows its tables and nothing about SOTS or Non-C."""
    text = results_markdown(_summary(("pblf",)))
    assert "| PBLF RMSE |" in text and "SOTS" not in text and "Reduction" not in text
