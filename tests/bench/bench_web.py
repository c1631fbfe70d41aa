"""Benchmark: the web twin with three pages connected (not a test).

Starts the twin in this process, connects three headless Chromium pages (Debian's chromium through
Playwright), runs PBLF at real-time speed for a while and reports, from the server side, the ratio
of simulated to wall time and the rate of scene updates sent to the pages.
"""

from __future__ import annotations

import json
import time

from tests.browser import CHROMIUM, CHROMIUM_ARGS


def main(seconds: float = 15.0, pages: int = 3) -> None:
    """Print one JSON line."""
    from playwright.sync_api import sync_playwright

    import app
    from twin.web.session_commands import RunCmd

    server, session = app.build_twin("127.0.0.1", 0)
    url = f"http://127.0.0.1:{server.get_port()}"
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            tabs = []
            for _ in range(pages):
                page = browser.new_page(viewport={"width": 960, "height": 640})
                page.goto(url)
                tabs.append(page)
            deadline = time.time() + 120
            while session.status.startswith(("loading", "planning")) and time.time() < deadline:
                time.sleep(0.2)
            time.sleep(3.0)
            session.post(RunCmd())
            time.sleep(2.0)
            t0, sim0, ticks0 = time.perf_counter(), session.sim_time, session.scene_ticks
            time.sleep(seconds)
            t1, sim1, ticks1 = time.perf_counter(), session.sim_time, session.scene_ticks
            browser.close()
        wall = t1 - t0
        print(json.dumps({"bench": "web", "pages": pages, "wall_s": round(wall, 2), "sim_over_wall": round((sim1 - sim0) / wall, 3),
                          "scene_updates_hz": round((ticks1 - ticks0) / wall, 1)}))  # fmt: skip
    finally:
        session.stop()
        server.stop()


if __name__ == "__main__":
    main()
