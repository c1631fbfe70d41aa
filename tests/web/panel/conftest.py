"""What the panel's tests share: a real viser server without a page, stopped after the test."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import viser


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    """A viser server on a free port of 127.0.0.1 (no page connects), stopped after the test."""
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield s
    finally:
        s.stop()
