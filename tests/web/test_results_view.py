"""twin/web/results_view.py: the results say which course ran and whether it was cut, the tables
name methods as the registry does, keep signs apart, explain the reductions and mention the SOTS
reconstruction only when SOTS ran."""

from __future__ import annotations

from typing import Any

from twin.model.pose_error import AXES
from twin.run.options import scenario_values
from twin.run.scenario import Scenario
from twin.web.results_view import results_markdown


def _summary(
    methods: tuple[str, ...], course: int = 767, whole: int = 767, ply: int = 1
) -> dict[str, Any]:
    stats = {
        k: {a: -19.984 if k == "steady" else 1.5 for a in AXES} for k in ("mae", "rmse", "steady")
    }
    # The scenario's keys as report.py writes them (the option table's names), so that a key
    # renamed there is a key missing here.
    scenario = {
        **scenario_values(Scenario(ply=ply), reported=True),
        "course": "semicircle",
        "mandrel_name": "d_prism",
        "dt_s": 0.03,
        "course_samples": course,
        "course_whole_samples": whole,
    }
    out: dict[str, Any] = {
        "scenario": scenario,
        "methods": {m: {"relative": stats} for m in methods},
    }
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
    assert "negative means worse than Non-C" in text and "| -160.5 |" in text
    assert "SOTS is our reconstruction" in text


def test_a_pblf_worse_than_nonc_is_explained_and_a_better_one_is_not() -> None:
    """PBLF's negative reduction gets the note on its missing feedforward and what turns it; a
    positive one, or a run without PBLF, gets none."""
    worse = results_markdown(_summary(("pblf", "nonc")))
    assert "*Why PBLF can lose to Non-C:*" in worse and "lower course speed" in worse
    better = _summary(("pblf", "nonc"))
    better["reduction_vs_nonc_pct"]["pblf"] = dict.fromkeys(
        ("mae_position", "mae_orientation", "rmse_position", "rmse_orientation"), 12.0
    )
    assert "Why PBLF" not in results_markdown(better)
    assert "Why PBLF" not in results_markdown(_summary(("pblf_ff", "nonc")))


def test_a_single_method_run_has_no_sots_note_and_no_reductions() -> None:
    """A PBLF-only run shows its tables and nothing about SOTS or Non-C."""
    text = results_markdown(_summary(("pblf",)))
    assert "| PBLF RMSE |" in text and "SOTS" not in text and "Reduction" not in text


def test_the_results_say_which_course_ran_and_where_it_was_cut() -> None:
    """The first line names the course and its mandrel, and says 'cut after 4.0 s of its 23.0 s'
    for a cut course, its whole length otherwise, and 'each cut' for a ply."""
    whole = results_markdown(_summary(("pblf",))).splitlines()[0]
    assert whole.startswith("**Course**: semicircle on d\\_prism, the whole course (23.0 s)")
    cut = results_markdown(_summary(("pblf",), course=134)).splitlines()[0]
    assert "semicircle on d\\_prism, cut after 4.0 s of its 23.0 s" in cut
    ply = results_markdown(_summary(("pblf",), course=134, ply=3)).splitlines()[0]
    assert "a ply of 3 courses of semicircle on d\\_prism, each cut after 4.0 s" in ply


def test_a_ply_s_tables_say_they_are_its_first_course_s() -> None:
    """The error tables of a ply are its first course's, and say so; one course says nothing."""
    assert "**Of the ply's first course** (of 3;" in results_markdown(_summary(("pblf",), ply=3))
    assert "first course" not in results_markdown(_summary(("pblf",)))


def test_course_and_mandrel_names_are_shown_as_text_not_markup() -> None:
    """An uploaded file's name in the first line is escaped: no raw HTML, no markdown link."""
    doc = _summary(("pblf",))
    doc["scenario"]["course"] = '<img src=x onerror="window.__x=1">[a](javascript:x).csv'
    doc["scenario"]["mandrel_name"] = "**bold**.stl"
    first = results_markdown(doc).splitlines()[0]
    assert "<img" not in first and "](" not in first and "**bold**" not in first
    assert first.startswith("**Course**: &lt;img src\\=x")


def test_the_tow_and_ply_tables_have_a_row_per_method_and_few_columns() -> None:
    """The narrow panel gets tables of a row per method (short names, hyphens that do not break)
    and at most four quantities, each header with its unit, each cell a bare number: the tow as
    laid in two tables (shares, largest deviations), the ply in one."""
    s = _summary(("pblf_ff", "nonc"), ply=3)
    dev = {"max_abs": 0.25}
    for i, d in enumerate(s["methods"].values()):
        d["placement"] = {
            "within_tolerance_pct": 90.0 + i,
            "lateral_mm": dev,
            "normal_mm": dev,
            "fiber_angle_deg": dev,
            "tilt_deg": dev,
            "lift_off_pct": 1.5,
            "into_part_pct": 0.5,
        }
        d["ply"] = {
            "courses": 3,
            "max_gap_mm": 0.4,
            "max_overlap_mm": 0.2 + i,
            "within_gap_overlap_pct": 99.0,
        }
    lines = results_markdown(s).splitlines()
    assert "| method | within tolerance [%] | lift-off [%] | into the part [%] |" in lines
    assert (
        "| PBLF\u2011FF | 90.0 | 1.5 | 0.5 |" in lines
        and "| Non\u2011C | 91.0 | 1.5 | 0.5 |" in lines
    )
    assert "| PBLF\u2011FF | 0.25 | 0.25 | 0.25 | 0.25 |" in lines
    assert "| Non\u2011C | 3 | 0.400 | 1.200 | 99.0 |" in lines
    assert max(line.count("|") for line in lines if line.startswith("| method")) == 6


def test_a_per_axis_mean_that_one_small_axis_turns_negative_is_explained() -> None:
    """PBLF's x and y MAE far below Non-C's but z above Non-C's tiny z: the paper's per-axis mean
    says -46.8 %, the page also says the summed MAE is 73.3 % lower and why the two disagree, and
    does not claim that PBLF lost."""
    out = _summary(("pblf", "nonc"))
    out["methods"]["pblf"]["relative"]["mae"].update(x_mm=3.460, y_mm=5.007, z_mm=1.059)
    out["methods"]["nonc"]["relative"] = {
        **out["methods"]["nonc"]["relative"],
        "mae": {**out["methods"]["nonc"]["relative"]["mae"], "x_mm": 11.454, "y_mm": 23.974,
                "z_mm": 0.272},
    }  # fmt: skip
    out["reduction_vs_nonc_pct"]["pblf"]["mae_position"] = -46.8
    text = results_markdown(out)
    assert "*The mean over the axes can mislead:* PBLF's position MAE summed" in text
    assert "9.53 mm against Non-C's 35.7 mm (+73.3 %)" in text and "-46.8 %: z, where" in text
    assert "Why PBLF can lose" not in text
    assert "can mislead" not in results_markdown(_summary(("pblf", "nonc")))


def test_a_large_nonc_gamma_error_is_said_to_be_its_laws_lag() -> None:
    """Non-C's gamma MAE above 0.5 deg: the results say its law (Eq. 52) has no feedforward and
    follows dt / k_s3 = 0.10 s behind (sim gains); at 0.4 deg, or without Non-C, nothing."""
    text = results_markdown(_summary(("pblf", "nonc")))
    assert (
        "*Where Non-C's gamma error (1.50 deg MAE) comes from:* its follower law (Eq. 52, as "
        "published) has no feedforward either, so a set-point that moves is followed about "
        "dt / k_s3 = 0.10 s behind (1.0 deg for each 10 deg/s the head turns)"
    ) in text, text
    small = _summary(("pblf", "nonc"))
    small["methods"]["nonc"]["relative"] = {
        k: {**v, "gamma_deg": 0.4} for k, v in small["methods"]["nonc"]["relative"].items()
    }
    assert "Where Non-C's gamma error" not in results_markdown(small)
    assert "Where Non-C's gamma error" not in results_markdown(_summary(("pblf",)))
