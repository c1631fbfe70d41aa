"""app.py in a real browser: the page loads and shows the cell (Playwright + Debian Chromium)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from tests.browser import SCREENSHOTS

pytestmark = pytest.mark.browser


def test_page_loads_and_shows_the_cell(open_page: Callable[..., Any], app_url: str) -> None:
    """The web twin serves a page with the 3D canvas and the cell description, and no share button."""
    page = open_page(app_url, viewport={"width": 960, "height": 600}, ready=None)
    page.wait_for_selector("canvas", timeout=30_000)
    page.get_by_text("AFP cell digital twin").wait_for(timeout=30_000)
    page.wait_for_timeout(2500)  # let the meshes arrive and render
    SCREENSHOTS.mkdir(exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / "cell.png"))
    assert page.get_by_role("button", name="Share").count() == 0
