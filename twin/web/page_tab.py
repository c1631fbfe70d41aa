"""A page names its browser tab to the server, so that a reload can find its twin again.

Why this exists
---------------
viser's page opens its websocket at the page's own address without the query string and then
sends the camera: nothing in a connection tells one tab from another, so a reloaded page was a
new visitor and its twin was lost. This module adds the one thing that is missing: a **tab
token**, 128 random bits the page keeps in the tab's ``sessionStorage`` (it survives a reload of
that tab and is not shared with other tabs or windows), sent in the websocket's address.

How
---
* :func:`install_page_tab` wraps the ``process_request`` of the websockets server behind the
  viser server (the origin guard's wrapper, so every request is still checked first). A ``200``
  answer for the page itself (``/`` or ``/index.html``) gets a short script at the start of its
  ``<head>``, before viser's bundle: it reads or makes the tab's token and sets the page's
  ``?websocket=`` parameter (viser's own way to name the websocket's address) to the page's
  address with ``?tab=TOKEN``. viser's page then connects there, and keeps that address when it
  reconnects by itself after a network blip. A token taken from a copied address is replaced by
  the tab's own, so a shared link never carries somebody else's twin; and a ``?websocket=`` a
  link brings is replaced by the page's own address, so a link cannot make the twin's page
  connect to another server (viser's page would follow it).
* :func:`tab_of` reads the token back from the handshake of a connected page: viser keeps each
  client's websockets connection (``WebsockServer._live_connections``, filled before its
  connect callbacks run), whose ``request.path`` holds the query. Anything but 32 hex digits is
  no token.

A tab's token can come from a second live connection: the page reloaded before the server saw
the old connection close, a page whose network dropped (a laptop that slept) and that
reconnected while the server still holds its dead connection, or a duplicated tab (the browser
copies ``sessionStorage``). :func:`answers` tells them apart: the old connection is pinged, and
one that does not answer within a second and a half is dead (it is dropped, and its twin goes
to the new one); one that answers is another live page, which keeps its twin.

A program that connects without the page (a test, a bench) sends no token and never rejoins.
The token is a secret between a tab and its twin: it is never shown on another page or logged.
"""

from __future__ import annotations

import asyncio
import contextlib
import gzip
import http
import re
import urllib.parse
from typing import Any

from websockets.datastructures import Headers
from websockets.http11 import Response

__all__ = [
    "TAB_KEY",
    "TAB_SCRIPT",
    "PING_S",
    "answers",
    "close_page",
    "drop_if_silent",
    "install_page_tab",
    "tab_of",
    "with_tab_script",
]

TAB_KEY = "afp-twin-tab"
"""The tab's ``sessionStorage`` key of its token (and the name of the websocket's parameter is
``tab``)."""

_TOKEN = re.compile(r"[0-9a-f]{32}")
PING_S = 1.5
"""A page's connection that does not answer a ping within this long [s] is dead."""

TAB_SCRIPT = (
    "<script>(function(){try{"
    f'var k="{TAB_KEY}",s=window.sessionStorage,t=s.getItem(k);'
    "if(!t||!/^[0-9a-f]{32}$/.test(t)){var b=new Uint8Array(16);crypto.getRandomValues(b);"
    't="";for(var i=0;i<16;i++){t+=(b[i]+256).toString(16).slice(1);}s.setItem(k,t);}'
    "var q=new URLSearchParams(location.search);"
    'if(q.has("playbackPath")){return;}'
    'var w=((location.protocol==="https:"?"wss://":"ws://")+location.host+location.pathname)'
    '.replace(/\\/+$/,"");'
    'q.delete("websocket");var rest=q.toString();'
    'history.replaceState(null,"",location.pathname+"?websocket="+w+"/?tab="+t'
    '+(rest?"&"+rest:"")+location.hash);'
    "}catch(e){}})();</script>"
)
"""The page's first script: the tab's token (made once per tab, kept in ``sessionStorage``) in
the websocket address that viser's page reads from ``?websocket=``."""


def with_tab_script(page: bytes) -> bytes:
    """The page's HTML with :data:`TAB_SCRIPT` first in its head (unchanged without a head)."""
    at = page.find(b"<head>")
    if at < 0:
        return page
    at += len(b"<head>")
    return page[:at] + TAB_SCRIPT.encode("ascii") + page[at:]


class _PageTab:
    """The wrapper of the websockets server's ``process_request`` (see the module docstring)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self._made: dict[str, tuple[object, bytes]] = {}  # encoding -> (viser's page, ours)

    def __call__(self, connection: Any, request: Any) -> Any:
        answer = self.inner(connection, request)
        if not isinstance(answer, Response) or answer.status_code != http.HTTPStatus.OK:
            return answer
        if request.path.partition("?")[0] not in ("/", "/index.html"):
            return answer
        encoding = answer.headers.get("Content-Encoding", "identity")
        kept = self._made.get(encoding)
        if kept is None or kept[0] is not answer.body:
            body = bytes(answer.body)
            try:
                html = gzip.decompress(body) if encoding == "gzip" else body
            except (OSError, EOFError):  # not viser's page after all: leave it
                return answer
            ours = with_tab_script(html)
            kept = (answer.body, gzip.compress(ours) if encoding == "gzip" else ours)
            self._made[encoding] = kept
        headers = Headers(answer.headers)
        del headers["Content-Length"]  # a Headers item set is one more value, not a new one
        headers["Content-Length"] = str(len(kept[1]))
        return Response(answer.status_code, answer.reason_phrase, headers, kept[1])


def install_page_tab(ws_server: Any) -> None:
    """Put the tab script into every page ``ws_server`` (the websockets ``Server`` behind the
    viser server, its origin guard installed) answers."""
    ws_server.process_request = _PageTab(ws_server.process_request)


def tab_of(server: Any, client_id: int) -> str | None:
    """The tab token the page of ``client_id`` connected with (None: none, or not a token)."""
    connection, _ = _connection_and_loop(server, client_id)
    path = getattr(getattr(connection, "request", None), "path", None)
    if not isinstance(path, str):  # (tests/web/test_page_tab.py fails if viser moved it)
        return None
    query = urllib.parse.parse_qs(urllib.parse.urlsplit(path).query)
    tokens = query.get("tab", [])
    if len(tokens) != 1 or not _TOKEN.fullmatch(tokens[0]):
        return None
    return tokens[0]


def _connection_and_loop(server: Any, client_id: int) -> tuple[Any, Any]:
    infra = getattr(server, "_websock_server", None)
    connection = getattr(infra, "_live_connections", {}).get(client_id)
    loop = getattr(infra, "_background_event_loop", None)
    return connection, loop


def answers(server: Any, client_id: int, timeout_s: float = PING_S) -> bool:
    """The page of ``client_id`` answers a ping within ``timeout_s`` (False: it is gone, or its
    connection is dead). Call it from another thread than viser's event loop."""
    connection, loop = _connection_and_loop(server, client_id)
    if connection is None or not isinstance(loop, asyncio.AbstractEventLoop):
        return False

    async def ping() -> None:
        pong = await connection.ping()
        await asyncio.wait_for(pong, timeout_s)

    try:
        asyncio.run_coroutine_threadsafe(ping(), loop).result(timeout_s + 1.0)
    except Exception:  # closed, timed out, or the loop stopped: no answer
        return False
    return True


def close_page(server: Any, client_id: int) -> None:
    """Drop the connection of ``client_id`` (a dead one: viser then says it left)."""
    connection, loop = _connection_and_loop(server, client_id)
    if connection is None or not isinstance(loop, asyncio.AbstractEventLoop):
        return
    # Dropped, not closed: a closing handshake would wait for the dead page's answer (ten
    # seconds) before viser says the page left.
    transport = getattr(connection, "transport", None)
    if transport is not None:
        with contextlib.suppress(RuntimeError):  # the loop stopped: nothing to close
            loop.call_soon_threadsafe(transport.abort)


def drop_if_silent(server: Any, client_id: int) -> bool:
    """Drop the connection of ``client_id`` if it does not answer a ping (:func:`answers`);
    whether it was silent."""
    if answers(server, client_id):
        return False
    close_page(server, client_id)
    return True
