"""twin/model/errors.py: values in messages stay one line and short; a long path keeps its file
name."""

from __future__ import annotations

from pathlib import Path

import pytest

from twin.model.errors import shown, shown_path


def test_a_long_path_loses_its_start_never_its_file_name() -> None:
    """Cut to the length asked, '...' in front, the file name whole; a short path as it is."""
    deep = "/tmp/" + "/".join(["a_rather_long_folder_name"] * 6) + "/nope.csv"
    cut = shown_path(deep)
    assert len(cut) == 80 and cut.startswith("'...") and cut.endswith("/nope.csv'")
    assert shown_path(Path("runs/c.csv")) == "'runs/c.csv'"


def test_text_is_quoted_with_line_breaks_written_out_and_cut_at_its_end() -> None:
    """shown keeps the start of text (a value), shown_path the end (a path); both one line."""
    assert shown("a\nb") == "'a\\nb'" and shown_path("a\nb.csv") == "'a\\nb.csv'"
    assert shown("x" * 100, 20) == "'" + "x" * 15 + "...'"
    assert shown(3.5) == "3.5"


def test_an_integer_too_long_to_read_is_found_by_line_and_column_in_every_reader() -> None:
    """JSON and TOML readers raise a bare ValueError on an integer of over 4300 digits; the
    trajectory, gains and study readers each turn it into their one-line error with its place,
    and an integer beyond a float's range is not a finite number (math.isfinite would raise)."""
    from planner.trajectory_io import TrajectoryError, parse_json
    from twin.control.gains_file import gains_from_text
    from twin.model.errors import ScenarioError, overlong_number
    from twin.model.ranges import finite_number
    from twin.study.spec import StudyError, study_from_text

    big = "1" + "0" * 5000
    assert overlong_number(f"a\nb = {big}") == (
        "line 2, column 5: a number of 5001 digits, more than can be read and far outside any range"
    )
    with pytest.raises(TrajectoryError, match=r"^a\.json, line 2, column 10: a number of 5001"):
        parse_json(f'{{"units": {{}},\n "t_s": [{big}]}}', "a.json")
    with pytest.raises(ScenarioError, match=r"g\.json, line 1, column 20: a number of 5001"):
        gains_from_text(f'{{"gains": {{"k_s1": {big}}}}}', "g.json")
    with pytest.raises(StudyError, match=r"s\.toml, line 1, column 10: a number of 5001"):
        study_from_text(f"seeds = [{big}]\n", Path("s.toml"))
    assert not finite_number(10**400) and not finite_number(True) and finite_number(10**300)
    from twin.model.ranges import NumberRange

    assert not NumberRange(0.0, 1.0).contains(10**400)  # float() of it raised OverflowError
    with pytest.raises(ScenarioError, match="is not a finite number"):
        gains_from_text('{"gains": {"k_s1": 1' + "0" * 400 + "}}", "g.json")
