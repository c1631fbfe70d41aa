"""app.py in a real browser: the page loads and shows the cell (Playwright + Debian Chromium)."""

from __future__ import annotations

import pytest

from tests.browser import CHROMIUM, CHROMIUM_ARGS, SCREENSHOTS, app_server, require_chromium

pytestmark = pytest.mark.browser


def test_page_loads_and_shows_the_cell() -> None:
    """The web twin serves a page with the 3D canvas and the cell description, and no share button."""
    require_chromium()
    from playwright.sync_api import sync_playwright

    with app_server() as (url, _proc), sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 960, "height": 600})
            page.goto(url)
            page.wait_for_selector("canvas", timeout=30_000)
            page.get_by_text("AFP cell digital twin").wait_for(timeout=30_000)
            page.wait_for_timeout(2500)  # let the meshes arrive and render
            SCREENSHOTS.mkdir(exist_ok=True)
            page.screenshot(path=str(SCREENSHOTS / "cell.png"))
            assert page.get_by_role("button", name="Share").count() == 0
        finally:
            browser.close()
