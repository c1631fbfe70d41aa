"""Each page its own twin by default: two pages run their own methods on their own uploads at
once and neither sees the other's course, plots or results; a page over --max-visitors is told
the twin is full; with --shared a watcher's Reset is refused with a message and the presenter's
run goes on; 50 pages opened and closed leave the server's memory where it was."""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import expect

from planner.courses import semicircle
from planner.trajectory_io import save_csv
from tests.browser import (
    app_server,
    apply_course_length,
    choose,
    field,
    open_folder,
    upload_input,
    wait_status,
)

pytestmark = pytest.mark.browser

SERVE_ARGS: tuple[str, ...] = ()
"""This file's app.py serves each page its own twin (the default)."""


def test_two_visitors_run_their_own_twins_at_once(
    open_page: Callable[..., Any], app_url: str, tmp_path: Path
) -> None:
    """Page A uploads a course, triples its sensor noise and runs PBLF, page B runs Non-C on the
    built-in course with the errors as they were, both at the same time to the end; each page's
    course line, error fields and results are its own."""
    a = open_page(app_url, viewport={"width": 1100, "height": 800})
    b = open_page(app_url, viewport={"width": 1100, "height": 800})
    course = tmp_path / "visitor_a.csv"
    save_csv(semicircle(height=0.25), course)
    upload_input(a, "Upload trajectory").set_input_files(str(course))
    a.get_by_text(re.compile(r"course visitor_a\S* on d_prism")).first.wait_for(
        state="attached", timeout=60_000
    )
    open_folder(a, "Injected errors")
    noise = field(a, "Sensor noise scale")
    noise.fill("3")
    noise.press("Tab")
    apply = a.get_by_role("button", name=re.compile(r"^Apply errors .*not applied yet"))
    apply.wait_for(timeout=10_000)  # the label settled: the click lands on the button
    apply.click()
    a.get_by_text(re.compile("noise x3")).first.wait_for(state="attached", timeout=10_000)
    open_folder(a, "Injected errors")
    for page in (a, b):
        open_folder(page, "Course and mandrel")
        apply_course_length(page, 3)
    choose(b, "Method", "Non-C")
    for page in (a, b):
        wait_status(page, "ready: ")
    a.get_by_role("button", name="Run", exact=True).click()
    b.get_by_role("button", name="Run", exact=True).click()
    for page in (a, b):
        wait_status(page, "(running|finished)", 60_000)
    for page in (a, b):
        wait_status(page, "finished", 180_000)
    a.get_by_text("PBLF MAE", exact=True).first.wait_for(state="attached", timeout=10_000)
    b.get_by_text("Non-C MAE", exact=True).first.wait_for(state="attached", timeout=10_000)
    assert a.get_by_text("Non-C MAE", exact=True).count() == 0
    assert b.get_by_text("PBLF MAE", exact=True).count() == 0
    assert b.get_by_text(re.compile("visitor_a")).count() == 0
    assert b.get_by_text(re.compile("noise x3")).count() == 0
    open_folder(b, "Injected errors")
    expect(field(b, "Sensor noise scale")).to_have_value("1", timeout=10_000)
    news = re.compile(r"(applied|loaded|chosen|opened) on another page")
    assert a.get_by_text(news).count() == 0 and b.get_by_text(news).count() == 0
    a.get_by_text("this twin is yours", exact=False).first.wait_for(state="attached")


def test_a_reloaded_page_finds_its_twin_and_its_run(
    open_page: Callable[..., Any], app_url: str
) -> None:
    """A page that tripled its sensor noise and started a run is reloaded mid-run: it says its
    twin is back, shows the noise it applied and the run, which goes on to its results; a new
    page (another tab) gets a twin of its own with the errors as they were."""
    a = open_page(app_url, viewport={"width": 1100, "height": 800})
    open_folder(a, "Injected errors")
    noise = field(a, "Sensor noise scale")
    noise.fill("3")
    noise.press("Tab")
    apply = a.get_by_role("button", name=re.compile(r"^Apply errors .*not applied yet"))
    apply.wait_for(timeout=10_000)
    apply.click()
    a.get_by_text(re.compile("noise x3")).first.wait_for(state="attached", timeout=10_000)
    open_folder(a, "Course and mandrel")
    apply_course_length(a, 6)
    wait_status(a, "ready: ")
    a.get_by_role("button", name="Run", exact=True).click()
    wait_status(a, "running", 60_000)
    assert "tab=" in a.url  # the page named its tab in the websocket's address
    a.reload()
    a.get_by_text("Your twin is back").first.wait_for(timeout=60_000)
    wait_status(a, "(running|finished)", 30_000)
    a.get_by_text(re.compile("noise x3")).first.wait_for(state="attached", timeout=10_000)
    wait_status(a, "finished", 180_000)
    a.get_by_text("PBLF MAE", exact=True).first.wait_for(state="attached", timeout=10_000)
    b = open_page(app_url, viewport={"width": 1100, "height": 800})
    assert b.get_by_text("Your twin is back").count() == 0
    assert b.get_by_text(re.compile("noise x3")).count() == 0


def test_a_link_cannot_point_the_page_at_another_websocket(
    open_page: Callable[..., Any], app_url: str
) -> None:
    """A link that brings ?websocket= with another server and somebody's tab token opens the
    twin's own websocket, with a token of this tab's own."""
    foreign = "ws://127.0.0.1:9/?tab=0123456789abcdef0123456789abcdef"
    page = open_page(f"{app_url}/?websocket={foreign}")  # returns once the status is live
    own = app_url.replace("http://", "ws://")
    assert f"websocket={own}/?tab=" in page.url and "0123456789abcdef0123" not in page.url


def test_a_visitor_over_the_limit_is_told_the_twin_is_full(
    open_page: Callable[..., Any],
) -> None:
    """With --max-visitors 1 the second page says the twin is full and to try again; once the
    first page is closed, a new page gets a twin."""
    with app_server("--max-visitors", "1") as (url, _proc):
        first = open_page(url)
        second = open_page(url, ready=None)
        second.get_by_text(re.compile("The twin is full: 1 visitors")).first.wait_for(
            timeout=30_000
        )
        first.close()
        second.close()
        time.sleep(1.0)
        open_page(url)  # its status line shows: it has a twin


def test_with_shared_a_watchers_reset_is_refused_and_the_run_goes_on(
    open_page: Callable[..., Any],
) -> None:
    """The first page presents and runs at real time; the second watches, its Reset is refused
    with a message naming the presenter, and the presenter's run is still running."""
    with app_server("--shared") as (url, _proc):
        presenter = open_page(url)
        watcher = open_page(url)
        presenter.get_by_text("You present", exact=False).first.wait_for(timeout=20_000)
        watcher.get_by_text("You watch", exact=False).first.wait_for(timeout=20_000)
        wait_status(presenter, "ready: ")
        presenter.get_by_role("button", name="Run", exact=True).click()
        wait_status(watcher, "running", 60_000)
        watcher.get_by_role("button", name="Reset", exact=True).click()
        watcher.get_by_text("Only the presenter changes the twin").first.wait_for(timeout=20_000)
        time.sleep(1.0)
        wait_status(presenter, "running", 10_000)
        wait_status(watcher, "running", 10_000)
        presenter.get_by_text("Reset by", exact=False).count()  # nothing to wait for


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


@pytest.fixture
def quick_pages(chromium: Any) -> Iterator[Callable[[str], None]]:
    """Open a page at a URL, wait for its twin's status line, close it."""
    context = chromium.new_context(viewport={"width": 900, "height": 600})

    def visit(url: str) -> None:
        page = context.new_page()
        try:
            page.goto(url)
            page.get_by_text(re.compile(r"^status: ")).first.wait_for(timeout=60_000)
        finally:
            page.close()

    yield visit
    context.close()


def test_fifty_pages_opened_and_closed_leave_memory_flat(
    quick_pages: Callable[[str], None],
) -> None:
    """The server's resident memory after 50 pages opened and closed (each its own twin) is
    within 15 MB of where it was after the first 10 (the allocator's warm-up; it grew 30 MB when
    every twin mounted a new mandrel mesh, whose lists pybullet keeps)."""
    with app_server() as (url, proc):
        for _ in range(10):
            quick_pages(url)
        time.sleep(2.0)
        before = _rss_mb(proc.pid)
        for _ in range(50):
            quick_pages(url)
        time.sleep(3.0)
        after = _rss_mb(proc.pid)
        print(f"server RSS after 10 pages {before:.1f} MB, after 50 more {after:.1f} MB")
        assert after - before < 15.0, (before, after)
