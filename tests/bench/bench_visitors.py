"""Benchmark: 1, 4 and 8 visitors, each running their own twin at real time (not a test).

Serves the twin in this process with one twin per page (the default), connects N headless
Chromium pages (Debian's chromium through Playwright; small windows, 480 x 360, because the pages
render their WebGL in software on this same machine, a cost a visitor's own machine carries in
use), starts every page's run at real-time speed
(PBLF on the default course) and measures, from the server side over ``SECONDS``, each twin's
achieved speed (simulated over wall time), the slowest and the mean, the scene updates a second
of the slowest twin, and the server process's resident memory. One JSON line per N.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from tests.browser import CHROMIUM, CHROMIUM_ARGS

SECONDS = 15.0
VISITORS = (1, 4, 8)


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def one(n: int) -> dict[str, object]:
    from playwright.sync_api import sync_playwright

    from twin.web.serve import build_site
    from twin.web.session_commands import RunCmd

    rss0 = _rss_mb()
    server, site = build_site("127.0.0.1", 0, max_visitors=max(VISITORS))
    url = f"http://127.0.0.1:{server.get_port()}"
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            for _ in range(n):
                page = browser.new_page(viewport={"width": 480, "height": 360})
                page.goto(url)
            deadline = time.time() + 180
            while time.time() < deadline:
                twins = list(site.twins.values())
                if len(twins) == n and all(t.session.status.startswith("ready") for t in twins):
                    break
                time.sleep(0.2)
            twins = list(site.twins.values())
            for t in twins:
                t.session.post(RunCmd())
            time.sleep(3.0)
            t0 = time.perf_counter()
            sim0 = [t.session.sim_time for t in twins]
            ticks0 = [t.session.scene_ticks for t in twins]
            time.sleep(SECONDS)
            wall = time.perf_counter() - t0
            speeds = [(t.session.sim_time - s) / wall for t, s in zip(twins, sim0, strict=True)]
            ticks = [(t.session.scene_ticks - k) / wall for t, k in zip(twins, ticks0, strict=True)]
            rss = _rss_mb()
            browser.close()
        slowest = min(range(len(speeds)), key=lambda i: speeds[i])
        return {
            "bench": "visitors",
            "visitors": n,
            "twins": len(twins),
            "slowest_speed": round(speeds[slowest], 3),
            "mean_speed": round(sum(speeds) / len(speeds), 3),
            "slowest_scene_updates_hz": round(ticks[slowest], 1),
            "server_rss_mb": round(rss, 1),
            "server_rss_before_mb": round(rss0, 1),
            "wall_s": round(wall, 1),
        }
    finally:
        site.stop()
        server.stop()


def main() -> None:
    for n in VISITORS:
        print(json.dumps(one(n)), flush=True)


if __name__ == "__main__":
    main()
