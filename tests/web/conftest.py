"""Fixtures of the browser tests: one Chromium and one app.py per test file, and pages that are
closed after each test, passed or failed.

A test file sets the window of its pages by overriding ``viewport``; a file that needs its own
server (a viser server of its own, app.py with other options) opens pages on it with
``open_page(url)``. A file's Chromium is launched only when one of its tests asks for a page.
Each file gets a new browser, as it did before these fixtures, so no file's pages run in one
that earlier files have used; one for the whole session would save about a second a file."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from tests.browser import LIVE, app_server, launch_chromium, page_at

VIEWPORT = {"width": 1200, "height": 900}
"""The pages' window unless a test file overrides ``viewport``."""


@pytest.fixture(scope="module")
def chromium() -> Iterator[Any]:
    """Debian's Chromium driven by Playwright for the test file (skipped when not installed)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = launch_chromium(p)
        try:
            yield browser
        finally:
            browser.close()


SERVE_ARGS: tuple[str, ...] = ("--shared",)
"""How the test files' ``app.py`` serves unless a file sets its own ``SERVE_ARGS``: one twin for
every page (presenter mode), the page of each test presenting in turn, so that a later page of a
test sees what an earlier one did; test_visitors.py serves each page its own twin."""


@pytest.fixture(scope="module")
def app_url(request: pytest.FixtureRequest) -> Iterator[str]:
    """The URL of an ``app.py`` serving on a free port for the test file; stopped after it, and a
    failure the twin logged of its own fails its last test."""
    args = getattr(request.module, "SERVE_ARGS", SERVE_ARGS)
    with app_server(*args) as (url, _proc):
        yield url


@pytest.fixture
def viewport() -> dict[str, int]:
    """The window [px] of the pages opened by ``open_page`` and ``page``."""
    return dict(VIEWPORT)


@pytest.fixture
def open_page(chromium: Any, viewport: dict[str, int]) -> Iterator[Callable[..., Any]]:
    """``open_page(url, viewport=..., ready=LIVE, timeout=120_000)``: a new page at url in the
    file's window (or the one given; None: Playwright's 1280 x 720), returned once a text matching
    ready shows (None: once loaded); closed after the test."""
    pages: list[Any] = []

    def open_(
        url: str,
        viewport: dict[str, int] | None = viewport,
        ready: Any = LIVE,
        timeout: float = 120_000,
    ) -> Any:
        pages.append(page_at(chromium, url, viewport, ready, timeout))
        return pages[-1]

    yield open_
    for page in pages:
        if not page.is_closed():
            page.close()


@pytest.fixture
def page(open_page: Callable[..., Any], app_url: str) -> Any:
    """A page on the file's app.py, its status line shown (connected, not planning)."""
    return open_page(app_url)
