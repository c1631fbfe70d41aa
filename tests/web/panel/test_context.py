"""A 'planning...' notification stays at least PLANNING_NOTE_MIN_S once its course is planned
(a course planned before comes back in milliseconds, and its notice was taken down before the
page ever saw it), then goes with the next snapshot; a newer 'planning...' notice on the same
subject waits for its own course (a page stand-in that records what it is shown)."""

from __future__ import annotations

import time
from typing import Any

import pytest
import viser

from twin.model.cell import nominal_cell
from twin.web.panel.context import PLANNING_NOTE_MIN_S, PanelContext


class _Note:
    def __init__(self, body: str) -> None:
        self.body, self.removed = body, False

    def remove(self) -> None:
        self.removed = True


class _Page:
    """What notify uses of a page: its id and add_notification."""

    client_id = 7

    def __init__(self) -> None:
        self.notes: list[_Note] = []

    def add_notification(self, title: str, body: str, **_: Any) -> _Note:
        self.notes.append(_Note(body))
        return self.notes[-1]


@pytest.fixture
def ctx(server: viser.ViserServer) -> Any:
    return PanelContext(server, nominal_cell(), scene=None)  # type: ignore[arg-type]


def test_a_planning_notice_of_a_course_planned_at_once_stays_its_minimum(ctx: Any) -> None:
    """Planned at once: still up; after PLANNING_NOTE_MIN_S the next snapshot takes it down."""
    page = _Page()
    ctx.notify(page, "Course chosen", "semicircle on its mandrel d_prism: planning...")
    ctx.close_planning_notes()
    ctx.take_down_planned()
    assert not page.notes[0].removed
    time.sleep(PLANNING_NOTE_MIN_S + 0.05)
    ctx.take_down_planned()
    assert page.notes[0].removed


def test_a_planning_notice_shown_long_enough_goes_with_its_plan(ctx: Any) -> None:
    """A notice older than the minimum goes as soon as its course is planned."""
    page = _Page()
    ctx.notify(
        page, "Trajectory loaded", "my.csv: 767 samples, on the mandrel now loaded; planning..."
    )
    time.sleep(PLANNING_NOTE_MIN_S + 0.05)
    ctx.close_planning_notes()
    assert page.notes[0].removed


def test_a_newer_planning_notice_waits_for_its_own_course(ctx: Any) -> None:
    """The first course planned, a second notice on the same subject shown: the first is
    replaced at once, and the second is not taken down by the first one's plan."""
    page = _Page()
    ctx.notify(page, "Course chosen", "semicircle on its mandrel d_prism: planning...")
    ctx.close_planning_notes()
    ctx.notify(page, "Course chosen", "y_shape on its mandrel y_shape: planning...")
    assert page.notes[0].removed  # replaced: the latest result is the one in view
    time.sleep(PLANNING_NOTE_MIN_S + 0.05)
    ctx.take_down_planned()
    assert not page.notes[1].removed
    ctx.close_planning_notes()
    assert page.notes[1].removed


def test_a_notice_that_is_not_planning_is_left_to_its_own_time(ctx: Any) -> None:
    """A green notice without 'planning...' is not taken down by a plan."""
    page = _Page()
    ctx.notify(page, "Mandrel loaded", "cyl.stl: 96 triangles")
    time.sleep(PLANNING_NOTE_MIN_S + 0.05)
    ctx.close_planning_notes()
    assert not page.notes[0].removed
