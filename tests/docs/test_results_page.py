"""docs/results.md and the README's headline table print what fresh runs give."""

from __future__ import annotations

from typing import Any

from docs import gen_results
from docs.sections import section


def test_every_printed_figure_matches_a_fresh_run(fresh_runs: dict[str, dict[str, Any]]) -> None:
    """Every number of docs/results.md is a fresh run's to its last printed digit (one unit of
    it allowed for another machine's rounding), and its words are what the script writes."""
    printed = gen_results.PAGE.read_text()
    assert gen_results.differences(printed, gen_results.render(fresh_runs)) == [], (
        "docs/results.md is stale: run python -m docs.gen_results"
    )


def test_the_readme_headline_table_matches_a_fresh_run(
    fresh_runs: dict[str, dict[str, Any]],
) -> None:
    """The README's results table is the one the same fresh runs give."""
    readme = gen_results.README.read_text()
    fresh = section(gen_results.with_headline(readme, fresh_runs), "results")
    assert gen_results.differences(section(readme, "results"), fresh) == [], (
        "README.md's results table is stale: run python -m docs.gen_results"
    )


def test_the_comparison_catches_a_changed_figure(fresh_runs: dict[str, dict[str, Any]]) -> None:
    """The check is not vacuous: a figure moved by two units of its last digit is reported, one
    moved by less than one unit is not, nor another machine's name and library versions."""
    page = gen_results.render(fresh_runs)
    assert "| 62.15 |" in page
    assert gen_results.differences(page.replace("| 62.15 |", "| 62.17 |", 1), page) != []
    assert gen_results.differences(page.replace("| 62.15 |", "| 62.16 |", 1), page) == []
    assert gen_results.differences(page.replace("Non-C", "Non-D", 1), page) != []
    machine = next(ln for ln in page.split("\n") if ln.startswith(gen_results.COMPUTED_ON))
    other = page.replace(machine, f"{gen_results.COMPUTED_ON} `aarch64; numpy 9.1.2`.")
    assert gen_results.differences(other, page) == []
