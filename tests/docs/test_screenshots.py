"""docs/first_screen.png is as new as the page it shows: the texts python -m
docs.take_screenshots recorded beside it (docs/screenshots.json) are the ones the page would show
now. Cheap: no browser, no server; the panel is built only as far as its intro."""

from __future__ import annotations

import json
import re
from types import SimpleNamespace
from typing import Any

from docs.take_screenshots import FINGERPRINT
from twin.web.panel import Panel
from twin.web.panel.run_folder import methods_line
from twin.web.session import page_scenario


class _IntroWrittenError(Exception):
    """Raised by the stand-in GUI once the panel has written its intro."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.text = text


class _FirstMarkdown:
    """A GUI that takes the panel's first markdown (its intro) and stops the panel there."""

    def add_markdown(self, content: str, *_: Any, **__: Any) -> None:
        raise _IntroWrittenError(content)


def _visitor_intro() -> str:
    """The intro of a visitor's page (its own twin, as app.py serve gives each page)."""
    host = SimpleNamespace(gui=_FirstMarkdown(), own_page=True, shared_scene=False)
    try:
        Panel(host, None, None, page_scenario())  # type: ignore[arg-type]
    except _IntroWrittenError as intro:
        return intro.text
    raise AssertionError("the panel wrote no markdown")


def _shown(markdown: str) -> str:
    """A markdown text as the page shows it: no bold marks, spaces collapsed."""
    return re.sub(r"\s+", " ", markdown.replace("**", "")).strip()


def test_the_first_screen_s_picture_shows_the_page_s_texts_of_now() -> None:
    """docs/screenshots.json, written with docs/first_screen.png, holds the intro and the methods
    line a visitor's page shows now (else: run python -m docs.take_screenshots)."""
    taken = json.loads(FINGERPRINT.read_text(encoding="utf-8"))["first_screen.png"]
    now = {"intro": _shown(_visitor_intro()), "methods": _shown(methods_line())}
    assert {k: _shown(v) for k, v in taken.items()} == now, (
        "docs/first_screen.png is older than the page: run python -m docs.take_screenshots"
    )
