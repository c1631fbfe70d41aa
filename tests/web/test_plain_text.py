"""User text shown literally in viser markdown and notifications: unit, property, browser."""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from typing import Any

import pytest
import viser
from hypothesis import example, given, settings
from hypothesis import strategies as st
from viser._gui_handles import _parse_markdown

from tests.browser import page_at
from twin.web.plain_text import AUTOLINK_BREAK, ELLIPSIS, one_line, plain

IFRAME = '<iframe srcdoc="&lt;script&gt;parent.__x=1&lt;&#47;script&gt;">.csv'
IMG = '<img src=x onerror="window.__x=1">'
NEWLINE = "line one\nline two <b>x</b>.csv"
#: The names the brief asks for; each also goes into a notification.
HOSTILE = [IFRAME, IMG, "<b>bold</b>", "[link](javascript:alert(1))", "**not bold**", NEWLINE]
#: More markdown and HTML syntax a file name can hold.
MORE = [
    "<script>window.__x=1</script>.csv",
    "# heading.csv",
    "- item.csv",
    "+ item.csv",
    "1. first.csv",
    "> quote.csv",
    "`code`.csv",
    "_a_ __b__ a_b_c.csv",
    "~~strike~~.csv",
    "| a | b |",
    "![x](x.png)",
    "&lt;b&gt;entity&lt;/b&gt; &amp; &#60;.csv",
    "back\\slash\\*.csv",
    "www.example.com.csv",
    "https://evil.example/x.csv",
    "mail@evil.example",
    "<!-- comment --> [ref]: /x 'y'",
    "tab\there\r\nand\x00nul\x7f.csv",
    "#ff0000 rgb(1, 2, 3)",
]
NAMES = HOSTILE + MORE
_PUNCT = r"""[!-/:-@\[-`{-~]"""
_TOKEN = re.compile(
    rf"\\{_PUNCT}|&(?:amp|lt|gt|quot|#39|#32);|{re.escape(AUTOLINK_BREAK)}|(?!{_PUNCT})[^\\]",
    re.DOTALL,
)
_ENTITIES = {"&amp;": "&", "&lt;": "<", "&gt;": ">", "&quot;": '"', "&#39;": "'", "&#32;": " "}


def _rendered(markdown: str) -> str:
    """The text CommonMark makes of ``plain``'s output: escapes and references resolved."""
    out = []
    for token in _TOKEN.findall(markdown):
        if token == AUTOLINK_BREAK:
            continue
        out.append(_ENTITIES.get(token, token[1:] if token.startswith("\\") else token))
    return "".join(out)


# ---------------------------------------------------------------- unit and property tests


def test_html_and_markdown_are_escaped() -> None:
    """HTML specials become references and markdown punctuation is backslash-escaped."""
    assert plain("<b>bold</b>") == "&lt;b&gt;bold&lt;\\/b&gt;"
    assert plain("**not bold**") == "\\*\\*not bold\\*\\*"
    assert plain("[a](javascript:x)") == "\\[a\\]\\(javascript\\:x\\)"
    assert plain('say "hi" it\'s') == "say &quot;hi&quot; it&#39;s"
    assert plain("report 2024.csv") == "report 2024\\.csv"


def test_autolink_literals_get_an_invisible_break() -> None:
    """www., http(s):// and @ get an empty comment that no autolink can span, never at the start."""
    assert plain("www.x.com") == f"www{AUTOLINK_BREAK}\\.x\\.com"
    assert plain("HTTPS://x.y") == f"HTTPS{AUTOLINK_BREAK}\\:\\/\\/x\\.y"
    assert plain("a@b.co") == f"a{AUTOLINK_BREAK}\\@b\\.co"
    assert plain("@home") == "\\@home"
    assert plain("time: 12:00") == "time\\: 12\\:00"


def test_edge_spaces_are_references() -> None:
    """A leading or trailing space becomes &#32; (no indented code block, no hard break)."""
    assert plain("    code") == "&#32;   code"
    assert plain("end  ") == "end &#32;"
    assert plain(" ") == "&#32;"
    assert plain("") == ""


def test_control_characters_and_newlines_become_visible_symbols() -> None:
    """Newlines, tabs, NUL, DEL, C1 and bidi overrides become visible symbols on one line."""
    assert (
        one_line("a\nb\r\nc\td\x00e\x7ff\x85g")
        == "a\u240ab\u240d\u240ac\u2409d\u2400e\u2421f\ufffdg"
    )
    assert one_line("invoice\u202efdp.exe") == "invoice\ufffdfdp.exe"
    assert one_line("a\u2028b\u2029c") == "a\ufffdb\ufffdc"
    assert one_line("ünïcødé 文件 🙂") == "ünïcødé 文件 🙂"


def test_max_len_cuts_with_an_ellipsis() -> None:
    """max_len limits the displayed characters, ellipsis included, before escaping."""
    assert one_line("abcdef", 4) == "abc" + ELLIPSIS
    assert one_line("abcd", 4) == "abcd"
    assert one_line("abcdef", 1) == ELLIPSIS
    assert plain("<<<<<<", 3) == "&lt;&lt;" + ELLIPSIS
    with pytest.raises(ValueError):
        one_line("abc", 0)


@settings(max_examples=500, deadline=None)
@given(st.text(), st.one_of(st.none(), st.integers(min_value=1, max_value=50)))
@example(IFRAME, None)
@example(NEWLINE, 10)
@example("x" + AUTOLINK_BREAK, None)
def test_plain_output_has_no_markup(text: str, max_len: int | None) -> None:
    """plain() output: no '<' but inert breaks, no control character, only escaped punctuation."""
    out = plain(text, max_len)
    assert "<" not in out.replace(AUTOLINK_BREAK, "")
    assert not out.startswith(AUTOLINK_BREAK)
    assert not any(ord(c) < 0x20 or 0x7F <= ord(c) < 0xA0 for c in out)
    assert "".join(_TOKEN.findall(out)) == out  # every ASCII punctuation is escaped or a reference
    assert "![" not in out  # viser's server-side image rewriting never triggers
    assert _parse_markdown(out, None) == out


@settings(max_examples=500, deadline=None)
@given(st.text(), st.one_of(st.none(), st.integers(min_value=1, max_value=50)))
def test_plain_renders_exactly_the_one_line_text(text: str, max_len: int | None) -> None:
    """Resolving plain()'s escapes and references gives back one_line(text) exactly."""
    assert _rendered(plain(text, max_len)) == one_line(text, max_len)


@settings(max_examples=300, deadline=None)
@given(st.text(), st.one_of(st.none(), st.integers(min_value=1, max_value=50)))
def test_one_line_is_idempotent_and_bounded(text: str, max_len: int | None) -> None:
    """one_line is idempotent, one line, within max_len, and the identity on ordinary text."""
    shown = one_line(text, max_len)
    assert one_line(shown, max_len) == shown
    assert "\n" not in shown and "\r" not in shown
    assert max_len is None or len(shown) <= max_len
    if max_len is None and all(c.isprintable() or c == " " for c in text):
        assert shown == text


@settings(max_examples=300, deadline=None)
@given(st.text())
def test_plain_is_not_idempotent(text: str) -> None:
    """plain(plain(x)) == plain(x) only when plain escaped nothing: apply it exactly once."""
    once = plain(text)
    assert (plain(once) == once) == (once == one_line(text))


# ---------------------------------------------------------------- a real browser


TRUSTED = "<em>trusted</em> file: "  # raw HTML from the app: forces viser's DOMParser pass
# Markdown elements whose text starts with "file: " or "trusted file: ", and their owners.
_COLLECT = """() => [...document.querySelectorAll('p')]
    .filter(p => p.textContent.startsWith('file: ') || p.textContent.startsWith('trusted file: '))
    .map(p => ({
        text: p.textContent,
        inner: p.innerText,
        tags: [...p.querySelectorAll('*')].map(e => e.tagName.toLowerCase()),
    }))"""
_NOTIFICATIONS = """() => [...document.querySelectorAll('.mantine-Notification-root')]
    .map(n => ({
        title: n.querySelector('.mantine-Notification-title')?.textContent ?? null,
        body: n.querySelector('.mantine-Notification-description')?.textContent ?? null,
        tags: [...n.querySelectorAll('.mantine-Notification-body *')]
            .map(e => e.tagName.toLowerCase()),
    }))"""


def _open(browser: Any, server: viser.ViserServer, marker: str) -> Any:
    url = f"http://127.0.0.1:{server.get_port()}/"
    return page_at(browser, url, {"width": 1200, "height": 900}, marker, 30_000)


@pytest.fixture(scope="module")
def hostile_page(chromium: Any) -> Iterator[Any]:
    """A page of a viser server showing every hostile name via plain()/one_line(); stopped after."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        for name in NAMES:
            server.gui.add_markdown("file: " + plain(name))
        server.gui.add_markdown(TRUSTED + plain(IFRAME))
        server.gui.add_markdown("all names shown")

        @server.on_client_connect
        def _(client: viser.ClientHandle) -> None:
            for name in HOSTILE:
                client.add_notification(one_line(name), "file: " + one_line(name))
            # Evidence for the notification rule: raw text stays text, markdown escapes show.
            client.add_notification("raw", "raw: " + IFRAME)
            client.add_notification("escaped", plain("**b**"))

        page = _open(chromium, server, "all names shown")
        try:
            page.wait_for_function(
                "() => document.querySelectorAll('.mantine-Notification-root').length >= 8",
                timeout=20_000,
            )
            time.sleep(1.0)  # an injected iframe's script runs within milliseconds (see below)
            yield page
        finally:
            page.close()
    finally:
        server.stop()


@pytest.mark.browser
def test_no_script_ran_and_no_element_came_from_the_names(hostile_page: Any) -> None:
    """With plain(), window.__x stays undefined and the names create no iframe/img/b/a element."""
    assert hostile_page.evaluate("() => typeof window.__x") == "undefined"
    assert (
        hostile_page.evaluate("() => document.querySelectorAll('iframe, img[src=x]').length") == 0
    )
    shown = hostile_page.evaluate(_COLLECT)
    assert len(shown) == len(NAMES) + 1
    for item in shown:
        allowed = ["em"] if item["text"].startswith("trusted") else []
        assert item["tags"] == allowed, item


@pytest.mark.browser
def test_markdown_shows_each_name_exactly(hostile_page: Any) -> None:
    """Each markdown element's text is 'file: ' + the name, control characters shown as symbols."""
    shown = hostile_page.evaluate(_COLLECT)
    expected = ["file: " + one_line(name) for name in NAMES] + ["trusted file: " + one_line(IFRAME)]
    assert sorted(item["text"] for item in shown) == sorted(expected)
    assert sorted(item["inner"] for item in shown) == sorted(expected)
    for name in NAMES:
        if "\n" not in name and "\t" not in name and "\x00" not in name:
            assert one_line(name) == name  # the user sees the real file name


@pytest.mark.browser
def test_notifications_show_each_name_exactly(hostile_page: Any) -> None:
    """Notifications render plain text: one_line(name) shows exactly, raw HTML stays text."""
    notes = [n for n in hostile_page.evaluate(_NOTIFICATIONS) if n["title"] is not None]
    by_title = {n["title"]: n for n in notes}
    for name in HOSTILE:
        note = by_title[one_line(name)]
        assert note["body"] == "file: " + one_line(name)
        assert note["tags"] == ["div", "div"], note  # title and description, nothing inside
    assert by_title["raw"]["body"] == "raw: " + IFRAME
    assert by_title["raw"]["tags"] == ["div", "div"]
    # Markdown escaping is wrong for notifications: its backslashes are displayed.
    assert by_title["escaped"]["body"] == "\\*\\*b\\*\\*"


@pytest.mark.browser
def test_without_plain_the_iframe_name_runs_its_script(chromium: Any) -> None:
    """Control: the iframe name put into markdown unescaped creates an iframe whose script runs."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        server.gui.add_markdown("file: " + IFRAME)
        server.gui.add_markdown("unescaped page")
        page = _open(chromium, server, "unescaped page")
        try:
            page.wait_for_function("() => window.__x === 1", timeout=20_000)
            assert page.evaluate("() => document.querySelectorAll('iframe').length") == 1
        finally:
            page.close()
    finally:
        server.stop()
