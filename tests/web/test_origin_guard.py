"""The origin guard: the pure Host/Origin decision, and a real viser server behind the guard."""

from __future__ import annotations

import http.client
import http.server
import logging
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
import viser
import websockets.asyncio.server
import websockets.exceptions
import websockets.sync.client
import websockets.typing
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.web import origin_guard
from twin.web.origin_guard import (
    LOGGER_NAME,
    OriginGuard,
    OriginGuardError,
    check_request,
    install_origin_guard,
    parse_allowed,
)

PORT = 8080
SUBPROTOCOL = f"viser-v{viser.__version__}"
TIMEOUT_S = 10.0


def ok(host: str | None, origin: str | None = None, bound: str = "127.0.0.1", **kw: Any) -> bool:
    return check_request(host, origin, bound, kw.pop("port", PORT), **kw)[0]


# ---------------------------------------------------------------- the pure decision


def test_the_bound_loopback_address_and_localhost_are_accepted() -> None:
    """Host 127.0.0.1:PORT and localhost:PORT pass when bound to 127.0.0.1, in any letter case."""
    assert ok("127.0.0.1:8080")
    assert ok("localhost:8080")
    assert ok("LocalHost:8080")


def test_foreign_and_rebound_host_names_are_refused() -> None:
    """A Host naming anything else (a rebound name, another port, another loopback) is refused."""
    for host in (
        "evil.example",
        "evil.example:8080",
        "127.0.0.1:8081",
        "127.0.0.1",  # port 80, not 8080
        "[::1]:8080",  # not bound there
        "127.0.0.2:8080",
        "localhost.:8080",
        "localhost.evil.example:8080",
    ):
        assert not ok(host), host


def test_malformed_or_missing_host_headers_are_refused() -> None:
    """No Host, an empty one, or one that is not HOST[:PORT] is refused, with a reason."""
    for host in (
        None,
        "",
        "127.0.0.1:8080:1",
        "user@127.0.0.1:8080",
        "127.0.0.1:8080/x",
        "[::1",
        "::1:8080",
        "127.0.0.1:99999",
        "127.0.0.1:0",
        "127.0.0.1:+80",
        "local host:8080",
    ):
        accepted, reason = check_request(host, None, "127.0.0.1", PORT)
        assert not accepted and reason, host


def test_ipv6_loopback_is_accepted_when_bound_there() -> None:
    """Bound to ::1, Host [::1]:PORT (any spelling) and localhost pass, 127.0.0.1 does not."""
    assert ok("[::1]:8080", bound="::1")
    assert ok("[0:0:0:0:0:0:0:1]:8080", bound="::1")
    assert ok("localhost:8080", bound="::1")
    assert not ok("127.0.0.1:8080", bound="::1")


def test_wildcard_binds_accept_ip_literals_but_not_names() -> None:
    """Bound to 0.0.0.0, any IPv4 literal passes (cannot be rebound), an unlisted name fails."""
    assert ok("192.168.1.5:8080", bound="0.0.0.0")
    assert ok("localhost:8080", bound="0.0.0.0")
    assert not ok("[::1]:8080", bound="0.0.0.0")
    assert ok("[::1]:8080", bound="::")
    assert not ok("twin.lab:8080", bound="0.0.0.0")
    assert not ok("192.168.1.5:9999", bound="0.0.0.0")


def test_a_host_without_port_means_port_80() -> None:
    """Host 127.0.0.1 (no port) passes only when the server is bound to port 80."""
    assert ok("127.0.0.1", port=80)
    assert not ok("127.0.0.1", port=8080)


def test_allowed_entries_add_hosts_with_or_without_a_port() -> None:
    """An allowed HOST matches on any port, HOST:PORT on that port only, an origin on its host."""
    assert ok("twin.lab:9000", allowed=["twin.lab"])
    assert ok("twin.lab", allowed=["twin.lab"])
    assert ok("twin.lab:9000", allowed=["twin.lab:9000"])
    assert not ok("twin.lab:9001", allowed=["twin.lab:9000"])
    assert ok("twin.example.org", allowed=["https://twin.example.org/"])
    assert ok("[fe80::1]:8080", allowed=["[fe80::1]:8080"])
    assert not ok("evil.example:8080", allowed=["twin.lab"])


def test_the_pages_own_origin_is_accepted_and_others_refused() -> None:
    """A present Origin must be the page's own (scheme://Host) or allowed; others are refused."""
    assert ok("127.0.0.1:8080", "http://127.0.0.1:8080")
    assert ok("127.0.0.1:8080", "HTTP://127.0.0.1:8080")
    assert ok("localhost:8080", "http://localhost:8080")
    for origin in (
        "http://evil.example",
        "http://evil.example:8080",
        "http://127.0.0.1:3000",  # another local site is another origin
        "http://localhost:8080",  # Host is 127.0.0.1:8080: not the page's own origin
        "null",
        "file://",
        "chrome-extension://abcdef",
        "http://127.0.0.1:8080/path",
        "",
    ):
        assert not ok("127.0.0.1:8080", origin), origin


def test_default_ports_are_equal_to_absent_ports_in_origins() -> None:
    """Origin http://h equals Host h:80, and https://h equals a port-less Host h behind a proxy."""
    assert ok("127.0.0.1", "http://127.0.0.1:80", port=80)
    assert ok("twin.example.org", "https://twin.example.org", allowed=["twin.example.org"])


def test_allowed_origins_are_accepted_from_another_page() -> None:
    """An allowed origin may open the websocket from its own page; scheme and port must match."""
    allowed = ["https://dash.example.org", "twin.lab:9000"]
    assert ok("127.0.0.1:8080", "https://dash.example.org", allowed=allowed)
    assert not ok("127.0.0.1:8080", "http://dash.example.org", allowed=allowed)
    assert not ok("127.0.0.1:8080", "https://dash.example.org:444", allowed=allowed)
    assert ok("127.0.0.1:8080", "http://twin.lab:9000", allowed=allowed)
    assert not ok("127.0.0.1:8080", "http://twin.lab:9001", allowed=allowed)


def test_a_request_without_origin_is_accepted_when_its_host_is() -> None:
    """No Origin (not a browser page) is accepted if and only if the Host is."""
    assert ok("127.0.0.1:8080", None)
    assert not ok("evil.example", None)


def test_malformed_allowed_entries_are_rejected_at_start_up() -> None:
    """A malformed --allow-origin entry raises ValueError instead of being silently ignored."""
    for entry in ("http://x/path", "ftp://x", "a b", "x:port", "", "[::1"):
        with pytest.raises(ValueError):
            parse_allowed([entry])


def test_reasons_quote_header_values_cut_to_80_characters() -> None:
    """A refusal reason quotes a long header cut to 80 characters, on one line."""
    host = "x" * 200 + "\n"
    accepted, reason = check_request(host, None, "127.0.0.1", PORT)
    assert not accepted
    assert "x" * 80 in reason and "x" * 81 not in reason
    assert "\n" not in reason


@settings(max_examples=300, deadline=None)
@given(st.from_regex(r"[a-z0-9][a-z0-9.-]{0,30}", fullmatch=True))
def test_no_other_host_name_passes(name: str) -> None:
    """Any host name but the bound address and localhost is refused, with or without Origin."""
    if name in ("127.0.0.1", "localhost"):
        return
    assert not ok(f"{name}:{PORT}")
    assert not ok(f"{name}:{PORT}", f"http://{name}:{PORT}")


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.none(), st.text(max_size=200)), st.one_of(st.none(), st.text(max_size=200)))
def test_the_decision_never_raises_and_reasons_are_one_line(
    host: str | None, origin: str | None
) -> None:
    """Arbitrary header text gives a decision and a one-line reason, never an exception."""
    accepted, reason = check_request(host, origin, "127.0.0.1", PORT)
    assert isinstance(accepted, bool)
    assert reason and "\n" not in reason and "\r" not in reason


# ---------------------------------------------------------------- a real server


def _server(markdown: str = "guard test page") -> viser.ViserServer:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    server.gui.add_markdown(markdown)
    return server


@pytest.fixture(scope="module")
def guarded() -> Iterator[tuple[viser.ViserServer, OriginGuard]]:
    """A viser server on 127.0.0.1, an ephemeral port, behind the guard; stopped afterwards."""
    server = _server()
    try:
        yield server, install_origin_guard(server)
    finally:
        server.stop()


def _get(port: int, host: str, path: str = "/") -> tuple[int, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=TIMEOUT_S)
    try:
        conn.putrequest("GET", path, skip_host=True)
        conn.putheader("Host", host)
        conn.endheaders()
        response = conn.getresponse()
        return response.status, response.read()
    finally:
        conn.close()


def _ws_first_message(port: int, origin: str | None, host: str = "127.0.0.1") -> bytes | str:
    """Open a websocket to 127.0.0.1:port (Host ``host``), return the first message received."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT_S)
    with websockets.sync.client.connect(
        f"ws://{host}:{port}/",
        sock=sock,
        origin=None if origin is None else websockets.typing.Origin(origin),
        subprotocols=[websockets.typing.Subprotocol(SUBPROTOCOL)],
        open_timeout=TIMEOUT_S,
        close_timeout=2,
    ) as ws:
        return ws.recv(timeout=TIMEOUT_S)


def _guard_records(caplog: pytest.LogCaptureFixture) -> list[logging.LogRecord]:
    return [r for r in caplog.records if r.name == LOGGER_NAME and r.levelno >= logging.INFO]


def test_page_is_served_for_the_bound_host(guarded: tuple[viser.ViserServer, OriginGuard]) -> None:
    """GET / with Host 127.0.0.1:PORT (or localhost:PORT) answers 200 with viser's page."""
    server, _ = guarded
    port = server.get_port()
    for host in (f"127.0.0.1:{port}", f"localhost:{port}"):
        status, body = _get(port, host)
        assert status == 200
        assert body.lstrip().lower().startswith(b"<!doctype html")


def test_rebound_host_gets_403_and_one_log_line(
    guarded: tuple[viser.ViserServer, OriginGuard], caplog: pytest.LogCaptureFixture
) -> None:
    """GET / or an asset with Host evil.example answers a plain 403 and logs one line each."""
    caplog.set_level(logging.INFO, logger=LOGGER_NAME)
    server, guard = guarded
    port = server.get_port()
    before = guard.refusals
    status, body = _get(port, "evil.example")
    assert (status, body) == (403, b"Forbidden\n")
    status, _ = _get(port, f"evil.example:{port}", "/index.html")
    assert status == 403
    records = _guard_records(caplog)
    assert len(records) == 2 and guard.refusals == before + 2
    message = records[0].getMessage()
    assert "refused HTTP request" in message and "'evil.example'" in message
    assert "\n" not in message


def test_websocket_from_the_pages_own_origin_streams(
    guarded: tuple[viser.ViserServer, OriginGuard],
) -> None:
    """A websocket handshake with Origin http://127.0.0.1:PORT is accepted and receives state."""
    server, _ = guarded
    port = server.get_port()
    assert _ws_first_message(port, f"http://127.0.0.1:{port}")


def test_websocket_without_origin_is_refused_unless_allowed(
    guarded: tuple[viser.ViserServer, OriginGuard], caplog: pytest.LogCaptureFixture
) -> None:
    """A handshake without Origin (a program, not a page: it streamed the whole state) gets
    403 and one log line saying how to let local tools in; a guard installed with
    allow_no_origin accepts it, and a page GET without Origin is served either way."""
    caplog.set_level(logging.INFO, logger=LOGGER_NAME)
    server, _ = guarded
    port = server.get_port()
    with pytest.raises(websockets.exceptions.InvalidStatus) as info:
        _ws_first_message(port, None)
    assert info.value.response.status_code == 403
    (record,) = _guard_records(caplog)
    assert record.getMessage().endswith(
        "a websocket without Origin (a program, not a browser page); start the twin with "
        "--allow-no-origin to let local tools connect"
    )
    assert _get(port, f"127.0.0.1:{port}")[0] == 200
    other = _server()
    try:
        install_origin_guard(other, allow_no_origin=True)
        assert _ws_first_message(other.get_port(), None)
    finally:
        other.stop()


def test_the_pure_decision_refuses_only_websockets_without_origin() -> None:
    """Without Origin a plain request is decided by its Host alone; a websocket handshake is
    refused unless allow_no_origin, and never with a foreign Host."""
    assert ok("127.0.0.1:8080", None)
    assert not ok("127.0.0.1:8080", None, websocket=True)
    assert ok("127.0.0.1:8080", None, websocket=True, allow_no_origin=True)
    assert not ok("evil.example", None, websocket=True, allow_no_origin=True)
    assert ok("127.0.0.1:8080", "http://127.0.0.1:8080", websocket=True)


@pytest.mark.parametrize(
    ("path", "status"),
    [
        ("/" + "a" * 300, 404),
        ("/%61" * 300, 404),
        ("/assets/" + "b" * 256 + ".js", 404),
        ("/" + "c/" * 1100, 414),
        ("/?" + "q" * 300, 200),
    ],
)
def test_a_path_longer_than_a_file_name_is_404_and_an_overlong_one_414(
    guarded: tuple[viser.ViserServer, OriginGuard], path: str, status: int
) -> None:
    """A path segment over 255 characters (viser's handler raised and the answer was 500) is a
    plain 404; a path of more than 2,048 characters is 414; a long query string is served."""
    server, _ = guarded
    port = server.get_port()
    assert _get(port, f"127.0.0.1:{port}", path)[0] == status


def test_the_serve_command_takes_allow_no_origin_to_the_guard(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``app.py serve --allow-no-origin`` hands allow_no_origin=True to the twin it serves; by
    default it hands False."""
    import twin.commands
    import twin.web.serve

    seen: list[bool] = []
    monkeypatch.setattr(
        twin.web.serve, "serve", lambda *a, allow_no_origin=None, **k: seen.append(allow_no_origin)
    )
    monkeypatch.setattr(twin.web.serve, "serving_address_problem", lambda host, port: "")
    assert twin.commands.main(["serve", "--port", "0", "--allow-no-origin"]) == 0
    assert twin.commands.main(["serve", "--port", "0"]) == 0
    assert seen == [True, False]


def test_websocket_from_a_foreign_origin_is_refused(
    guarded: tuple[viser.ViserServer, OriginGuard], caplog: pytest.LogCaptureFixture
) -> None:
    """A handshake with Origin http://evil.example fails with InvalidStatus 403, one log line."""
    caplog.set_level(logging.INFO, logger=LOGGER_NAME)
    server, _ = guarded
    with pytest.raises(websockets.exceptions.InvalidStatus) as info:
        _ws_first_message(server.get_port(), "http://evil.example")
    assert info.value.response.status_code == 403
    records = _guard_records(caplog)
    assert len(records) == 1
    assert "refused websocket handshake" in records[0].getMessage()
    assert "'http://evil.example'" in records[0].getMessage()


def test_websocket_through_a_rebound_name_is_refused(
    guarded: tuple[viser.ViserServer, OriginGuard],
) -> None:
    """A handshake to 127.0.0.1 with Host and Origin evil.example:PORT (DNS rebinding) gets 403."""
    server, _ = guarded
    port = server.get_port()
    with pytest.raises(websockets.exceptions.InvalidStatus) as info:
        _ws_first_message(port, f"http://evil.example:{port}", host="evil.example")
    assert info.value.response.status_code == 403


def test_without_the_guard_a_foreign_origin_streams_the_state() -> None:
    """Control: on an unguarded viser server the evil origin and the evil Host are served."""
    server = _server()
    try:
        port = server.get_port()
        assert _ws_first_message(port, "http://evil.example")
        assert _get(port, "evil.example")[0] == 200
        guard = install_origin_guard(server)
        assert _get(port, "evil.example")[0] == 403
        guard.uninstall()
        assert _get(port, "evil.example")[0] == 200
    finally:
        server.stop()


def test_connections_opened_before_installation_are_rechecked() -> None:
    """A foreign-origin websocket opened before the guard is installed is closed with code 1008."""
    server = _server()
    try:
        port = server.get_port()
        with websockets.sync.client.connect(
            f"ws://127.0.0.1:{port}/",
            origin=websockets.typing.Origin("http://evil.example"),
            subprotocols=[websockets.typing.Subprotocol(SUBPROTOCOL)],
            open_timeout=TIMEOUT_S,
            close_timeout=2,
        ) as ws:
            ws.recv(timeout=TIMEOUT_S)
            install_origin_guard(server)
            deadline = time.monotonic() + TIMEOUT_S
            with pytest.raises(websockets.exceptions.ConnectionClosed) as info:
                while time.monotonic() < deadline:
                    ws.recv(timeout=max(0.01, deadline - time.monotonic()))
            assert info.value.rcvd is not None and info.value.rcvd.code == 1008
    finally:
        server.stop()


def test_installing_twice_fails_loudly(guarded: tuple[viser.ViserServer, OriginGuard]) -> None:
    """A second install on the same server raises OriginGuardError instead of stacking guards."""
    server, _ = guarded
    with pytest.raises(OriginGuardError, match="already installed"):
        install_origin_guard(server)


def test_an_unrecognised_viser_fails_loudly(monkeypatch: pytest.MonkeyPatch) -> None:
    """If viser's internals moved (no event loop, foreign process_request), install raises."""
    server = _server()
    try:
        infra = server._websock_server
        with monkeypatch.context() as m:
            m.setattr(infra, "_background_event_loop", None)
            with pytest.raises(OriginGuardError, match="event loop"):
                install_origin_guard(server)
        ws_server = origin_guard._find_websockets_server(server)
        with monkeypatch.context() as m:
            m.setattr(ws_server, "process_request", lambda connection, request: None)
            with pytest.raises(OriginGuardError, match="not viser's HTTP handler"):
                install_origin_guard(server)
        with monkeypatch.context() as m:
            m.setattr(ws_server, "process_request", None)
            with pytest.raises(OriginGuardError, match="not viser's HTTP handler"):
                install_origin_guard(server)
    finally:
        server.stop()


def test_a_guard_that_is_not_effective_fails_the_self_test(monkeypatch: pytest.MonkeyPatch) -> None:
    """If websockets stopped reading process_request per connection, the self-test raises."""
    server = _server()
    try:
        monkeypatch.setattr(OriginGuard, "_attach", lambda self, ws_server: None)
        with pytest.raises(OriginGuardError, match="self-test"):
            install_origin_guard(server)
    finally:
        server.stop()


def test_the_hook_is_the_websockets_server_of_this_viser_server(
    guarded: tuple[viser.ViserServer, OriginGuard],
) -> None:
    """The guard replaced process_request on exactly the websockets Server of this viser server."""
    server, guard = guarded
    ws_server = guard._server
    assert isinstance(ws_server, websockets.asyncio.server.Server)
    assert ws_server.process_request == guard._process_request
    assert guard._original is not None
    assert guard._original.__qualname__.endswith("viser_http_server")


# ---------------------------------------------------------------- a real browser


@pytest.mark.browser
def test_a_real_page_still_connects_and_renders(
    guarded: tuple[viser.ViserServer, OriginGuard],
    chromium: Any,
    caplog: pytest.LogCaptureFixture,
) -> None:
    """Chromium loading the guarded server connects and renders the GUI, with no refusal."""
    caplog.set_level(logging.INFO, logger=LOGGER_NAME)
    server, _ = guarded
    page = chromium.new_page(viewport={"width": 1100, "height": 760})
    try:
        page.goto(f"http://127.0.0.1:{server.get_port()}/", timeout=30_000)
        page.get_by_text("guard test page").wait_for(timeout=30_000)
    finally:
        page.close()
    assert _guard_records(caplog) == []


@contextmanager
def _foreign_site(body: str) -> Iterator[str]:
    """Another site on 127.0.0.1 (own port: another origin) serving ``body``; stopped after."""

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            payload = body.encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(payload)))
            self.end_headers()
            self.wfile.write(payload)

        def log_message(self, format: str, *args: Any) -> None:
            pass

    site = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=site.serve_forever, kwargs={"poll_interval": 0.1})
    thread.start()
    try:
        yield f"http://127.0.0.1:{site.server_address[1]}"
    finally:
        site.shutdown()
        site.server_close()
        thread.join(timeout=5)


@pytest.mark.browser
def test_a_foreign_page_in_a_real_browser_cannot_open_the_websocket(
    guarded: tuple[viser.ViserServer, OriginGuard],
    chromium: Any,
    caplog: pytest.LogCaptureFixture,
) -> None:
    """A page of another origin (another local site) opening ws://127.0.0.1:PORT is refused."""
    caplog.set_level(logging.INFO, logger=LOGGER_NAME)
    server, _ = guarded
    port = server.get_port()
    script = (
        "<!doctype html><script>window.__ws = 'pending';"
        f"const ws = new WebSocket('ws://127.0.0.1:{port}/', '{SUBPROTOCOL}');"
        "ws.onopen = () => { window.__ws = 'open'; };"
        "ws.onerror = () => { if (window.__ws === 'pending') window.__ws = 'error'; };"
        "</script>"
    )
    with _foreign_site(script) as foreign:
        page = chromium.new_page()
        try:
            page.goto(foreign + "/", timeout=30_000)
            page.wait_for_function("() => window.__ws !== 'pending'", timeout=20_000)
            assert page.evaluate("() => window.__ws") == "error"
        finally:
            page.close()
    records = _guard_records(caplog)
    assert len(records) == 1
    assert f"Origin '{foreign}'" in records[0].getMessage()
