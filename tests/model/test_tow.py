"""twin/model/tow.py: every figure in its documented range, and a tow no wider than its roller."""

from __future__ import annotations

import pytest

from tests.cli import assert_one_error_line, run_app
from twin.model.errors import ScenarioError
from twin.model.tow import TowSpec


def test_a_tow_wider_than_its_roller_is_refused_with_both_widths() -> None:
    """50 mm of tow under a 12.7 mm roller is refused (the roller must press all of it); as wide
    as the roller is allowed."""
    with pytest.raises(ScenarioError, match=r"50 mm is wider than the 12\.7 mm roller") as e:
        TowSpec(tow_width_mm=50.0)
    assert e.value.field == "tow_width_mm"
    assert TowSpec(tow_width_mm=12.7).tow_width_mm == 12.7


def test_the_command_line_refuses_it_in_one_line() -> None:
    r = run_app("run", "--out", "unused", "--tow-width", "50")
    assert_one_error_line(r, "--tow-width 50 mm is wider than the 12.7 mm roller")
