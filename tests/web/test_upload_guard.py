"""twin/web/upload_guard.py: an upload over its cap is refused when announced and never buffered;
an accepted one reaches on_upload and the button lets go of its bytes (real viser and Chromium)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import viser

from tests.browser import page_at
from twin.web.upload_guard import Refusal, UploadGuard, UploadGuardError

pytestmark = pytest.mark.browser

CAP = 1024 * 1024


class _Page:
    def __init__(self) -> None:
        self.server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        self.guard = UploadGuard(self.server)
        self.button = self.server.gui.add_upload_button("Upload here", mime_type="*/*")
        self.refusals: list[Refusal] = []
        self.uploads: list[tuple[str, int]] = []
        self.event = threading.Event()
        self.guard.cap(self.button, CAP, lambda r: (self.refusals.append(r), self.event.set()))

        @self.button.on_upload
        def _(_: Any) -> None:
            f = UploadGuard.take(self.button)
            self.uploads.append((f.name, len(f.content)))
            self.event.set()


@pytest.fixture(scope="module")
def page(chromium: Any) -> Iterator[tuple[_Page, Any]]:
    """A viser server with one capped upload button, and a Chromium page on it."""
    p = _Page()
    try:
        tab = page_at(
            chromium, f"http://127.0.0.1:{p.server.get_port()}", ready="Upload here", timeout=60_000
        )
        try:
            yield p, tab
        finally:
            tab.close()
    finally:
        p.server.stop()


def _upload(p: _Page, tab: Any, name: str, size: int) -> None:
    p.event.clear()
    tab.locator("input[type=file]").first.set_input_files(
        {"name": name, "mimeType": "application/octet-stream", "buffer": b"x" * size}
    )
    assert p.event.wait(60)
    time.sleep(0.5)  # the parts still in flight arrive and must find no transfer


def test_an_upload_over_the_cap_is_refused_and_not_buffered(page: tuple[_Page, Any]) -> None:
    """A 3 MiB file on a 1 MiB button: refused with its announced size, no buffer, no on_upload."""
    p, tab = page
    _upload(p, tab, "big.bin", 3 * CAP)
    assert [(r.name, r.size_bytes, r.max_bytes) for r in p.refusals] == [("big.bin", 3 * CAP, CAP)]
    assert p.uploads == [] and p.server.gui._current_file_upload_states == {}


def test_an_upload_under_the_cap_arrives_and_is_let_go(page: tuple[_Page, Any]) -> None:
    """A 0.6 MiB file reaches on_upload whole, and the button keeps none of it afterwards."""
    p, tab = page
    _upload(p, tab, "small.bin", 600_000)
    assert p.uploads == [("small.bin", 600_000)]
    assert p.button.value.content == b"" and p.server.gui._current_file_upload_states == {}


def test_only_the_uploading_page_sees_the_upload_s_progress(
    page: tuple[_Page, Any], open_page: Callable[..., Any]
) -> None:
    """viser broadcast every upload's acknowledgements and kept them for later pages, which all
    showed 'Uploading undefined ... File uploaded successfully': now the uploading page alone
    sees its progress; a page open meanwhile and a page opened after it see nothing of it."""
    p, tab = page
    url = f"http://127.0.0.1:{p.server.get_port()}"
    other = open_page(url, viewport=None, ready="Upload here", timeout=60_000)
    _upload(p, tab, "again.bin", 1000)
    tab.get_by_text("File uploaded successfully").first.wait_for(timeout=10_000)
    later = open_page(url, viewport=None, ready="Upload here", timeout=60_000)
    later.wait_for_timeout(2000)
    assert other.get_by_text("Uploading").count() == 0
    assert later.get_by_text("Uploading").count() == 0
    buffered = p.server._websock_server.get_message_buffer().message_from_id.values()
    assert not [m for m in buffered if type(m).__name__ == "FileTransferPartAck"]


def test_a_changed_viser_fails_loudly() -> None:
    """Without the internals it relies on, the guard refuses to start instead of doing nothing."""

    class NotViser:
        gui = object()

    with pytest.raises(UploadGuardError, match="upload internals changed"):
        UploadGuard(NotViser())  # type: ignore[arg-type]
