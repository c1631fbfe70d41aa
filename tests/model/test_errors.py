"""twin/model/errors.py: values in messages stay one line and short; a long path keeps its file
name."""

from __future__ import annotations

from pathlib import Path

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
