"""Uploads: refuse a file over its size cap before its bytes arrive, and let go of accepted ones.

viser 1.1.1 has no upload size limit. Its client announces an upload with one
``FileTransferStartUpload`` message (file name and ``size_bytes``) and then sends the file in
512 KiB ``FileTransferPart`` messages, which the server buffers
(``GuiApi._current_file_upload_states``) until all have arrived; only then does ``on_upload``
fire, with the whole file in memory. And the upload button keeps the last file in its ``value``
until the next upload, so a refused 250 MiB mesh stayed resident (measured: 525 -> 973 MB).

``UploadGuard`` registers one more handler for ``FileTransferStartUpload`` on the server's
websocket interface (``ViserServer._websock_server.register_handler``, which keeps a list per
message type and calls the handlers in order, so ours runs right after viser's has created the
transfer's buffer). For a button with a cap, an announced size over the cap removes that buffer
at once: every part that follows finds no transfer and is dropped unread, so at most one 512 KiB
part is ever held; the client's progress notification is closed with a final acknowledgement,
and the refusal callback tells the user. ``take(button)`` hands over an accepted file and resets
the button's stored value, so the bytes live only as long as the caller keeps them.

The announced size is only a claim: a client that announces 1,000 bytes and then sends 120
parts of 1 MiB had all 125 MB kept until its last part (viser checks the total only then). So
the guard also handles every ``FileTransferPart``, right after viser's handler has stored it,
and counts the bytes the transfer has received: once they pass the announced size (which an
honest browser never does), or the bytes held by all transfers together pass
``max_in_flight_bytes``, the transfer's buffer is dropped with the part just stored, so at most
one part more than was announced is ever held. A transfer over its button's cap is refused to
the user as an announced one is; one that only outgrew its announcement (a lying client, not a
browser) is dropped with a warning on the logger ``twin.web.upload_guard``.

viser also broadcasts each upload's progress acknowledgements (``FileTransferPartAck``) to every
page and keeps them in the server's message buffer, so every other page, and every page opened
later, showed "Uploading undefined (...) File uploaded successfully" for an upload it never made.
The guard sends them to the uploading page only: it wraps the websocket interface's
``queue_message`` (viser's part handler looks it up at each call) and hands an acknowledgement to
the connection of the transfer's owner (``client_id`` in viser's transfer state), or drops it when
that page is gone.

viser's upload button also shows a notification of its own, "Uploading <name> ... File uploaded
successfully.", made by the page (its id is "upload-" and the transfer's id) and closed only by
its own timer: beside the red refusal of a file the panel refused, it said the opposite.
``hide_upload_note(button, client)`` takes it down on that page (viser's remove-notification
message with that id), and a transfer refused for its size takes it down too.

All of it touches viser internals; the constructor checks that they are there and raises
``UploadGuardError`` otherwise, so a changed viser fails at start-up instead of leaving uploads
unguarded (design.md §14).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any, NamedTuple

import viser
from viser._messages import (
    FileTransferPart,
    FileTransferPartAck,
    FileTransferStartUpload,
    RemoveNotificationMessage,
)

__all__ = ["UploadGuard", "UploadGuardError", "Refusal", "MAX_IN_FLIGHT_BYTES"]

MAX_IN_FLIGHT_BYTES = 128 * 1024 * 1024
"""Most bytes all unfinished uploads together may hold [bytes] (two of the largest cap's, 50 MiB,
and more): a part that would pass it drops its transfer."""

_log = logging.getLogger("twin.web.upload_guard")


class UploadGuardError(RuntimeError):
    """viser does not look as this guard expects (a changed version): uploads cannot be capped."""


class Refusal(NamedTuple):
    """An upload refused for its size."""

    client: viser.ClientHandle | None
    """The page that sent it (None if it is gone)."""
    name: str
    """The file name as the browser gave it."""
    size_bytes: int
    """The size the browser announced, or the bytes received when they passed the cap [bytes]."""
    max_bytes: int
    """The button's cap [bytes]."""


class _Cap(NamedTuple):
    max_bytes: int
    on_refused: Callable[[Refusal], None]


class UploadGuard:
    """Size caps for a server's upload buttons, enforced when an upload is announced."""

    def __init__(
        self,
        server: viser.ViserServer,
        max_in_flight_bytes: int = MAX_IN_FLIGHT_BYTES,
        client: viser.ClientHandle | None = None,
    ) -> None:
        """client: guard one page's own upload buttons (its own GUI and connection) instead of
        the server's."""
        gui = server.gui if client is None else client.gui
        states = getattr(gui, "_current_file_upload_states", None)
        ws = getattr(server, "_websock_server", None)
        if client is not None:
            ws = getattr(client, "_websock_connection", None)
        if (
            not isinstance(states, dict)
            or not callable(getattr(ws, "register_handler", None))
            or not callable(getattr(ws, "queue_message", None))
        ):
            raise UploadGuardError(
                "viser's upload internals changed (GuiApi._current_file_upload_states, "
                "ViserServer._websock_server / ClientHandle._websock_connection register_handler "
                "or queue_message is missing); update twin/web/upload_guard.py for this viser "
                "version"
            )
        self._server = server
        self._states: dict[str, Any] = states
        self._caps: dict[str, _Cap] = {}
        self._last_transfer: dict[tuple[str, int], str] = {}
        """The last transfer started on each (button, page): its page's upload notification."""
        self._lock = threading.Lock()
        self._in_flight_cap = int(max_in_flight_bytes)
        self.refused = 0
        """Uploads refused so far."""
        self.dropped = 0
        """Transfers dropped while their parts arrived (over the cap, their announced size or
        the bytes all uploads may hold)."""
        ws.register_handler(FileTransferStartUpload, self._on_start)  # type: ignore[union-attr]
        # Registered after viser's own part handler, so it runs on the part just stored.
        ws.register_handler(FileTransferPart, self._on_part)  # type: ignore[union-attr]
        if client is None:  # a page's own connection sends its acknowledgements to it alone
            self._broadcast = ws.queue_message  # type: ignore[union-attr]
            ws.queue_message = self._queue_message  # type: ignore[union-attr]

    def _queue_message(self, message: Any) -> None:
        """The websocket interface's queue_message, with upload acknowledgements sent only to
        the page that uploads (or dropped when it is gone) instead of to every page."""
        if not isinstance(message, FileTransferPartAck):
            self._broadcast(message)
            return
        state = self._states.get(message.transfer_uuid)
        owner = state.get("client_id") if isinstance(state, dict) else None
        client = None if owner is None else self._server.get_clients().get(owner)
        if client is not None:
            client._websock_connection.queue_message(message)

    def cap(
        self,
        button: viser.GuiUploadButtonHandle,
        max_bytes: int,
        on_refused: Callable[[Refusal], None],
    ) -> None:
        """Refuse uploads to ``button`` announced larger than max_bytes; call on_refused for each."""
        with self._lock:
            self._caps[button._impl.uuid] = _Cap(int(max_bytes), on_refused)

    def hide_upload_note(
        self, button: viser.GuiUploadButtonHandle, client: viser.ClientHandle | None
    ) -> None:
        """Take down viser's own "File uploaded successfully." notification of the page's last
        upload to button (the panel refused the file: only its refusal must show)."""
        if client is None:
            return
        with self._lock:
            transfer = self._last_transfer.pop((button._impl.uuid, client.client_id), None)
        if transfer is not None:
            self._hide(client, transfer)

    @staticmethod
    def _hide(client: Any, transfer: str) -> None:
        """Remove the page's notification of a transfer (the id viser's page gives it)."""
        client._websock_connection.queue_message(RemoveNotificationMessage(f"upload-{transfer}"))

    def _on_start(self, client_id: int, message: FileTransferStartUpload) -> None:
        with self._lock:
            cap = self._caps.get(message.source_component_uuid)
            key = (str(message.source_component_uuid), client_id)
            self._last_transfer.pop(key, None)  # a new dict entry last: the oldest go first
            self._last_transfer[key] = message.transfer_uuid
            while len(self._last_transfer) > 256:
                self._last_transfer.pop(next(iter(self._last_transfer)))
        if cap is None or message.size_bytes <= cap.max_bytes:
            return
        # Drop the transfer's buffer: the parts still on the way find no transfer and are
        # discarded unread (viser's part handler returns on an unknown transfer).
        self._states.pop(message.transfer_uuid, None)
        self.refused += 1
        client = self._close(
            client_id, message.source_component_uuid, message.transfer_uuid, message.size_bytes
        )
        cap.on_refused(Refusal(client, message.filename, message.size_bytes, cap.max_bytes))

    def _close(self, client_id: int, source: str | None, transfer: str, size: int) -> Any:
        """Close the page's own progress notification of a dropped transfer (the transfer is
        over for us); the page's client handle, or None when it is gone."""
        client = self._server.get_clients().get(client_id)
        if client is not None:
            client._websock_connection.queue_message(
                FileTransferPartAck(
                    source_component_uuid=source,
                    transfer_uuid=transfer,
                    transferred_bytes=size,
                    total_bytes=size,
                )
            )
            self._hide(client, transfer)
        return client

    def _on_part(self, client_id: int, message: FileTransferPart) -> None:
        """After viser has stored a part: drop the transfer once it holds more than it
        announced, more than its button's cap, or more than all uploads may hold together."""
        state = self._states.get(message.transfer_uuid)
        if not isinstance(state, dict):
            return
        received = int(state.get("transferred_bytes", 0))
        announced = int(state.get("total_bytes", 0))
        with self._lock:
            cap = self._caps.get(str(message.source_component_uuid))
        over_cap = cap is not None and received > cap.max_bytes
        held = sum(
            int(s.get("transferred_bytes", 0))
            for s in list(self._states.values())
            if isinstance(s, dict)
        )
        if not (over_cap or received > announced or held > self._in_flight_cap):
            return
        self._states.pop(message.transfer_uuid, None)
        self.dropped += 1
        name = str(state.get("filename", ""))
        client = self._close(
            client_id, message.source_component_uuid, message.transfer_uuid, announced
        )
        if over_cap and cap is not None:
            self.refused += 1
            cap.on_refused(Refusal(client, name, received, cap.max_bytes))
            return
        why = (
            f"{received:,} bytes received where {announced:,} were announced"
            if received > announced
            else f"all uploads together hold {held:,} bytes, over {self._in_flight_cap:,}"
        )
        _log.warning("upload %r from page %s dropped: %s", name[:80], client_id, why)

    @staticmethod
    def take(button: viser.GuiUploadButtonHandle) -> viser.UploadedFile:
        """The file just uploaded to button, which then forgets it (viser would keep its bytes
        until the next upload)."""
        f = button.value
        button._impl.value = viser.UploadedFile("", b"")
        return f
