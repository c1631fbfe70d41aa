"""twin/web/upload_guard.py against a client that lies about a file's size: a raw websocket
client, no browser, speaking viser's messages (msgpack) to a real viser server."""

from __future__ import annotations

import logging
import socket
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import msgspec.msgpack
import pytest
import viser
import websockets.sync.client
import websockets.typing
from viser._messages import FileTransferPart

from twin.web.upload_guard import Refusal, UploadGuard

SUBPROTOCOL = f"viser-v{viser.__version__}"
MIB = 1 << 20


class _Server:
    """A viser server with one upload button capped at 5 MiB, the uploads it let through, the
    refusals, and the bytes its transfers held after each part was handled."""

    def __init__(self) -> None:
        self.server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        self.guard = UploadGuard(self.server)
        self.button = self.server.gui.add_upload_button("Upload here")
        self.refusals: list[Refusal] = []
        self.guard.cap(self.button, 5 * MIB, self.refusals.append)
        self.arrived: list[tuple[str, int]] = []
        self.arrived_event = threading.Event()
        self.held_after_part: list[int] = []

        @self.button.on_upload
        def _(_: Any) -> None:
            f = UploadGuard.take(self.button)
            self.arrived.append((f.name, len(f.content)))
            self.arrived_event.set()

        # After viser's part handler and the guard's: what the transfers still hold.
        self.server._websock_server.register_handler(FileTransferPart, self._held)

    def _held(self, _client: int, _message: FileTransferPart) -> None:
        states = self.server.gui._current_file_upload_states
        self.held_after_part.append(
            sum(len(p) for s in states.values() for p in s["parts"].values())
        )


@pytest.fixture
def served() -> Iterator[_Server]:
    """A fresh capped server, stopped afterwards."""
    s = _Server()
    try:
        yield s
    finally:
        s.server.stop()


@contextmanager
def _client(server: viser.ViserServer) -> Iterator[Any]:
    """A websocket to the server that viser counts as a page: it sends the camera message a
    page sends first (viser makes a client handle only then)."""
    port = server.get_port()
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    with websockets.sync.client.connect(
        f"ws://127.0.0.1:{port}/",
        sock=sock,
        origin=websockets.typing.Origin(f"http://127.0.0.1:{port}"),
        subprotocols=[websockets.typing.Subprotocol(SUBPROTOCOL)],
        open_timeout=10,
        close_timeout=2,
        max_size=None,
    ) as ws:
        camera = {
            "type": "ViewerCameraMessage",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [1.0, 1.0, 1.0],
            "fov": 1.0,
            "near": 0.01,
            "far": 100.0,
            "image_height": 600,
            "image_width": 800,
            "look_at": [0.0, 0.0, 0.0],
            "up_direction": [0.0, 0.0, 1.0],
        }
        ws.send(msgspec.msgpack.encode(camera))
        _wait(lambda: len(server.get_clients()) == 1)
        yield ws


def _send_upload(
    ws: Any,
    button: str,
    name: str,
    announced: int,
    parts: list[bytes],
    part_count: int | None = None,
) -> str:
    """Announce a file of ``announced`` bytes in part_count parts (default len(parts)) and
    send the parts."""
    transfer = uuid.uuid4().hex
    start = {
        "type": "FileTransferStartUpload",
        "source_component_uuid": button,
        "transfer_uuid": transfer,
        "filename": name,
        "mime_type": "text/csv",
        "part_count": len(parts) if part_count is None else part_count,
        "size_bytes": announced,
    }
    ws.send(msgspec.msgpack.encode(start))
    for i, content in enumerate(parts):
        part = {
            "type": "FileTransferPart",
            "source_component_uuid": button,
            "transfer_uuid": transfer,
            "part_index": i,
            "content": content,
        }
        ws.send(msgspec.msgpack.encode(part))
    return transfer


def _wait(condition: Any, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def test_a_client_announcing_1000_bytes_and_sending_40_mib_has_nothing_kept(
    served: _Server, caplog: pytest.LogCaptureFixture
) -> None:
    """A transfer announced as 1,000 B that sends 40 parts of 1 MiB (viser kept every part until
    the last: 39 MiB held) is dropped at its first part: nothing is held after any part, one
    warning is logged, and an honest upload on the same connection still arrives."""
    caplog.set_level(logging.WARNING, logger="twin.web.upload_guard")
    button = served.button._impl.uuid
    with _client(served.server) as ws:
        _send_upload(ws, button, "liar.csv", 1_000, [b"x" * MIB] * 40)
        _wait(lambda: len(served.held_after_part) >= 1)
        time.sleep(0.3)  # the other 39 parts find no transfer: viser drops them unread
        assert max(served.held_after_part) == 0
        assert served.server.gui._current_file_upload_states == {}
        assert served.guard.dropped == 1 and served.refusals == []
        said = [r.getMessage() for r in caplog.records if r.name == "twin.web.upload_guard"]
        assert said == [
            "upload 'liar.csv' from page 0 dropped: 1,048,576 bytes received where 1,000 were "
            "announced"
        ]
        _send_upload(ws, button, "honest.csv", 3 * MIB, [b"y" * MIB] * 3)
        assert served.arrived_event.wait(10)
    assert served.arrived == [("honest.csv", 3 * MIB)]


def test_a_transfer_whose_bytes_pass_the_cap_is_refused_to_its_page(served: _Server) -> None:
    """A transfer announced under the 5 MiB cap whose parts bring it past the cap is refused
    with the bytes received, as an announced oversize file is."""
    button = served.button._impl.uuid
    with _client(served.server) as ws:
        _send_upload(ws, button, "grows.csv", 4 * MIB, [b"z" * (6 * MIB)] + [b"z"] * 3)
        _wait(lambda: served.refusals != [])
        time.sleep(0.2)
    (r,) = served.refusals
    assert (r.name, r.size_bytes, r.max_bytes) == ("grows.csv", 6 * MIB, 5 * MIB)
    assert served.server.gui._current_file_upload_states == {}
    assert max(served.held_after_part) == 0 and served.arrived == []


def test_unfinished_uploads_together_hold_at_most_the_in_flight_cap() -> None:
    """Ten honest-looking transfers of 4 MiB that never send their last part may hold no more
    than the guard's in-flight budget (10 MiB here) together: the parts past it drop their
    transfers."""
    s = _Server()
    try:
        s.guard._in_flight_cap = 10 * MIB
        button = s.button._impl.uuid
        with _client(s.server) as ws:
            for i in range(10):
                _send_upload(ws, button, f"part_{i}.csv", 4 * MIB, [b"w" * MIB] * 3, part_count=4)
            _wait(lambda: len(s.held_after_part) >= 30)
            assert max(s.held_after_part) <= 10 * MIB
            assert s.guard.dropped >= 6
    finally:
        s.server.stop()
