"""Refuse foreign origins and DNS-rebound host names on the viser server.

Why this exists
---------------
viser serves its page, its assets and its websocket on one port and checks neither the
``Host`` nor the ``Origin`` header. Two attacks follow for a twin bound to 127.0.0.1:

* **Cross-site websocket hijacking.** Any web page the user has open (``http://evil.example``)
  can run ``new WebSocket("ws://127.0.0.1:8080")``: the browser connects, the server accepts and
  streams the live state, and the page can send GUI events. Browsers do not apply the
  same-origin policy to websockets; they only tell the server who is asking, in ``Origin``.
* **DNS rebinding.** ``evil.example`` first resolves to the attacker and then to 127.0.0.1, so
  the attacker's page becomes same-origin with the twin (``http://evil.example:8080``) and can
  read the page and open the websocket with a matching ``Origin``. The one header the attacker
  cannot forge from a browser is ``Host``: it stays ``evil.example:8080``.

So every request (page, assets, websocket handshake) must carry a ``Host`` that names the bound
address (or a name the user allowed), and a request that carries ``Origin`` must come from the
page's own origin (or an allowed one). Anything else gets a plain ``403`` and exactly one
warning line on the logger ``twin.web.origin_guard``.

Requests without ``Origin``
---------------------------
Plain page and asset GETs without ``Origin`` are **accepted** (the ``Host`` check still
applies): browsers send no ``Origin`` on same-origin navigations and subresources. A
**websocket handshake** without ``Origin`` is **refused** by default. Browsers always send one
(RFC 6455 section 4.1; the Fetch standard sets it for every request in websocket mode), so a
handshake without it is a program, not a page: a script on this machine or, with ``--host``
serving the network, on any machine that reaches the port. Such a program would read the whole
state (278 KB in 2 s) and could send commands; the page has no token to tell a trusted tool from
another, so the twin refuses them all unless it is started with ``allow_no_origin`` (the
command's ``--allow-no-origin``), for local tools the user runs on purpose. A program that
sends the page's own ``Origin`` is not stopped by this, which is why it is a default and not a
wall: the wall for programs is the bound address (127.0.0.1 unless ``--host`` says otherwise).
When an ``Origin`` is present on any request, it is checked.

Paths
-----
viser's HTTP handler raised on a path segment longer than a file name may be (255 bytes:
``OSError`` from ``Path.is_file``), and websockets answered 500. The guard answers a path of
more than 2,048 characters ``414`` and one with a segment over 255 bytes ``404``, and turns any
``OSError`` or ``ValueError`` of viser's handler into ``404``.

What counts as the bound address
--------------------------------
``Host`` must name the bound port (a ``Host`` without a port means 80) and one of:

* bound to a loopback address (127.0.0.1 or ::1): that address, or ``localhost``;
* bound to ``localhost``: ``localhost``, ``127.0.0.1`` or ``[::1]``;
* bound to a wildcard: the loopback names or any IP literal of the bound family (``0.0.0.0``:
  IPv4; ``::`` or empty: IPv4 and IPv6) -- an IP literal cannot be rebound: the page at
  ``http://192.168.1.5:8080`` really is that host;
* bound to anything else (a specific IP or host name): exactly that.

``allowed`` entries (the app's ``--allow-origin HOST[:PORT]``) add host names, as ``HOST``
(any port), ``HOST:PORT``, ``[IPv6]:PORT`` or a full origin ``http(s)://HOST[:PORT]``. An entry
is trusted both as a ``Host`` (e.g. behind a reverse proxy) and as an ``Origin``; an entry with
a scheme only matches an ``Origin`` with that scheme and port.

The hook in viser 1.1.1, and why it is the least invasive one
-------------------------------------------------------------
``viser.infra._infra.WebsockServer._background_worker`` calls
``websockets.asyncio.server.serve(ws_handler, host, port, process_request=viser_http_server,
...)``; ``viser_http_server`` answers every non-upgrade GET (the page and assets) and returns
``None`` for websocket upgrades. websockets keeps that callable as the attribute
``process_request`` of its ``websockets.asyncio.server.Server`` object and reads the attribute
afresh for every new connection (``Server.conn_handler`` passes ``self.process_request`` to
``ServerConnection.handshake``). ``ViserServer.__init__`` already starts listening, so the
guard cannot be passed to ``serve``; instead :func:`install_origin_guard` finds that one
``Server`` object and replaces its ``process_request`` with a wrapper that decides first and
then delegates to viser's handler. viser keeps no reference to the ``Server`` (it is a local of
``start_server``), so it is found once, at start-up, among ``gc.get_objects()`` by its event
loop (``ViserServer._websock_server._background_event_loop``) and its bound port. Nothing global is patched
(no class, no module attribute), only this server's instance attribute, and viser's own
handler still serves every allowed request.

Start-up checks make a changed viser or websockets fail loudly instead of silently leaving
the guard off: :class:`OriginGuardError` is raised if the ``Server`` object cannot be found
exactly once, if it has no ``process_request`` or it is not viser's handler, and, after
installing, if a self-test request with a foreign ``Host`` is not answered ``403``. Websocket
connections that were opened before the guard was installed are checked once and closed
(code 1008) if they would have been refused.

Remaining window: between ``ViserServer(...)`` returning and ``install_origin_guard`` a
connection could be served unguarded; install the guard on the next line, before announcing
the URL. A connection whose TCP accept happened before installation but whose handshake has
not finished yet keeps the old handler (websockets binds it at accept time).

Not covered: viser's share tunnel (``request_share_url``) forwards requests for a
``*.share.viser.studio`` host, which is refused unless allowed. Recent Chromium also blocks a
public page's websocket to 127.0.0.1 by itself (Local Network Access,
``ERR_BLOCKED_BY_LOCAL_NETWORK_ACCESS_CHECKS``), but other browsers, pages on the LAN or on
another local port, and DNS rebinding (where the page *is* "local") are not stopped by that.
"""

from __future__ import annotations

import asyncio
import gc
import hmac
import http
import ipaddress
import logging
import re
import secrets
import socket
import threading
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import Any

import viser
import websockets.asyncio.server
from websockets.asyncio.server import ServerConnection
from websockets.http11 import Request, Response

__all__ = [
    "LOGGER_NAME",
    "MAX_PATH_CHARS",
    "MAX_NAME_BYTES",
    "AllowedEntry",
    "OriginGuard",
    "OriginGuardError",
    "check_request",
    "install_origin_guard",
    "parse_allowed",
]

LOGGER_NAME = "twin.web.origin_guard"
_log = logging.getLogger(LOGGER_NAME)

#: Header values quoted in log lines and reasons are cut to this many characters.
MAX_QUOTED = 80

#: Longest request target served [characters] (longer: 414).
MAX_PATH_CHARS = 2048
#: Longest path segment [bytes]: a file name cannot be longer (longer: 404).
MAX_NAME_BYTES = 255

_PROBE_HEADER = "X-Origin-Guard-Probe"
_PROBE_HOST = "origin-guard-self-test.invalid"
_HOSTNAME_RE = re.compile(r"[a-z0-9_](?:[a-z0-9_.-]*[a-z0-9_.])?")
_DEFAULT_PORTS = {"http": 80, "https": 443}
_WILDCARDS = {"", "0.0.0.0", "::"}

_ProcessRequest = Callable[
    [ServerConnection, Request], Awaitable[Response | None] | Response | None
]


class OriginGuardError(RuntimeError):
    """The guard could not be installed; the server must not be used unguarded."""


@dataclass(frozen=True)
class AllowedEntry:
    """One ``--allow-origin`` entry: a host name, an optional port, an optional scheme."""

    host: str
    port: int | None = None
    scheme: str | None = None


def _quote(value: str) -> str:
    """``value`` cut to :data:`MAX_QUOTED` characters and repr-quoted (one line, no controls)."""
    cut = value if len(value) <= MAX_QUOTED else value[:MAX_QUOTED] + "..."
    return repr(cut)


def _normalise_host(host: str) -> str | None:
    """Lower-cased host name or canonical IP literal (IPv6 without brackets); None if invalid."""
    host = host.lower()
    try:
        return str(ipaddress.ip_address(host))
    except ValueError:
        pass
    return host if _HOSTNAME_RE.fullmatch(host) else None


def _parse_authority(text: str) -> tuple[str, int | None] | None:
    """``HOST[:PORT]`` / ``[IPv6][:PORT]`` -> (normalised host, port or None); None if invalid."""
    if not text or any(c in text for c in " \t\r\n@/?#\\%"):
        return None
    port_text: str | None = None
    if text.startswith("["):
        end = text.find("]")
        if end < 0:
            return None
        inner, rest = text[1:end], text[end + 1 :]
        try:
            host = str(ipaddress.IPv6Address(inner))
        except ValueError:
            return None
        if rest:
            if not rest.startswith(":"):
                return None
            port_text = rest[1:]
    else:
        name, sep, port_part = text.rpartition(":")
        if sep:
            if ":" in name:  # an unbracketed IPv6 literal is not a valid authority
                return None
            text, port_text = name, port_part
        normalised = _normalise_host(text)
        if normalised is None or ":" in normalised:
            return None
        host = normalised
    if port_text is None:
        return host, None
    if not port_text.isascii() or not port_text.isdigit() or len(port_text) > 5:
        return None
    port = int(port_text)
    if not 0 < port < 65536:
        return None
    return host, port


def _parse_origin(text: str) -> tuple[str, str, int] | None:
    """``scheme://HOST[:PORT]`` -> (scheme, host, effective port); None if not an http(s) origin."""
    scheme, sep, authority = text.partition("://")
    scheme = scheme.lower()
    if not sep or scheme not in _DEFAULT_PORTS:
        return None
    parsed = _parse_authority(authority)
    if parsed is None:
        return None
    host, port = parsed
    return scheme, host, port if port is not None else _DEFAULT_PORTS[scheme]


def parse_allowed(entries: Sequence[str]) -> tuple[AllowedEntry, ...]:
    """Parse ``--allow-origin`` entries; raise ValueError naming the first malformed one."""
    parsed: list[AllowedEntry] = []
    for entry in entries:
        text = entry.strip()
        if "://" in text:
            scheme, _, authority = text.partition("://")
            scheme = scheme.lower()
            authority = authority[:-1] if authority.endswith("/") else authority
            auth = _parse_authority(authority) if scheme in _DEFAULT_PORTS else None
            if auth is None:
                raise ValueError(f"not an http(s) origin: {_quote(entry)}")
            parsed.append(AllowedEntry(auth[0], auth[1], scheme))
        else:
            auth = _parse_authority(text)
            if auth is None:
                raise ValueError(f"not a HOST[:PORT]: {_quote(entry)}")
            parsed.append(AllowedEntry(auth[0], auth[1]))
    return tuple(parsed)


def _bound_names(bound_host: str) -> tuple[frozenset[str], frozenset[int]]:
    """Host names that reach a server bound to ``bound_host``, and which IP versions' literals."""
    host = bound_host.strip().lower()
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if host in _WILDCARDS:
        if host == "0.0.0.0":
            return frozenset({"127.0.0.1", "localhost"}), frozenset({4})
        return frozenset({"127.0.0.1", "::1", "localhost"}), frozenset({4, 6})
    if host == "localhost":
        return frozenset({"localhost", "127.0.0.1", "::1"}), frozenset()
    normalised = _normalise_host(host)
    if normalised is None:
        return frozenset(), frozenset()
    if normalised in ("127.0.0.1", "::1"):
        return frozenset({normalised, "localhost"}), frozenset()
    return frozenset({normalised}), frozenset()


def _ip_version(host: str) -> int | None:
    try:
        return ipaddress.ip_address(host).version
    except ValueError:
        return None


def _decide(
    host_header: str | None,
    origin_header: str | None,
    bound_host: str,
    bound_port: int,
    allowed: Sequence[AllowedEntry],
    websocket: bool = False,
    allow_no_origin: bool = False,
) -> tuple[bool, str]:
    if host_header is None:
        return False, "no Host header"
    authority = _parse_authority(host_header.strip())
    if authority is None:
        return False, f"malformed Host {_quote(host_header)}"
    host, port = authority
    names, ip_versions = _bound_names(bound_host)
    host_ok = any(e.host == host and (e.port is None or e.port == port) for e in allowed) or (
        (port if port is not None else 80) == bound_port
        and (host in names or _ip_version(host) in ip_versions)
    )
    if not host_ok:
        return False, (
            f"Host {_quote(host_header)} is neither the bound address "
            f"({bound_host}:{bound_port}) nor allowed"
        )
    if origin_header is None:
        if websocket and not allow_no_origin:
            return False, (
                "a websocket without Origin (a program, not a browser page); start the twin "
                "with --allow-no-origin to let local tools connect"
            )
        return True, "Host is allowed; no Origin (not a browser page)"
    origin = _parse_origin(origin_header.strip())
    if origin is None:
        return False, f"Origin {_quote(origin_header)} is not an http(s) origin"
    scheme, origin_host, origin_port = origin
    if origin_host == host and origin_port == (
        port if port is not None else _DEFAULT_PORTS[scheme]
    ):
        return True, "Host is allowed; Origin is the page's own origin"
    for e in allowed:
        if e.host != origin_host:
            continue
        if e.scheme is not None:
            if e.scheme == scheme and origin_port == (e.port or _DEFAULT_PORTS[e.scheme]):
                return True, "Host is allowed; Origin is an allowed origin"
        elif e.port is None or e.port == origin_port:
            return True, "Host is allowed; Origin is an allowed host"
    return False, (
        f"Origin {_quote(origin_header)} is not the page's own origin "
        f"(Host {_quote(host_header)}) nor allowed"
    )


def check_request(
    host_header: str | None,
    origin_header: str | None,
    bound_host: str,
    bound_port: int,
    allowed: Sequence[str] = (),
    *,
    websocket: bool = False,
    allow_no_origin: bool = False,
) -> tuple[bool, str]:
    """Decide one request from its Host and Origin headers: (accepted, human-readable reason).

    ``None`` means the header is absent; ``websocket``: the request is a websocket handshake
    (refused without Origin unless ``allow_no_origin``). Pure: no I/O, no logging. See the
    module docstring for the rules. Raises ValueError if an ``allowed`` entry is malformed.
    """
    return _decide(
        host_header,
        origin_header,
        bound_host,
        bound_port,
        parse_allowed(allowed),
        websocket,
        allow_no_origin,
    )


def _is_websocket(request: Request) -> bool:
    """Whether the request asks to become a websocket."""
    return any(v.strip().lower() == "websocket" for v in request.headers.get_all("Upgrade"))


def _single(request: Request, name: str) -> tuple[str | None, bool]:
    """The one value of header ``name`` (None if absent), and False if it appears twice."""
    values = request.headers.get_all(name)
    if len(values) > 1:
        return None, False
    return (values[0] if values else None), True


class OriginGuard:
    """The installed guard of one viser server. Use :func:`install_origin_guard` to make one."""

    def __init__(
        self,
        bound_host: str,
        bound_port: int,
        allowed: Sequence[str] = (),
        allow_no_origin: bool = False,
    ) -> None:
        self.bound_host = bound_host
        self.bound_port = bound_port
        self.allowed: tuple[str, ...] = tuple(allowed)
        #: Whether websocket handshakes without Origin (local programs) are accepted.
        self.allow_no_origin = allow_no_origin
        self._allowed = parse_allowed(self.allowed)
        #: Number of refused requests (self-test excluded).
        self.refusals = 0
        self._lock = threading.Lock()
        self._probe_token = secrets.token_hex(16)
        self._server: Any = None
        self._original: _ProcessRequest | None = None

    def check(
        self, host_header: str | None, origin_header: str | None, websocket: bool = False
    ) -> tuple[bool, str]:
        """Decide a request to this server from its Host and Origin headers (``websocket``:
        it is a websocket handshake)."""
        return _decide(
            host_header,
            origin_header,
            self.bound_host,
            self.bound_port,
            self._allowed,
            websocket,
            self.allow_no_origin,
        )

    def check_request(self, request: Request) -> tuple[bool, str]:
        """Decide a parsed websockets request (refuses duplicated Host/Origin headers)."""
        host, host_single = _single(request, "Host")
        origin, origin_single = _single(request, "Origin")
        if not host_single:
            return False, "more than one Host header"
        if not origin_single:
            return False, "more than one Origin header"
        return self.check(host, origin, _is_websocket(request))

    def _refused(self, request: Request, reason: str, action: str = "refused") -> None:
        probe = request.headers.get(_PROBE_HEADER)
        if probe is not None and hmac.compare_digest(probe, self._probe_token):
            _log.debug("self-test request refused as expected: %s", reason)
            return
        with self._lock:
            self.refusals += 1
        kind = "websocket handshake" if _is_websocket(request) else "HTTP request"
        _log.warning("%s %s for %s: %s", action, kind, _quote(request.path), reason)

    def _process_request(
        self, connection: ServerConnection, request: Request
    ) -> Awaitable[Response | None] | Response | None:
        ok, reason = self.check_request(request)
        if not ok:
            self._refused(request, reason)
            return connection.respond(http.HTTPStatus.FORBIDDEN, "Forbidden\n")
        original = self._original
        if original is None:
            return None
        if len(request.path) > MAX_PATH_CHARS:
            return connection.respond(http.HTTPStatus.REQUEST_URI_TOO_LONG, "URI Too Long\n")
        path = request.path.partition("?")[0]
        if any(len(part.encode("utf-8", "replace")) > MAX_NAME_BYTES for part in path.split("/")):
            return connection.respond(http.HTTPStatus.NOT_FOUND, "Not Found\n")
        try:
            return original(connection, request)
        except (OSError, ValueError):  # a path the file system refuses: no such file
            return connection.respond(http.HTTPStatus.NOT_FOUND, "Not Found\n")

    @property
    def ws_server(self) -> Any:
        """The websockets ``Server`` the guard is installed on (None once uninstalled)."""
        return self._server

    def _attach(self, ws_server: Any) -> None:
        if not hasattr(ws_server, "process_request"):
            raise OriginGuardError(
                "websockets Server has no 'process_request' attribute: this websockets version "
                "is not supported by twin.web.origin_guard"
            )
        original = ws_server.process_request
        if isinstance(getattr(original, "__self__", None), OriginGuard):
            raise OriginGuardError("an origin guard is already installed on this server")
        if not callable(original) or not str(getattr(original, "__module__", "")).startswith(
            "viser"
        ):
            raise OriginGuardError(
                f"the server's process_request is {original!r}, not viser's HTTP handler: "
                "this viser version is not supported by twin.web.origin_guard"
            )
        self._original = original
        self._server = ws_server
        ws_server.process_request = self._process_request  # one attribute of this server only

    def uninstall(self) -> None:
        """Put viser's own handler back (for tests); the server is unguarded afterwards."""
        if self._server is not None:
            self._server.process_request = self._original
            self._server = None

    def _self_test(self, timeout_s: float = 5.0) -> None:
        """Send a foreign-Host request to the server; raise unless it is answered 403."""
        host = self.bound_host.strip("[]")
        connect_host = {"": "127.0.0.1", "0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host)
        probe = (
            f"GET / HTTP/1.1\r\nHost: {_PROBE_HOST}\r\n{_PROBE_HEADER}: {self._probe_token}\r\n"
            "Connection: close\r\n\r\n"
        ).encode("ascii")
        try:
            with socket.create_connection((connect_host, self.bound_port), timeout=timeout_s) as s:
                s.sendall(probe)
                data = b""
                while b"\r\n" not in data and len(data) < 4096:
                    chunk = s.recv(4096)
                    if not chunk:
                        break
                    data += chunk
        except OSError as exc:
            raise OriginGuardError(f"origin guard self-test could not connect: {exc}") from exc
        status_line = data.partition(b"\r\n")[0]
        if not status_line.startswith(b"HTTP/1.1 403"):
            raise OriginGuardError(
                "origin guard self-test: a request with a foreign Host was answered "
                f"{status_line[:80]!r}, not 403; the guard is not effective with this "
                "viser/websockets version"
            )

    def _close_refused_connections(self) -> None:
        """Close websocket connections opened before installation that the guard refuses."""
        server = self._server
        if server is None:
            return
        for connection in tuple(getattr(server, "connections", ())):
            request = getattr(connection, "request", None)
            if request is None:
                continue
            ok, reason = self.check_request(request)
            if not ok:
                self._refused(request, reason, action="closed earlier")
                asyncio.run_coroutine_threadsafe(
                    connection.close(1008, "refused by origin guard"), server.loop
                )


def _find_websockets_server(server: viser.ViserServer) -> Any:
    """The one websockets ``Server`` object listening for ``server``; OriginGuardError if not 1."""
    infra = getattr(server, "_websock_server", None)
    loop = getattr(infra, "_background_event_loop", None)
    if not isinstance(loop, asyncio.AbstractEventLoop):
        raise OriginGuardError(
            "cannot find the event loop of viser's websocket server "
            "(ViserServer._websock_server._background_event_loop): this viser version is not "
            "supported by twin.web.origin_guard"
        )
    port = server.get_port()

    def listens_on_port(candidate: websockets.asyncio.server.Server) -> bool:
        try:
            sockets = candidate.sockets
        except AttributeError:  # not yet attached to an asyncio server
            return False
        return any(s.getsockname()[1] == port for s in sockets)

    candidates = [
        obj
        for obj in gc.get_objects()
        if isinstance(obj, websockets.asyncio.server.Server)
        and getattr(obj, "loop", None) is loop
        and obj.is_serving()
        and listens_on_port(obj)
    ]
    if len(candidates) != 1:
        raise OriginGuardError(
            f"expected exactly one websockets Server on viser's event loop and port {port}, "
            f"found {len(candidates)}: this viser/websockets version is not supported by "
            "twin.web.origin_guard"
        )
    return candidates[0]


def install_origin_guard(
    server: viser.ViserServer,
    *,
    allowed: Sequence[str] = (),
    allow_no_origin: bool = False,
    self_test: bool = True,
) -> OriginGuard:
    """Guard every later request to ``server`` (page, assets, websocket) by Host and Origin.

    Call it right after constructing the server. ``allowed`` lists extra trusted hosts or
    origins (``HOST``, ``HOST:PORT``, ``http(s)://HOST[:PORT]``); a malformed entry raises
    ValueError. ``allow_no_origin`` accepts websocket handshakes without Origin (local tools;
    refused by default). Raises :class:`OriginGuardError` if the guard cannot be made
    effective.
    """
    guard = OriginGuard(server.get_host(), server.get_port(), allowed, allow_no_origin)
    guard._attach(_find_websockets_server(server))
    if self_test:
        guard._self_test()
    guard._close_refused_connections()
    return guard
