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

viser also broadcasts each upload's progress acknowledgements (``FileTransferPartAck``) to every
page and keeps them in the server's message buffer, so every other page, and every page opened
later, showed "Uploading undefined (...) File uploaded successfully" for an upload it never made.
The guard sends them to the uploading page only: it wraps the websocket interface's
``queue_message`` (viser's part handler looks it up at each call) and hands an acknowledgement to
the connection of the transfer's owner (``client_id`` in viser's transfer state), or drops it when
that page is gone.

All of it touches viser internals; the constructor checks that they are there and raises
``UploadGuardError`` otherwise, so a changed viser fails at start-up instead of leaving uploads
unguarded (design.md §14).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, NamedTuple

import viser
from viser._messages import FileTransferPartAck, FileTransferStartUpload

__all__ = ["UploadGuard", "UploadGuardError", "Refusal"]


class UploadGuardError(RuntimeError):
    """viser does not look as this guard expects (a changed version): uploads cannot be capped."""


class Refusal(NamedTuple):
    """An upload refused for its size."""

    client: viser.ClientHandle | None
    """The page that sent it (None if it is gone)."""
    name: str
    """The file name as the browser gave it."""
    size_bytes: int
    """The size the browser announced [bytes]."""
    max_bytes: int
    """The button's cap [bytes]."""


class _Cap(NamedTuple):
    max_bytes: int
    on_refused: Callable[[Refusal], None]


class UploadGuard:
    """Size caps for a server's upload buttons, enforced when an upload is announced."""

    def __init__(self, server: viser.ViserServer) -> None:
        states = getattr(server.gui, "_current_file_upload_states", None)
        ws = getattr(server, "_websock_server", None)
        if (
            not isinstance(states, dict)
            or not callable(getattr(ws, "register_handler", None))
            or not callable(getattr(ws, "queue_message", None))
        ):
            raise UploadGuardError(
                "viser's upload internals changed (GuiApi._current_file_upload_states, "
                "ViserServer._websock_server.register_handler or queue_message is missing); "
                "update twin/web/upload_guard.py for this viser version"
            )
        self._server = server
        self._states: dict[str, Any] = states
        self._caps: dict[str, _Cap] = {}
        self._lock = threading.Lock()
        self.refused = 0
        """Uploads refused so far."""
        ws.register_handler(FileTransferStartUpload, self._on_start)  # type: ignore[union-attr]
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

    def _on_start(self, client_id: int, message: FileTransferStartUpload) -> None:
        with self._lock:
            cap = self._caps.get(message.source_component_uuid)
        if cap is None or message.size_bytes <= cap.max_bytes:
            return
        # Drop the transfer's buffer: the parts still on the way find no transfer and are
        # discarded unread (viser's part handler returns on an unknown transfer).
        self._states.pop(message.transfer_uuid, None)
        self.refused += 1
        client = self._server.get_clients().get(client_id)
        if client is not None:
            # Close the page's own progress notification: the transfer is over for us.
            client._websock_connection.queue_message(
                FileTransferPartAck(
                    source_component_uuid=message.source_component_uuid,
                    transfer_uuid=message.transfer_uuid,
                    transferred_bytes=message.size_bytes,
                    total_bytes=message.size_bytes,
                )
            )
        cap.on_refused(Refusal(client, message.filename, message.size_bytes, cap.max_bytes))

    @staticmethod
    def take(button: viser.GuiUploadButtonHandle) -> viser.UploadedFile:
        """The file just uploaded to button, which then forgets it (viser would keep its bytes
        until the next upload)."""
        f = button.value
        button._impl.value = viser.UploadedFile("", b"")
        return f
