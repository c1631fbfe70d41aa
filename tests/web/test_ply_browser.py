"""The tow and the ply in the browser (Chromium): a 3-course ply on each built-in course, laid
and reported on the page."""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import pytest

from tests.browser import (
    apply_course_length,
    choose,
    field,
    page_at,
    wait_note,
    wait_status,
    watch_notes,
)

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def page(chromium: Any, app_url: str) -> Iterator[Any]:
    """One page on the file's app.py for both courses (the second goes on from the first's
    settings), once the twin is ready; closed after them."""
    pg = page_at(
        chromium, app_url, {"width": 1200, "height": 860}, re.compile("^status: ready"), 180_000
    )
    try:
        yield pg
    finally:
        pg.close()


def _wait_status(page: Any, pattern: str, timeout: float = 180_000) -> None:
    wait_status(page, pattern, timeout)


@pytest.mark.parametrize("course", ["semicircle", "y_shape"])
def test_a_three_course_ply_is_laid_and_reported(page: Any, course: str) -> None:
    """Ply 3 on a built-in: the page plans three courses, lays them one after the other with
    PBLF-FF (each cut after 6 s) and shows the tow's placement and the ply's gaps and overlaps in
    the results."""
    if course == "semicircle":
        page.get_by_text("Tow and ply", exact=True).first.click()
        ply = field(page, "Ply courses")
        ply.fill("3")
        ply.press("Tab")
        watch_notes(page)  # its "planning..." goes when the ply is planned
        apply = page.get_by_role("button", name=re.compile(r"^Apply tow and ply.*not applied yet"))
        apply.wait_for(timeout=10_000)  # the label settled: the click lands on the button
        apply.click()
        wait_note(page, r"a ply of 3 course\(s\): planning", timeout=10_000)
        page.get_by_text("Course and mandrel", exact=True).first.click()
        apply_course_length(page, 6)  # kept for the y_shape case: the page stays
    else:
        choose(page, "Trajectory", "y_shape")
    _wait_status(page, rf"ready: {course} on .*\(a ply of 3 courses\)")
    choose(page, "Method", "PBLF-FF")
    choose(page, "Speed", "as fast as possible")
    _wait_status(page, "ready")
    page.get_by_role("button", name="Run", exact=True).click()
    # A course lasts well under a second as fast as possible: the page may show the next one (or
    # the end) before the browser has drawn the status of the second.
    _wait_status(page, r"(running: course [23] of 3|finished: 3 courses)", timeout=120_000)
    _wait_status(page, r"finished: 3 courses.*, the last to t = ", timeout=180_000)
    text = page.inner_text("body")
    assert "The tow as laid" in text and "The ply" in text
    # A row per method under the quantities' headers (units in the headers).
    ply_table = (
        r"courses\s+max gap \[mm\]\s+max overlap \[mm\]\s+within gap/overlap tol\. \[%\]\s+"
        r"\S+\s+3\s+\d+\.\d{3}\s+\d+\.\d{3}\s+\d+\.\d"
    )
    assert re.search(ply_table, text), text[-2000:]
