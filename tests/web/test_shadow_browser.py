"""Shadow mode in the browser (Chromium): the page's twin started with a shadow session on a free
UDP port, a fake cell playing a twin-made cell log to it; the Shadow folder says it follows the
cell, counts its messages, shows the head's residual, records the session for download, and says
"the cell is silent" within 1.5 s of the stream's end (plus the page's own delay, measured)."""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from twin.logs import CellLog, log_from_bytes, read_cell_log
from twin.run.bug_log import BUG_LOG_MARK
from twin.run.build import prepare_scenario
from twin.run.experiment import run_method
from twin.run.options import scenario_from_values
from twin.shadow.alarms import AlarmLimits
from twin.shadow.fake_cell import FakeCellOptions, play
from twin.shadow.feed import LOOPBACK, parse_address
from twin.shadow.runner import ShadowConfig
from twin.web.panel.shadow_folder import RECORDING_NAME

pytestmark = pytest.mark.browser

SILENT_WITHIN_S = 1.5
"""The brief: 'the cell is silent' on the page within this long of the stream's last message."""
PAGE_MARGIN_S = 0.5
"""Added for the browser's own delay (websocket, React's render, Playwright's poll); measured at
well under 0.1 s on the 2-core test machine (the test prints it)."""


@pytest.fixture(scope="module")
def cell_log(tmp_path_factory: pytest.TempPathFactory) -> CellLog:
    """A recorded PBLF-FF run (4 s of course, 10 s in all with its settling)."""
    path = tmp_path_factory.mktemp("shadow_browser") / "cell.mcap"
    sc = scenario_from_values({"methods": "pblf_ff", "duration": 4})
    run_method(prepare_scenario(sc), "pblf_ff", record=path)
    return read_cell_log(path)


@pytest.fixture(scope="module")
def shadow_twin() -> Iterator[tuple[str, Any]]:
    """The page's twin in this process with a shadow session on a free UDP port of 127.0.0.1:
    (the page's URL, the web session; its ``shadow`` is the ShadowSession); all stopped after."""
    from twin.web.serve import build_twin

    config = ShadowConfig(parse_address("udp://127.0.0.1:0"), LOOPBACK, {}, AlarmLimits())
    server, session = build_twin("127.0.0.1", 0, shadow=config)
    try:
        yield f"http://127.0.0.1:{server.get_port()}", session
    finally:
        session.shadow.stop()
        session.stop()
        server.stop()


_SILENT_SHOWN = """() => [...document.querySelectorAll('strong')]
    .some(e => e.innerText.startsWith('ALARM: the cell is silent'))"""
"""The standing alarm of the cell's silence, in bold, is on the page."""


def test_the_shadow_folder_follows_a_cell_and_says_when_it_falls_silent(
    open_page: Callable[..., Any],
    shadow_twin: tuple[str, Any],
    cell_log: CellLog,
    tmp_path: Path,
    capfd: pytest.CaptureFixture[str],
) -> None:
    url, session = shadow_twin
    page = open_page(url)
    page.get_by_text(re.compile(r"^Shadow: waiting for the cell's stream")).first.wait_for(
        timeout=30_000
    )
    assert page.get_by_text("no alarm standing").first.is_visible()
    address = session.shadow.feed.address
    stopping = threading.Event()
    played: dict[str, Any] = {}

    def cell() -> None:
        try:
            played["sent"] = play(cell_log, address, FakeCellOptions(), stop=stopping.is_set)
        finally:
            played["end"] = time.monotonic()

    player = threading.Thread(target=cell, name="fake cell", daemon=True)
    player.start()
    try:
        page.get_by_text(re.compile(r"^Shadow: following semicircle on ")).first.wait_for(
            timeout=60_000
        )
        page.get_by_text(re.compile(r": [1-9][\d,]* messages, \d+/s")).first.wait_for(
            timeout=10_000
        )
        page.get_by_text(
            re.compile(r"head residual now \(cell minus twin\): x -?\d+\.\d\d, y -?\d+\.\d\d")
        ).first.wait_for(timeout=10_000)
        page.get_by_role("button", name="Record the shadow session (MCAP)").click()
        page.get_by_role("button", name="Stop recording").wait_for(timeout=5_000)
        # No silence alarm while the cell streams (on a slow page the 10 s stream may be over
        # by now, and then the alarm is right).
        streaming = "end" not in played
        assert not (streaming and page.evaluate(_SILENT_SHOWN))
        player.join(timeout=60.0)
        assert not player.is_alive() and played["sent"]["sent"] > 500, played
        page.wait_for_function(_SILENT_SHOWN, timeout=10_000, polling="raf")
        delay = time.monotonic() - played["end"]
        with capfd.disabled():
            print(f"\n'the cell is silent' on the page {delay:.3f} s after the stream's end")
        assert delay < SILENT_WITHIN_S + PAGE_MARGIN_S, delay
        # The events list has it too, newest first.
        events = page.get_by_text(re.compile(r"^Alarm events, newest first")).first
        assert events.is_visible()
        page.get_by_role("button", name="Stop recording").click()
        download_button = page.get_by_role(
            "button", name=f"Download the recording ({RECORDING_NAME})"
        )
        page.wait_for_function(
            "name => [...document.querySelectorAll('button')].some("
            "b => b.innerText.includes(name) && !b.disabled)",
            arg=RECORDING_NAME,
            timeout=5_000,
        )
        with page.expect_download(timeout=10_000) as info:
            download_button.click()
        assert info.value.suggested_filename == RECORDING_NAME
        saved = tmp_path / RECORDING_NAME
        info.value.save_as(saved)
        recorded = log_from_bytes(saved.read_bytes(), RECORDING_NAME)
        assert recorded.n_measurements > 10 and recorded.header.course == "semicircle"
    finally:
        stopping.set()
        player.join(timeout=10.0)
    assert BUG_LOG_MARK not in capfd.readouterr().err
