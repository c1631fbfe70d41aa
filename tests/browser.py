"""Helpers for the browser tests: a real app.py server in a subprocess and Debian's Chromium.

The fixtures built on them (one Chromium and one app.py per test file, pages closed after each
test) are in tests/web/conftest.py."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from twin.web.session import BUG_LOG_MARK

ROOT = Path(__file__).resolve().parents[1]
SCREENSHOTS = ROOT / "tests" / "screenshots"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]


LIVE = re.compile(r"^status: (ready|paused|finished|running)")
"""The app's status line once the page is connected and the twin is not busy planning."""


def launch_chromium(playwright: Any) -> Any:
    """Debian's Chromium, headless, launched by a started Playwright (skipped when absent)."""
    require_chromium()
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, timeout=60_000)


def page_at(
    browser: Any,
    url: str,
    viewport: dict[str, int] | None = None,
    ready: str | re.Pattern[str] | None = LIVE,
    timeout: float = 120_000,
) -> Any:
    """A new page of ``browser`` (in a context of its own) at ``url``, returned once a text
    matching ``ready`` shows (a regex, or a substring; None: at once after loading); ``viewport``
    None is Playwright's 1280 x 720."""
    page = browser.new_page(viewport=viewport)
    try:
        page.goto(url)
        if ready is not None:
            page.get_by_text(ready).first.wait_for(timeout=timeout)
    except BaseException:
        page.close()
        raise
    return page


def upload_input(page: Any, label: str) -> Any:
    """The file input of the page's upload button whose label starts with ``label`` (the inputs'
    order changes whenever a folder gains an upload button; their labels do not)."""
    inputs = page.locator("input[type=file]")
    for i in range(inputs.count()):
        if inputs.nth(i).evaluate("e => e.parentElement.innerText").startswith(label):
            return inputs.nth(i)
    raise AssertionError(f"no upload button {label!r} on the page")


def require_chromium() -> None:
    """Skip (or, under CI, fail) when Debian's Chromium is not installed."""
    if not Path(CHROMIUM).exists():
        msg = "Debian's chromium is not installed (apt-get install chromium); .ci/run installs it"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)


@contextmanager
def app_server(*args: str, timeout_s: float = 60.0) -> Iterator[tuple[str, subprocess.Popen[str]]]:
    """Start ``app.py --port 0`` and yield its URL once it prints the serving line."""
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "app.py"), "--port", "0", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    url = None
    lines: list[str] = []
    deadline = time.monotonic() + timeout_s
    assert proc.stdout is not None
    try:
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            m = re.search(r"AFP twin serving at (http://\S+)", line)
            if m:
                url = m.group(1)
                break
        assert url, "app.py did not start:\n" + "".join(lines)
        yield url, proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    # Reached only when the test passed: a failure of the twin's own on the way (a scene or panel
    # update, a planning job; the page went on without it) fails the test all the same.
    rest = proc.stdout.read() if proc.stdout is not None else ""
    assert BUG_LOG_MARK not in rest, "the twin logged a failure of its own:\n" + rest[-4000:]


def apply_course_length(page: Any, seconds: float) -> None:
    """Cut every course after ``seconds`` (0: the whole course) with the page's Course length
    field; the Course and mandrel folder must be open."""
    field = page.get_by_label(re.compile(r"^Course length \[s\]")).first
    try:
        same = float(field.input_value()) == seconds  # then no label to wait for
    except ValueError:
        same = False
    field.fill(f"{seconds:g}")
    field.press("Tab")
    if not same:  # the label settles first, so that the click lands on the button
        page.get_by_role(
            "button", name=re.compile(r"^Apply course length.*not applied yet")
        ).wait_for(timeout=10_000)
    page.get_by_role("button", name=re.compile(r"^Apply course length")).first.click()
    page.get_by_text("Course length applied").first.wait_for(timeout=10_000)


READY = r"ready(?: \([^)]*\))?: "
"""The status's 'ready: ', with or without the news of why the last run went ('ready (method
changed to PBLF-FF: the run was stopped, its plots and results cleared): ')."""


def wait_status(page: Any, pattern: str, timeout: float = 120_000) -> None:
    """Wait for the status line to start with pattern (a regex; a leading 'ready: ' also matches
    the status with news, ``READY``)."""
    if pattern.startswith("ready: "):
        pattern = READY + pattern[len("ready: ") :]
    page.get_by_text(re.compile(r"^status: " + pattern)).first.wait_for(timeout=timeout)


def choose(page: Any, label: str, option: str, tries: int = 4) -> None:
    """Pick ``option`` in the page's dropdown labelled ``label``. The dropdown is opened again
    when its list closes before the option shows (a server update re-rendering the panel at the
    moment of the click closes it)."""
    select = page.get_by_label(label, exact=True).first
    item = page.get_by_role("option", name=option, exact=True)
    for attempt in range(tries):
        select.scroll_into_view_if_needed()
        select.click()
        try:
            item.wait_for(state="visible", timeout=5_000)
            item.click(timeout=5_000)
            return
        except Exception:
            if attempt == tries - 1:
                raise
            page.keyboard.press("Escape")
            page.wait_for_timeout(300)


def open_folder(page: Any, folder: str) -> None:
    """Click the page's folder titled ``folder`` (opens it when closed, closes it when open)."""
    page.get_by_text(folder, exact=True).first.click()


def field(page: Any, label_start: str) -> Any:
    """The page's first input whose label starts with ``label_start``."""
    return page.get_by_label(re.compile("^" + re.escape(label_start))).first


def click_until(page: Any, button: Any, sign: Any, tries: int = 3, timeout: float = 10_000) -> None:
    """Click ``button`` until ``sign`` (a locator) shows: a click that lands while the panel is
    re-laid out by a server update (a label or a notice changing) can hit nothing. Only for a
    click whose sign shows at once when it was taken (a second click is harmless only then)."""
    for attempt in range(tries):
        button.click()
        try:
            sign.first.wait_for(timeout=timeout)
            return
        except Exception:
            if attempt == tries - 1:
                raise


_RECORD_JS = """([key, selector, prefix]) => {
  // Every text an element matching selector (and starting with prefix) shows, in order: an
  // element's text again only after it changed.
  const seen = new WeakMap();
  window[key] = [];
  const look = () => {
    for (const e of document.querySelectorAll(selector)) {
      const t = e.textContent;
      if (t.startsWith(prefix) && seen.get(e) !== t) { seen.set(e, t); window[key].push(t); }
    }
  };
  look();
  new MutationObserver(look).observe(
    document.body, {subtree: true, childList: true, characterData: true});
}"""


def watch_status(page: Any) -> None:
    """Record every status line the page shows from now on (``window.__statuses``), so that a
    test can wait for one that came and went between two of its looks."""
    page.evaluate(_RECORD_JS, ["__statuses", "p", "status: "])


def wait_planned(page: Any, timeout: float = 120_000) -> None:
    """Wait until the page, since ``watch_status``, showed 'planning' and then 'ready'."""
    page.wait_for_function(
        """() => {
          const s = window.__statuses || [];
          const i = s.findIndex(x => x.startsWith('status: planning'));
          return i >= 0 && s.slice(i).some(x => x.startsWith('status: ready'));
        }""",
        timeout=timeout,
    )


def wait_seen_status(page: Any, pattern: str, timeout: float = 20_000) -> None:
    """Wait until the page, since ``watch_status``, showed a status line matching ``pattern``
    (a JavaScript regular expression after 'status: '): one that may pass before a look."""
    page.wait_for_function(
        "p => (window.__statuses || []).some(s => new RegExp('^status: ' + p).test(s))",
        arg=pattern,
        timeout=timeout,
    )


def watch_notes(page: Any) -> None:
    """Record the text of every notification the page shows from now on (``window.__notes``): one
    that a course planned at once (kept from before) takes down again may never stay in view."""
    page.evaluate(_RECORD_JS, ["__notes", ".mantine-Notification-description", ""])


def wait_note(page: Any, pattern: str, timeout: float = 20_000) -> None:
    """Wait until the page, since ``watch_notes``, showed a notification matching ``pattern`` (a
    JavaScript regular expression)."""
    page.wait_for_function(
        "p => (window.__notes || []).some(t => new RegExp(p).test(t))", arg=pattern, timeout=timeout
    )
