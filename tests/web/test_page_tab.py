"""Each served page carries the script that names its tab; the server reads the tab's token from
the websocket's address; a page of the same tab that comes back within the grace finds its
running twin, another tab or a program without a token gets a new one, and a twin whose tab does
not come back in time (or at once with no grace, or when a new visitor needs its place) ends."""

from __future__ import annotations

import base64
import gzip
import http.client
import os
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from typing import Any

import msgspec
import pytest
import viser
from viser._messages import ViewerCameraMessage
from websockets.sync.client import ClientConnection, connect

from twin.web.page_tab import TAB_SCRIPT, tab_of, with_tab_script
from twin.web.serve import build_site

TAB_A = "0123456789abcdef0123456789abcdef"
TAB_B = "fedcba9876543210fedcba9876543210"
CAMERA = ViewerCameraMessage(
    (1.0, 0.0, 0.0, 0.0), (3.0, 0.0, 1.0), 0.8, 0.01, 100.0, 360, 480, (0, 0, 0), (0, 0, 1.0)
)


@contextmanager
def site_at(**options: Any) -> Iterator[tuple[str, Any]]:
    """A visitors' site served in this process on a free port, stopped after."""
    server, site = build_site("127.0.0.1", 0, **options)
    try:
        yield f"127.0.0.1:{server.get_port()}", site
    finally:
        site.stop()
        server.stop()


@contextmanager
def visitor(address: str, query: str = "") -> Iterator[ClientConnection]:
    """A page's websocket at address (with query, e.g. ``?tab=...``) that sends the camera and
    reads everything the server sends until it is closed."""
    ws = connect(
        f"ws://{address}/{query}",
        origin=f"http://{address}",  # type: ignore[arg-type]
        subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
        max_size=None,
    )
    ws.send(msgspec.msgpack.encode(CAMERA.as_serializable_dict()))

    def drain() -> None:
        try:
            while True:
                ws.recv()
        except Exception:  # closed
            return

    threading.Thread(target=drain, daemon=True).start()
    try:
        yield ws
    finally:
        ws.close()


@contextmanager
def dead_visitor(address: str, query: str) -> Iterator[socket.socket]:
    """A page's websocket at address that sends the camera and then nothing, not even the
    answer to a ping (a page whose network dropped: the server still holds its connection)."""
    host, port = address.split(":")
    sock = socket.create_connection((host, int(port)), timeout=10)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            f"GET /{query} HTTP/1.1\r\nHost: {address}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Origin: http://{address}\r\nSec-WebSocket-Protocol: viser-v{viser.__version__}\r\n\r\n"
        ).encode()
    )
    answer = b""
    while b"\r\n\r\n" not in answer:
        answer += sock.recv(4096)
    assert answer.startswith(b"HTTP/1.1 101"), answer[:80]
    payload = msgspec.msgpack.encode(CAMERA.as_serializable_dict())
    mask = os.urandom(4)
    head = bytes([0x82]) + (
        bytes([0x80 | len(payload)])
        if len(payload) < 126
        else bytes([0x80 | 126]) + struct.pack("!H", len(payload))
    )
    sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))
    try:
        yield sock
    finally:
        sock.close()


def until(what: Callable[[], Any], timeout_s: float = 30.0) -> Any:
    """what() once it is truthy (AssertionError after timeout_s)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = what()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError("not within the time")


@pytest.fixture
def notes(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The notifications the server sends a page from now on, as 'title: body'."""
    titles: list[str] = []
    send = viser.ClientHandle.add_notification

    def recorded(self: Any, title: str, body: str, *args: Any, **kwargs: Any) -> Any:
        titles.append(f"{title}: {body}")
        return send(self, title, body, *args, **kwargs)

    monkeypatch.setattr(viser.ClientHandle, "add_notification", recorded)
    return titles


def the_twin(site: Any) -> Any:
    """The site's one twin once a page has it."""
    return until(lambda: len(site.twins) == 1 and next(iter(site.twins.values())))


def test_the_script_goes_first_in_the_head() -> None:
    """The tab script is the head's first element, before any script of viser's."""
    page = b"<!doctype html><html><head><script>viser()</script></head></html>"
    out = with_tab_script(page)
    assert out.index(TAB_SCRIPT.encode()) == page.index(b"<head>") + len(b"<head>")
    assert out.replace(TAB_SCRIPT.encode(), b"") == page
    assert with_tab_script(b"no head here") == b"no head here"


@pytest.mark.parametrize("encoding", ["identity", "gzip"])
def test_the_served_page_carries_the_tab_script(encoding: str) -> None:
    """The page, plain or gzipped, has the script in its head and a Content-Length that is its
    length; another path is answered as before."""
    with site_at() as (address, _):
        host, port = address.split(":")
        c = http.client.HTTPConnection(host, int(port), timeout=10)
        c.request("GET", "/", headers={"Accept-Encoding": encoding})
        r = c.getresponse()
        body = r.read()
        assert r.status == 200
        assert int(r.getheader("Content-Length", "-1")) == len(body)
        html = gzip.decompress(body) if encoding == "gzip" else body
        assert html.index(TAB_SCRIPT.encode()) == html.index(b"<head>") + len(b"<head>")
        c = http.client.HTTPConnection(host, int(port), timeout=10)  # one answer a connection
        c.request("GET", "/no-such-file.js")
        r = c.getresponse()
        r.read()
        assert r.status == 404


def test_the_server_reads_a_tab_token_and_refuses_anything_else() -> None:
    """A handshake with ?tab= and 32 hex digits names its tab; a malformed or doubled token, or
    none, names no tab."""
    with site_at() as (address, site):
        for query, want in (
            (f"?tab={TAB_A}", TAB_A),
            ("?tab=XYZ", None),
            (f"?tab={TAB_A}&tab={TAB_B}", None),
            (f"?tab={TAB_A}0", None),
            ("", None),
        ):
            with visitor(address, query):
                twin = the_twin(site)
                assert tab_of(site.server, twin.client_id) == want, query
            until(lambda: not site.twins)


def test_a_page_of_the_same_tab_finds_its_running_twin(notes: list[str]) -> None:
    """Within the grace the same tab gets the same session back (still running its thread, its
    settings as they were) and is told so; another tab, and a program without a token, get new
    ones."""
    with site_at(rejoin_s=30.0) as (address, site):
        with visitor(address, f"?tab={TAB_A}"):
            first = the_twin(site)
            until(lambda: first.session.status.startswith("ready"))
            first.session.settings.speed = "10x"
        until(lambda: TAB_A in site.waiting)
        assert first.session.thread.is_alive()
        with visitor(address, f"?tab={TAB_A}"):
            back = the_twin(site)
            assert back.session is first.session
            assert back.panel is not first.panel and back.client_id != first.client_id
            assert back.panel.run.speed.value == "10x"
            assert site.rejoined == 1 and not site.waiting
            until(lambda: any(n.startswith("Your twin is back: ") for n in notes))
        until(lambda: TAB_A in site.waiting)
        with visitor(address, f"?tab={TAB_B}"):
            other = the_twin(site)
            assert other.session is not first.session
        with visitor(address):
            assert the_twin(site).session is not first.session
        until(lambda: not site.twins)
        assert first.session.thread.is_alive()  # still waiting for its tab


def test_a_twin_whose_tab_does_not_come_back_in_time_ends(notes: list[str]) -> None:
    """With a 1 s grace the waiting twin's thread ends a moment after; the tab then gets a new
    twin and is told that its earlier one ended."""
    with site_at(rejoin_s=1.0) as (address, site):
        with visitor(address, f"?tab={TAB_A}"):
            first = the_twin(site)
        until(lambda: not first.session.thread.is_alive(), 15.0)
        assert not site.waiting
        with visitor(address, f"?tab={TAB_A}"):
            assert the_twin(site).session is not first.session
            until(lambda: any("away for more than 1 s, so this is a new twin" in n for n in notes))
        assert not any(n.startswith("Your twin is back") for n in notes)


def test_with_no_grace_a_left_twin_ends_at_once() -> None:
    """rejoin_s 0: a page that leaves ends its twin, as before there was a grace."""
    with site_at(rejoin_s=0.0) as (address, site):
        with visitor(address, f"?tab={TAB_A}"):
            first = the_twin(site)
        until(lambda: not first.session.thread.is_alive(), 15.0)
        assert not site.waiting


def test_a_waiting_twin_gives_its_place_to_a_new_visitor(notes: list[str]) -> None:
    """With room for one twin, a new visitor while another's twin waits for its tab gets a twin,
    and the waiting one ends (instead of the new visitor being told the twin is full); its tab,
    back later, is told that its twin gave its place."""
    with site_at(rejoin_s=60.0, max_visitors=1) as (address, site):
        with visitor(address, f"?tab={TAB_A}"):
            first = the_twin(site)
        until(lambda: TAB_A in site.waiting)
        with visitor(address, f"?tab={TAB_B}"):
            assert the_twin(site).session is not first.session
            assert site.turned_away == 0
            until(lambda: not first.session.thread.is_alive(), 15.0)
        until(lambda: TAB_B in site.waiting)
        with visitor(address, f"?tab={TAB_A}"):
            the_twin(site)
            until(lambda: any("place went to a new visitor" in n for n in notes))


def test_a_page_whose_old_connection_is_dead_takes_its_twin_back() -> None:
    """The tab's old connection still open on the server but silent (no answer to a ping): the
    tab's new page closes it and gets its twin, the same session."""
    with site_at(rejoin_s=30.0) as (address, site), dead_visitor(address, f"?tab={TAB_A}"):
        first = the_twin(site)
        with visitor(address, f"?tab={TAB_A}"):
            until(lambda: site.rejoined == 1, 20.0)
            (back,) = site.twins.values()
            assert back.session is first.session and back.client_id != first.client_id


def test_a_duplicated_tab_keeps_two_twins_and_each_comes_back_to_its_own() -> None:
    """Two live pages with one token (a duplicated tab) each have a twin; the one that reloads
    gets its own back, not the other's."""
    with site_at(rejoin_s=30.0) as (address, site), visitor(address, f"?tab={TAB_A}"):
        first = the_twin(site)
        with visitor(address, f"?tab={TAB_A}"):
            second = until(
                lambda: (
                    len(site.twins) == 2 and next(t for t in site.twins.values() if t is not first)
                )
            )
            assert second.session is not first.session
        until(lambda: TAB_A in site.waiting)
        with visitor(address, f"?tab={TAB_A}"):
            until(lambda: site.rejoined == 1)
            sessions = {t.session for t in site.twins.values()}
            assert sessions == {first.session, second.session}


def _pages(site: Any, n: int) -> list[int]:
    """The presented twin's page ids once it has n pages with their panels."""
    return until(lambda: len(site.panels) == n and sorted(site.panels))


@pytest.mark.parametrize("grace", [30.0, 0.0])
def test_a_reloaded_presenters_page_presents_again(grace: float, notes: list[str]) -> None:
    """With --shared, the presenter's page leaves and the watcher presents; the presenter's tab
    back within the grace presents again and every page is told; with no grace it watches."""
    with site_at(shared=True, rejoin_s=grace) as (address, site), ExitStack() as pages:
        a = pages.enter_context(visitor(address, f"?tab={TAB_A}"))
        (a_id,) = _pages(site, 1)
        assert site.presenter_id == a_id
        pages.enter_context(visitor(address, f"?tab={TAB_B}"))
        b_id = _pages(site, 2)[1]
        assert site.presenter_id == a_id
        a.close()
        until(lambda: sorted(site.panels) == [b_id])
        assert site.presenter_id == b_id  # the watcher took the seat
        pages.enter_context(visitor(address, f"?tab={TAB_A}"))
        a2_id = _pages(site, 2)[1]
        if grace:
            until(lambda: site.presenter_id == a2_id)
            until(lambda: any(n.startswith("The presenter is back") for n in notes))
        else:
            time.sleep(1.0)
            assert site.presenter_id == b_id


def test_a_presenter_whose_old_connection_is_dead_keeps_its_seat_on_reload() -> None:
    """The presenter's old connection silent (a reload before its close arrived): its tab's new
    page presents at once, and the dead page is dropped."""
    with (
        site_at(shared=True, rejoin_s=30.0) as (address, site),
        dead_visitor(address, f"?tab={TAB_A}"),
    ):
        (old,) = _pages(site, 1)
        assert site.presenter_id == old
        with visitor(address, f"?tab={TAB_A}"):
            until(lambda: site.presenter_id not in (None, old), 20.0)
            until(lambda: old not in site.panels, 10.0)  # the dead page dropped at once
