"""The Run folder's scenario files carry the page's Method: a download names the method the page
runs (every method in Compare), a loaded file's one method or all of them set the Method, and
another set of methods leaves it and says so (a real viser server, no page)."""

from __future__ import annotations

import threading
import tomllib
from collections.abc import Iterator
from typing import Any

import pytest
import viser

from twin.control.registry import METHODS
from twin.model.cell import nominal_cell
from twin.web.panel.context import PanelContext
from twin.web.panel.scenario_files import ScenarioFiles, page_method
from twin.web.scene import CellScene
from twin.web.session import COMPARE, Settings
from twin.web.upload_guard import UploadGuard


class _Session:
    def __init__(self) -> None:
        self.settings = Settings()
        self.lock = threading.Lock()
        self.latest = type("Latest", (), {"planned": None})()
        self.posted: list[Any] = []

    def post(self, cmd: Any) -> None:
        self.posted.append(cmd)


class _Client:
    def __init__(self) -> None:
        self.files: dict[str, bytes] = {}

    def send_file_download(self, name: str, data: bytes, save_immediately: bool = False) -> None:
        self.files[name] = data


class _Event:
    def __init__(self, client: Any = None) -> None:
        self.client = client


@pytest.fixture
def files(
    server: viser.ViserServer,
) -> Iterator[tuple[ScenarioFiles, _Session, list[str]]]:
    cell = nominal_cell()
    ctx = PanelContext(server, cell, CellScene(server, cell, None))
    s = _Session()
    ctx.session = s  # type: ignore[assignment]
    said: list[str] = []
    ctx.notify = lambda client, title, body, error=False, max_len=300: said.append(  # type: ignore[method-assign]
        f"{title}: {body}"
    )
    f = ScenarioFiles(ctx, server.gui)
    f.bind(s, UploadGuard(server), lambda sc: None)  # type: ignore[arg-type]
    yield f, s, said


def _load(f: ScenarioFiles, text: str) -> None:
    f.load._impl.value = viser.UploadedFile("mine.toml", text.encode())
    for cb in f.load._impl.update_cb:
        cb(_Event())


def _download(f: ScenarioFiles) -> dict[str, Any]:
    client = _Client()
    for cb in f.save._impl.update_cb:
        cb(_Event(client))
    return tomllib.loads(client.files["scenario.toml"].decode())


def test_the_page_method_of_a_scenario_s_methods() -> None:
    """One method is that method, all of them Compare, another set none."""
    assert page_method(("nonc",)) == "nonc"
    assert page_method(tuple(reversed(METHODS))) == COMPARE
    assert page_method(("pblf", "nonc")) is None


def test_a_download_names_the_method_the_page_runs(
    files: tuple[ScenarioFiles, _Session, list[str]],
) -> None:
    """PBLF on the page: methods = ["pblf"] (it said all four); Compare: all four."""
    f, s, _ = files
    assert _download(f)["methods"] == ["pblf"]
    s.settings.method = COMPARE
    assert _download(f)["methods"] == list(METHODS)


def test_a_loaded_file_s_methods_set_the_method_or_say_why_not(
    files: tuple[ScenarioFiles, _Session, list[str]],
) -> None:
    """methods = ["nonc"] makes the Method Non-C and the notice says so; two methods leave it
    as it was and the notice names them; all four make it Compare."""
    f, s, said = files
    _load(f, 'schema = 1\nmethods = ["nonc"]\n')
    assert s.settings.method == "nonc", said
    assert "every folder shows it, the Method too (Non-C)" in said[-1]
    _load(f, 'schema = 1\nmethods = ["pblf", "sots"]\n')
    assert s.settings.method == "nonc"
    assert "neither one method nor all of them" in said[-1] and "stays Non-C" in said[-1]
    _load(f, f"schema = 1\nmethods = {list(METHODS)!r}\n".replace("'", '"'))
    assert s.settings.method == COMPARE
