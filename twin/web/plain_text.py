"""Show user-supplied text literally in the viser GUI: one module for every place that does.

Why this exists
---------------
The app shows text it does not control (uploaded file names, error messages that quote a file,
...) in ``server.gui.add_markdown(...)`` elements. viser 1.1.1's client renders markdown with
``react-markdown`` + ``remark-gfm`` and the plugin ``rehypeRawDom``
(``viser/client/src/Markdown.tsx``, ``viser/client/src/rehypeRawDom.ts``), which re-parses the
tree with the browser's ``DOMParser`` and renders **raw HTML without sanitisation** -- the
source says so. A file legally named
``<iframe srcdoc="&lt;script&gt;parent.__x=1&lt;&#47;script&gt;">.csv`` therefore becomes an
iframe whose script runs in every connected page. Markdown syntax in a name (``**x**``,
``[a](javascript:...)``, ``# x``, ``www.x.y`` autolinks, a newline) changes what is shown too.
On the server, ``viser._gui_handles._parse_markdown`` also rewrites every ``![alt](path)`` in
markdown content into a data URL by *reading the image file at path*, so an unescaped name
can make the server read a local file into the page.

Notifications are different: ``viser/client/src/MessageHandler.tsx`` passes
``NotificationShowMessage.props.title`` and ``.body`` as plain strings to Mantine's
``notifications.show({title, message})``, which renders them as React text children, i.e. as
plain text (React escapes it). Markdown escaping there would show the backslashes, so
notifications need only :func:`one_line`.

The two functions
-----------------
* :func:`one_line` -- what the user sees: control characters, line and paragraph separators and
  bidirectional-override characters are replaced by visible symbols (C0 controls by their
  Unicode "control picture", e.g. a newline by U+240A, everything else by U+FFFD), so the text
  stays one line and cannot spoof its own display; optionally cut to ``max_len`` characters
  ending in an ellipsis. Use it for text shown as plain text (notification titles and bodies).
* :func:`plain` -- ``one_line`` and then escaped for viser markdown, so the rendered text is
  exactly ``one_line(text)``: ``& < > " '`` become HTML character references and every other
  ASCII punctuation character is backslash-escaped (CommonMark lets any ASCII punctuation be
  escaped and shows it literally), which disarms emphasis, links, images, code, headings,
  lists, tables, strikethrough, block quotes and entities. A leading or trailing space
  becomes ``&#32;`` so the text cannot start an indented code block or end in a hard line
  break. Escaping does not stop GFM *autolink literals* (``www.x.y``, ``http://x.y``,
  ``a@x.y``): ``mdast-util-gfm-autolink-literal`` finds them with a regular expression in the
  parsed text nodes, after escapes are resolved. So before a ``.`` that follows ``www``, a ``:``
  that follows ``http``/``https`` and an ``@`` that follows anything, ``plain`` inserts
  :data:`AUTOLINK_BREAK`, an empty HTML comment: it splits the text node (no match can span
  it) and renders as nothing (no DOM element, no text). It is the only ``<`` ``plain`` ever
  emits, and never at the start of the output (where ``<!--`` would open an HTML block).
  Use it for text inside ``add_markdown`` content (ordinary inline text, not inside a code
  span, a link destination or raw HTML).

``plain`` is deliberately **not idempotent**: escaping an escaped string escapes the backslashes
and ampersands again, so ``plain(plain(x))`` would *display* ``plain(x)``. Apply it once, at the
point where user text is put into markdown. ``one_line`` is idempotent.

Runs of spaces are kept in the markdown text (the DOM's ``textContent`` equals the name) but,
as for any HTML text, the browser displays a run of spaces as one.
"""

from __future__ import annotations

__all__ = ["AUTOLINK_BREAK", "ELLIPSIS", "one_line", "plain"]

ELLIPSIS = "\u2026"
#: An empty HTML comment: splits a text node without adding any DOM node or visible text.
AUTOLINK_BREAK = "<!-- -->"

# Characters that would break the one-line display or spoof it (bidi embeddings/overrides/
# isolates and marks), besides the C0/C1 controls handled by code point below.
_SPOOFING = frozenset(
    "\u061c\u200e\u200f\u2028\u2029\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069"
)
_HTML = {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}
_ASCII_PUNCTUATION = frozenset("!\"#$%&'()*+,-./:;<=>?@[\\]^_`{|}~")


def _visible(char: str) -> str:
    """``char`` itself, or a visible single-character stand-in for a control/spoofing one."""
    code = ord(char)
    if code < 0x20:
        return chr(0x2400 + code)  # control pictures: U+2400 NUL ... U+241F, newline -> U+240A
    if code == 0x7F:
        return "\u2421"  # SYMBOL FOR DELETE
    if 0x80 <= code < 0xA0 or char in _SPOOFING:
        return "\ufffd"
    return char


def one_line(text: str, max_len: int | None = None) -> str:
    """``text`` as one visible line, control characters shown as symbols, cut to ``max_len``.

    Correct as it is for viser notifications (rendered as plain text); wrap it in
    :func:`plain` for markdown. ``max_len`` counts characters, ellipsis included.
    """
    if max_len is not None and max_len < 1:
        raise ValueError(f"max_len must be at least 1, got {max_len}")
    shown = "".join(_visible(c) for c in text)
    if max_len is not None and len(shown) > max_len:
        shown = shown[: max_len - 1] + ELLIPSIS
    return shown


def _needs_break(shown: str, index: int) -> bool:
    """Whether a GFM autolink literal could start at ``shown[index]`` (see module docstring)."""
    char = shown[index]
    before = shown[max(0, index - 5) : index].lower()
    if char == "@":
        return index > 0
    if char == ".":
        return before.endswith("www")
    if char == ":":
        return before.endswith(("http", "https"))
    return False


def _escape_markdown_char(shown: str, index: int) -> str:
    char = shown[index]
    prefix = AUTOLINK_BREAK if _needs_break(shown, index) else ""
    if char in _HTML:
        return prefix + _HTML[char]
    if char in _ASCII_PUNCTUATION:
        return prefix + "\\" + char
    if char == " " and (index == 0 or index == len(shown) - 1):
        return "&#32;"
    return char


def plain(text: str, max_len: int | None = None) -> str:
    """Markdown that viser renders as exactly ``one_line(text, max_len)``, as text, never markup.

    For user-supplied text inside ``server.gui.add_markdown`` content. Not idempotent: apply
    once. ``max_len`` limits the displayed characters (ellipsis included), not the markup.
    """
    shown = one_line(text, max_len)
    return "".join(_escape_markdown_char(shown, i) for i in range(len(shown)))
