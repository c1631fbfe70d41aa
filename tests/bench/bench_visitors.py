"""Benchmark: 1, 4 and 8 visitors, each running their own twin at real time (not a test).

Serves the twin in this process with one twin per page (the default), connects N visitors,
starts every twin's run at real-time speed (PBLF on the default course) and measures, from the
server side over ``SECONDS``, each twin's achieved speed (simulated over wall time), the slowest
and the mean, the scene updates a second of the slowest twin, and the server process's resident
memory. One JSON line per N and kind of visitor:

- ``websocket``: each visitor a websocket client that reads every message the page would be sent
  and draws nothing: the server's whole cost (twins, scene and panel messages, sending), which is
  what a server with visitors on their own machines carries;
- ``chromium``: each visitor a headless Debian Chromium page (480 x 360) on this same machine,
  whose software WebGL takes the same two cores from the twins (a cost a visitor's own machine
  carries in use): a floor, not the server's capacity.

``python -m tests.bench.bench_visitors [websocket|chromium]`` (both when not given).
"""

from __future__ import annotations

import asyncio
import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from tests.browser import CHROMIUM, CHROMIUM_ARGS

SECONDS = 15.0
VISITORS = (1, 4, 8)
KINDS = ("websocket", "chromium")


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _read_all(url: str, n: int, read: Any, stop: Any) -> None:
    """n websocket clients of the page at url reading (and dropping) every message until stop is
    set, adding the bytes read to read.value (run in a process of its own)."""
    import msgspec
    import viser
    import websockets
    from viser._messages import ViewerCameraMessage

    camera = ViewerCameraMessage(
        (1.0, 0.0, 0.0, 0.0), (3.0, 0.0, 1.0), 0.8, 0.01, 100.0, 360, 480, (0, 0, 0), (0, 0, 1.0)
    )

    async def visitor() -> None:
        async with websockets.connect(
            url.replace("http://", "ws://"),
            origin=url,  # type: ignore[arg-type]
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
        ) as ws:
            # The camera message that makes viser count the page as connected (and build its twin).
            await ws.send(msgspec.msgpack.encode(camera.as_serializable_dict()))
            while not stop.is_set():
                try:
                    message = await asyncio.wait_for(ws.recv(), 0.5)
                except TimeoutError:
                    continue
                with read.get_lock():
                    read.value += len(message)

    async def all_of_them() -> None:
        await asyncio.gather(*(visitor() for _ in range(n)), return_exceptions=True)

    asyncio.run(all_of_them())


@contextmanager
def websocket_visitors(url: str, n: int) -> Iterator[Callable[[], int]]:
    """n websocket clients of the page at url, reading (and dropping) every message, in a process
    of their own (in the server's, their reading took the twins' interpreter lock); yields a
    function that says how many bytes they have read."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    read = ctx.Value("q", 0)
    stop = ctx.Event()
    proc = ctx.Process(target=_read_all, args=(url, n, read, stop), daemon=True)
    proc.start()
    try:
        yield lambda: int(read.value)
    finally:
        stop.set()
        proc.join(10)
        if proc.is_alive():
            proc.kill()


@contextmanager
def chromium_visitors(url: str, n: int) -> Iterator[Callable[[], int]]:
    """n headless Chromium pages at url (480 x 360)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        for _ in range(n):
            page = browser.new_page(viewport={"width": 480, "height": 360})
            page.goto(url)
        try:
            yield lambda: 0
        finally:
            browser.close()


def one(n: int, kind: str) -> dict[str, object]:
    from twin.web.serve import build_site
    from twin.web.session_commands import RunCmd

    rss0 = _rss_mb()
    server, site = build_site("127.0.0.1", 0, max_visitors=max(VISITORS))
    url = f"http://127.0.0.1:{server.get_port()}"
    visitors = websocket_visitors if kind == "websocket" else chromium_visitors
    try:
        with visitors(url, n) as bytes_read:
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
            read0 = bytes_read()
            time.sleep(SECONDS)
            wall = time.perf_counter() - t0
            speeds = [(t.session.sim_time - s) / wall for t, s in zip(twins, sim0, strict=True)]
            ticks = [(t.session.scene_ticks - k) / wall for t, k in zip(twins, ticks0, strict=True)]
            sent = (bytes_read() - read0) / wall
            rss = _rss_mb()
        slowest = min(range(len(speeds)), key=lambda i: speeds[i])
        row: dict[str, object] = {
            "bench": "visitors",
            "visitors": n,
            "kind": kind,
            "twins": len(twins),
            "slowest_speed": round(speeds[slowest], 3),
            "mean_speed": round(sum(speeds) / len(speeds), 3),
            "slowest_scene_updates_hz": round(ticks[slowest], 1),
            "server_rss_mb": round(rss, 1),
            "server_rss_before_mb": round(rss0, 1),
            "wall_s": round(wall, 1),
        }
        if kind == "websocket":
            row["sent_kib_per_s_per_visitor"] = round(sent / 1024 / max(n, 1), 1)
        return row
    finally:
        site.stop()
        server.stop()


def main(argv: list[str]) -> None:
    kinds = argv or list(KINDS)
    for kind in kinds:
        if kind not in KINDS:
            raise SystemExit(f"bench_visitors: unknown kind {kind!r}; choose {' or '.join(KINDS)}")
        for n in VISITORS:
            print(json.dumps(one(n, kind)), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
