"""Generated sections inside hand-written pages: a block between two HTML comments that a script
rewrites, leaving the rest of the page as it is.

A section reads::

    <!-- begin NAME: written by COMMAND, do not edit by hand -->
    ...
    <!-- end NAME -->

Markdown shows neither comment, on GitHub or in the site.
"""

from __future__ import annotations

import re

__all__ = ["begin_line", "section", "with_section"]


def begin_line(name: str, command: str) -> str:
    """The comment that opens section ``name``, naming the command that writes it."""
    return f"<!-- begin {name}: written by {command}, do not edit by hand -->"


def _pattern(name: str) -> re.Pattern[str]:
    return re.compile(
        rf"^<!-- begin {re.escape(name)}:[^\n]*-->\n(.*?)^<!-- end {re.escape(name)} -->$",
        flags=re.S | re.M,
    )


def section(text: str, name: str) -> str:
    """The body of section ``name`` in text (``KeyError`` when it has none)."""
    m = _pattern(name).search(text)
    if m is None:
        raise KeyError(f"no section {name!r} (a '<!-- begin {name}: ... -->' line)")
    return m.group(1)


def with_section(text: str, name: str, command: str, body: str) -> str:
    """text with section ``name``'s body replaced by body (``KeyError`` when it has none)."""
    section(text, name)
    block = f"{begin_line(name, command)}\n{body.rstrip()}\n<!-- end {name} -->"
    return _pattern(name).sub(lambda _: block, text, count=1)
