"""Take the README's pictures of the page: ``python -m docs.take_screenshots`` (about 2 min).

Builds the twin in this process (as app.py does), opens it in Debian's Chromium at 1400 x 900 and
writes docs/first_screen.png (the page as it opens), docs/compare_finished.png (Compare run to the
end at full speed, results in view), docs/plan_preview.png (the Y course's plan preview,
posed at mid-course) and docs/ply_laid.png (a 3-course ply laid by the published PBLF, the
camera close on the part). ``python -m docs.take_screenshots ply`` takes the last one only.

The page is a visitor's, as ``app.py serve`` gives each page its own twin. Beside the pictures it
writes docs/screenshots.json: the first screen's texts as the page showed them (the intro and the
line that names the methods), which tests/docs/test_screenshots.py compares with what the page
would show now: a picture older than its page fails that test.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

from tests.browser import CHROMIUM, CHROMIUM_ARGS

DOCS = Path(__file__).resolve().parent
FINGERPRINT = DOCS / "screenshots.json"
"""The first screen's texts when its picture was taken (``first_screen_texts``)."""
INTRO = re.compile(r"^AFP cell digital twin: ")
METHODS = re.compile(r"^Methods to compare: ")


def first_screen_texts(page: Any) -> dict[str, str]:
    """The intro and the methods line as the page shows them (their paragraphs' text, no
    markup)."""
    return {
        key: page.locator("p").filter(has_text=pattern).first.inner_text().strip()
        for key, pattern in (("intro", INTRO), ("methods", METHODS))
    }


def _choose(page: Any, label: str, option: str) -> None:
    page.get_by_label(label, exact=True).first.click()
    page.get_by_role("option", name=option, exact=True).click()


def _fold(page: Any, folder: str) -> None:
    page.get_by_text(folder, exact=True).first.click()
    time.sleep(0.5)


def _ply_picture(page: Any, server: Any, session: Any) -> None:
    """docs/ply_laid.png: three courses laid by PBLF, tow coloured by lateral deviation."""
    _fold(page, "Tow and ply")
    ply = page.get_by_label(re.compile(r"^Ply courses")).first
    ply.fill("3")
    ply.press("Tab")
    page.get_by_role("button", name="Apply tow and ply (resets the run)").click()
    page.get_by_text(re.compile(r"^status: ready: .*a ply of 3")).wait_for(timeout=180_000)
    _choose(page, "Method", "PBLF")
    _choose(page, "Speed", "as fast as possible")
    page.get_by_role("button", name="Run", exact=True).click()
    page.get_by_text(re.compile(r"^status: finished")).wait_for(timeout=300_000)
    snap = session.scene_snapshot()
    T = snap.parts.stage  # F_ref in F_pb: look at the course's height on the part
    target = T[:3, :3] @ [0.0, 0.0, 0.26] + T[:3, 3]
    for client in server.get_clients().values():
        # Position first (it drags look_at along), then the point to look at.
        client.camera.position = tuple(target + [-0.30, -0.26, 0.20])
        client.camera.look_at = tuple(target)
    time.sleep(3)
    page.screenshot(path=str(DOCS / "ply_laid.png"))


def main() -> None:
    """Write the four pictures (the ply's alone with the argument ``ply``)."""
    import sys

    from playwright.sync_api import sync_playwright

    from twin.web.serve import build_site
    from twin.web.session_commands import PreviewCmd

    server, site = build_site("127.0.0.1", 0)
    url = f"http://127.0.0.1:{server.get_port()}"
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(url)
            page.get_by_text(re.compile(r"^status: ready")).wait_for(timeout=120_000)
            session = next(iter(site.twins.values())).session  # the page's own twin
            time.sleep(3)
            if sys.argv[1:] == ["ply"]:
                _ply_picture(page, server, session)
                browser.close()
                return
            page.screenshot(path=str(DOCS / "first_screen.png"))
            texts = {"first_screen.png": first_screen_texts(page)}
            FINGERPRINT.write_text(json.dumps(texts, indent=2) + "\n", encoding="utf-8")
            _choose(page, "Method", "Compare all methods")
            _choose(page, "Speed", "as fast as possible")
            page.get_by_text(re.compile(r"^status: ready")).wait_for(timeout=60_000)
            page.get_by_role("button", name="Run", exact=True).click()
            page.get_by_text(re.compile(r"^status: finished")).wait_for(timeout=300_000)
            _fold(page, "Plots")
            time.sleep(2)
            page.screenshot(path=str(DOCS / "compare_finished.png"))
            _fold(page, "Results")
            _choose(page, "Method", "PBLF")
            _fold(page, "Course and mandrel")
            _choose(page, "Trajectory", "y_shape")
            page.get_by_text(re.compile(r"^status: ready: y_shape")).wait_for(timeout=120_000)
            _fold(page, "Course and mandrel")
            _fold(page, "Run")
            _fold(page, "Plan preview")
            k = len(session.latest.planned.trajectory) // 2
            session.post(PreviewCmd(k))
            time.sleep(3)
            page.screenshot(path=str(DOCS / "plan_preview.png"))
            _fold(page, "Plan preview")
            _fold(page, "Run")
            _fold(page, "Course and mandrel")
            _choose(page, "Trajectory", "semicircle")
            page.get_by_text(re.compile(r"^status: ready: semicircle")).wait_for(timeout=120_000)
            _fold(page, "Course and mandrel")
            _ply_picture(page, server, session)
            browser.close()
    finally:
        site.stop()
        server.stop()


if __name__ == "__main__":
    main()
