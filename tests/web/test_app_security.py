"""The running twin under attack from a browser: HTML in a file name stays text on every page,
and a foreign origin or a rebound host name cannot reach the twin while its own page still can."""

from __future__ import annotations

import http.client
import re
import socket
from collections.abc import Callable
from typing import Any
from urllib.parse import urlparse

import pytest
import websockets.exceptions
import websockets.sync.client
import websockets.typing
from playwright.sync_api import expect

from planner.courses import semicircle
from tests.browser import READY, upload_input, wait_note, watch_notes
from tests.web.test_origin_guard import SUBPROTOCOL

pytestmark = pytest.mark.browser

HOSTILE = '<iframe srcdoc="&lt;script&gt;parent.__x=1&lt;&#47;script&gt;">.csv'
"""A legal file name that is a script as markup."""


@pytest.fixture
def viewport() -> dict[str, int]:
    """This file's window [px]."""
    return {"width": 1100, "height": 760}


@pytest.fixture
def page(open_page: Callable[..., Any], app_url: str) -> Any:
    """A page on the file's app.py once its status is ready."""
    return open_page(app_url, ready=re.compile(r"^status: ready"))


def _csv_bytes() -> bytes:
    tr = semicircle(height=0.25)
    rows = ["t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg"]
    for t, p in zip(tr.t, tr.poses, strict=True):
        rows.append(",".join(f"{v:.9g}" for v in (t, *(p[:3] * 1e3), *(p[3:] * 57.29577951308232))))
    return ("\n".join(rows) + "\n").encode()


def _status(page: Any) -> str:
    return str(page.get_by_text(re.compile(r"^status:")).first.inner_text())


def _no_injection(page: Any) -> None:
    assert page.evaluate("() => window.__x === undefined")
    assert page.locator("iframe").count() == 0


def test_html_in_an_upload_name_runs_on_no_page_and_shows_as_text(
    page: Any, open_page: Callable[..., Any], app_url: str
) -> None:
    """A trajectory uploaded under a script-bearing name loads, and every page shows the name."""
    # The "planning..." notice goes when the course is planned, possibly between two looks:
    # watch for it rather than look for it.
    watch_notes(page)
    upload_input(page, "Upload trajectory").set_input_files(
        {"name": HOSTILE, "mimeType": "text/csv", "buffer": _csv_bytes()}
    )
    wait_note(page, r"\">\.csv: \d+ samples, [\d.]+ s, on the mandrel now loaded", 30_000)
    page.get_by_text(f"course: {HOSTILE} on d_prism", exact=False).wait_for(
        state="attached", timeout=120_000
    )
    _no_injection(page)
    later = open_page(app_url, viewport={"width": 900, "height": 600}, ready=None)
    later.get_by_text(f"course: {HOSTILE} on d_prism", exact=False).wait_for(
        state="attached", timeout=60_000
    )
    later.get_by_text(re.compile(r"^status: ready")).wait_for(timeout=60_000)
    _no_injection(later)
    _no_injection(page)


def _ws_first_message(port: int, origin: str | None, host: str = "127.0.0.1") -> bytes | str:
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    with websockets.sync.client.connect(
        f"ws://{host}:{port}/",
        sock=sock,
        origin=None if origin is None else websockets.typing.Origin(origin),
        subprotocols=[websockets.typing.Subprotocol(SUBPROTOCOL)],
        open_timeout=10,
        close_timeout=2,
    ) as ws:
        return ws.recv(timeout=10)


def test_a_foreign_origin_is_refused_and_the_pages_own_connects(app_url: str) -> None:
    """The twin's websocket refuses Origin evil.example (403) and streams to its own origin."""
    port = urlparse(app_url).port
    assert port is not None
    with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
        _ws_first_message(port, "http://evil.example")
    assert refused.value.response.status_code == 403
    assert _ws_first_message(port, f"http://127.0.0.1:{port}")


def test_a_rebound_host_name_gets_403(app_url: str) -> None:
    """GET / with Host evil.example (DNS rebinding) is refused; with the bound address it is served."""
    port = urlparse(app_url).port
    assert port is not None
    for host, status in ((f"evil.example:{port}", 403), (f"127.0.0.1:{port}", 200)):
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
        try:
            conn.putrequest("GET", "/", skip_host=True)
            conn.putheader("Host", host)
            conn.endheaders()
            assert conn.getresponse().status == status
        finally:
            conn.close()


def test_fifteen_bad_uploads_in_a_row_each_show_their_message(page: Any) -> None:
    """Each of 15 bad CSVs shows its own refusal, and only the latest one stays on the page."""
    header = "t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg\n0,60,0,255,0,0,0\n"
    for i in range(15):
        upload_input(page, "Upload trajectory").set_input_files(
            {
                "name": f"bad_{i}.csv",
                "mimeType": "text/csv",
                "buffer": (header + f"1,61,oops{i},255,0,0,0\n").encode(),
            }
        )
        page.get_by_text(
            f"bad_{i}.csv, line 3, column 3 (y_mm): 'oops{i}' is not a number"
        ).wait_for(timeout=30_000)
    # The replaced ones close with an animation: give them the time to go.
    expect(page.get_by_text("Trajectory refused", exact=True)).to_have_count(1, timeout=10_000)


def _long_csv(repeats: int) -> bytes:
    """The semicircle driven round `repeats` times (about 23 s a lap), as CSV bytes."""
    tr = semicircle(height=0.25)
    period = tr.t[-1] + 0.03
    rows = ["t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg"]
    for r in range(repeats):
        for t, p in zip(tr.t, tr.poses, strict=True):
            vals = (t + r * period, *(p[:3] * 1e3), *(p[3:] * 57.29577951308232))
            rows.append(",".join(f"{v:.9g}" for v in vals))
    return ("\n".join(rows) + "\n").encode()


def test_a_long_course_plans_in_the_background_and_reset_cancels_it(page: Any) -> None:
    """A 15-lap course shows 'planning' with its progress while a job plans it (the page stays
    live); Reset cancels it and keeps the old course."""
    upload_input(page, "Upload trajectory").set_input_files(
        {"name": "long.csv", "mimeType": "text/csv", "buffer": _long_csv(15)}
    )
    page.get_by_text("Trajectory loaded").wait_for(timeout=60_000)
    # Any stage of the planning with its progress. No wall-clock bound: with Chromium's software
    # WebGL on the same two cores, the status can reach the page seconds late (a 1 s bound failed
    # in half of the runs here, while the planning itself was well under way).
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    try:
        page.get_by_text(re.compile(r"^status: planning: [a-z ]+ \d+ %")).wait_for(timeout=30_000)
    except PlaywrightTimeout:
        raise AssertionError(f"no planning progress shown; {_status(page)!r}") from None
    page.wait_for_function(
        "() => /planning: (arm path [1-9]|feasibility)/.test(document.body.innerText)",
        timeout=60_000,
    )
    page.get_by_role("button", name="Reset", exact=True).click()
    page.get_by_text(re.compile(r"^status: " + READY)).wait_for(timeout=10_000)
    page.wait_for_timeout(1500)
    assert "long.csv" not in _status(page)
    assert page.get_by_text(re.compile(r"course: long\.csv")).count() == 0
