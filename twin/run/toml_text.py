"""Files the user writes in TOML (scenario, study and tuning files): reading them, and saying
where in them a problem is.

``FileSpot`` builds the messages that point into such a file (file, line, key); ``toml_problem``
gives tomllib's message a line and column where it has none (an error at the end of the
document: where the unclosed list, table or string began) and the fix where it is plain.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any, NoReturn

from twin.files import NotTextError, UntrustedFileError, read_text
from twin.model.errors import TwinError, line_column, overlong_number

__all__ = ["FileSpot", "line_of", "toml_problem", "read_toml_text", "parse_toml", "TOML_CAP_BYTES"]

TOML_CAP_BYTES = 1_000_000
"""The largest scenario, study or tuning file read [bytes]."""


def line_of(text: str, table: str | None, key: str) -> int | None:
    """The line (from 1) where ``key`` is set inside ``[table]`` (None: the top level)."""
    current: str | None = None
    pattern = re.compile(rf"^\s*[\"']?{re.escape(key)}[\"']?\s*=")
    full = key if table is None else f"{table}.{key}"
    as_table = None  # the line of a [table.key] header: the key written as a table of its own
    for i, line in enumerate(text.splitlines(), start=1):
        head = re.match(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$", line)
        if head:
            current = head.group(1).strip()
            if as_table is None and current.replace(" ", "") == full:
                as_table = i
            continue
        if current == table and pattern.match(line):
            return i
    return as_table


class FileSpot:
    """Builds messages that point into a TOML file the user wrote."""

    def __init__(self, path: Path, text: str, error: type[TwinError] = TwinError) -> None:
        """error: the exception ``fail`` raises (a study's ``StudyError``, say)."""
        self.path, self.text, self.error = path, text, error

    def fail(self, table: str | None, key: str | None, message: str) -> NoReturn:
        """Raise the error with the file, the line and key (or the table) in front."""
        raise self.error(self.message(table, key, message))

    def message(self, table: str | None, key: str | None, message: str) -> str:
        """``message`` with the file, the line and key (or the table) in front."""
        where = str(self.path)
        if key is not None:
            line = line_of(self.text, table, key)
            if line is None and table is None:
                line = line_of(self.text, key, key)
            full = key if table is None else f"{table}.{key}"
            where += f", line {line}, key {full}" if line else f", key {full}"
        elif table is not None:
            line = next(
                (
                    i
                    for i, s in enumerate(self.text.splitlines(), 1)
                    if re.match(rf"^\s*\[{re.escape(table)}\]", s)
                ),
                None,
            )
            where += f", line {line}, [{table}]" if line else f", [{table}]"
        return f"{where}: {message}"


_TOML_FIXES = {
    "Unclosed array": "close the list with ]",
    "Unclosed inline table": "close the inline table with }",
    "Unterminated string": "close the string with its quote",
}
"""A fix for the TOML errors whose cure is plain, by the start of tomllib's message."""


def _unclosed(text: str) -> tuple[int, int] | None:
    """(line, column), 1-based, where the construct open at the end of text began: the last
    unclosed [ or { of a value, or an unterminated string (comments and strings skipped)."""
    opened: list[tuple[int, str]] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "#":
            while i < n and text[i] != "\n":
                i += 1
            continue
        if c in "\"'":
            quote = c * 3 if text.startswith(c * 3, i) else c
            start, i = i, i + len(quote)
            while i < n and not text.startswith(quote, i):
                if quote == c and text[i] == "\n":
                    break  # a one-line string ends at its line (tomllib says so, with a line)
                i += 2 if (c == '"' and text[i] == "\\") else 1
            if i >= n:
                opened.append((start, quote))
                break
            i += len(quote)
            continue
        if c in "[{":
            opened.append((i, c))
        elif c in "]}" and opened:
            opened.pop()
        i += 1
    if not opened:
        return None
    return line_column(text, opened[-1][0])


def toml_problem(message: str, text: str) -> str:
    """tomllib's message for text, with a line and column where it gives none (an error at the
    end of the document: where the unclosed list, table or string began) and the fix where it is
    plain."""
    fix = next((f for k, f in _TOML_FIXES.items() if message.startswith(k)), "fix the file there")
    if "(at end of document)" in message:
        where = _unclosed(text)
        if where is not None:
            what = message.replace(" (at end of document)", "")
            return (
                f"{what}: the file ends inside what opens at line {where[0]}, column {where[1]}; "
                f"{fix}"
            )
        lines = text.count("\n") + 1
        return f"{message.replace('(at end of document)', f'(at the end, line {lines})')}; {fix}"
    return f"{message}; {fix}"


def read_toml_text(path: str | Path, what: str, error: type[TwinError]) -> str:
    """A TOML file's text, read as an untrusted file (a regular file within
    ``TOML_CAP_BYTES``; ``error`` naming the file and ``what`` it was to be otherwise)."""
    p = Path(path)
    try:
        return read_text(p, TOML_CAP_BYTES)
    except NotTextError as e:
        raise error(f"{e}") from None
    except UntrustedFileError as e:
        raise error(f"{e} (a {what})") from None
    except OSError as e:
        raise error(f"{p}: cannot read the {what} ({e.strerror})") from None


def parse_toml(text: str, path: Path, what: str, error: type[TwinError]) -> dict[str, Any]:
    """tomllib's document of ``text``; ``error`` with the file, line, column and fix when it is
    not TOML."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not valid TOML: {toml_problem(str(e), text)}") from None
    except RecursionError:
        raise error(f"{path}: nested too deeply to be a {what}; fix the file") from None
    except ValueError:  # an integer too long to convert (not a TOMLDecodeError)
        raise error(f"{path}, {overlong_number(text)}; fix the file") from None
