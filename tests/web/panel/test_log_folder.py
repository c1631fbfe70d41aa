"""The Cell log folder replays an uploaded log against the scenario in use and shows its tables,
its residual and the cell as measured along a slider; a broken log is refused with its reason
and what was shown stays (a real viser server and scene, no page)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
import viser

from twin.model.cell import nominal_cell
from twin.run.build import prepare_scenario
from twin.run.experiment import run_method
from twin.run.options import scenario_from_values
from twin.run.scenario import Scenario
from twin.web.panel.context import PanelContext
from twin.web.panel.log_folder import LogFolder
from twin.web.scene import CellScene
from twin.web.upload_guard import UploadGuard


class _Settings:
    def __init__(self) -> None:
        self.scenario = Scenario()


class _Session:
    def __init__(self) -> None:
        self.settings = _Settings()
        self.lock = threading.Lock()

    def post(self, cmd: Any) -> None:
        pass


class _Event:
    client = None


@pytest.fixture(scope="module")
def log_bytes(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """A recorded run of Non-C with a 6 mm base error."""
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    sc = scenario_from_values({"methods": "nonc", "duration": 3, "calib_error": "6,0,0"})
    run_method(prepare_scenario(sc), "nonc", record=path)
    return path.read_bytes()


@pytest.fixture
def folder(
    server: viser.ViserServer,
) -> Iterator[tuple[LogFolder, list[tuple[str, str, bool]]]]:
    cell = nominal_cell()
    ctx = PanelContext(server, cell, CellScene(server, cell, None))
    ctx.session = _Session()  # type: ignore[assignment]
    said: list[tuple[str, str, bool]] = []
    ctx.notify = lambda client, title, body, error=False, max_len=300: said.append(  # type: ignore[method-assign]
        (title, body, error)
    )
    f = LogFolder(ctx, server.gui)
    f.bind(ctx.session, UploadGuard(server))  # type: ignore[arg-type]
    yield f, said


def _upload(f: LogFolder, name: str, data: bytes) -> None:
    f.upload._impl.value = viser.UploadedFile(name, data)
    for cb in f.upload._impl.update_cb:
        cb(_Event())


def _wait(cond: Any, timeout: float = 120.0) -> bool:
    end = time.time() + timeout
    while time.time() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


def test_a_log_is_replayed_and_shown_beside_the_twin(
    folder: tuple[LogFolder, list[tuple[str, str, bool]]], log_bytes: bytes
) -> None:
    """The tables (measured, and the residual of the nominal cell: the base error's size), the
    residual plot and the slider; moving the slider places the cell as measured."""
    f, said = folder
    _upload(f, "run.mcap", log_bytes)
    assert said[0][0] == "Cell log loaded"
    assert _wait(lambda: any(t == "Cell log replayed" for t, _, _ in said)), said
    text = f.summary.content
    assert "**Measured** (not true" in text and "| residual |" in text and "head (RMSE)" in text
    assert not f.slider.disabled and f.slider.max > 3.0
    assert len(f.plot.data[0]) > 100
    f.slider.value = 4.0
    ghost = f.ctx.scene._log_ghost
    assert ghost["head"].visible or ghost["platform"].visible


def test_a_broken_log_is_refused_and_what_was_shown_stays(
    folder: tuple[LogFolder, list[tuple[str, str, bool]]], log_bytes: bytes
) -> None:
    """A truncated CSV and bytes that are no log: 'Cell log refused' with the reason, the
    folder as it was."""
    f, said = folder
    before = f.summary.content
    _upload(f, "bad.csv", b"# afp-twin cell log\n# course: x\n")
    _upload(f, "bad.mcap", b"\x00garbage")
    assert [t for t, _, red in said] == ["Cell log refused", "Cell log refused"]
    assert "header lines lack" in said[0][1] and "not an MCAP file" in said[1][1]
    assert f.summary.content == before and f.log is None
