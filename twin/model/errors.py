"""Domain exceptions: one base class, one subclass per kind of problem; and ``shown``.

Every message says what is wrong, where (leg, joint, file, line, field, option) and how to fix it.
The faces (command line, web twin) catch ``TwinError`` and show its message; anything else is a
bug. Values quoted in messages go through ``shown``, which cuts them to a few dozen characters,
so a file cell of a million digits cannot become a million-character message.
"""

from __future__ import annotations

import re
import sys

__all__ = [
    "TwinError",
    "CellConfigError",
    "KinematicsError",
    "WorkspaceError",
    "SingularityError",
    "JointLimitError",
    "PlantError",
    "MeshError",
    "RangeError",
    "ScenarioError",
    "CourseError",
    "shown",
    "shown_path",
    "overlong_number",
    "line_column",
]


def _escaped(text: str) -> str:
    """Backslashes and line breaks written out, so a message stays one line."""
    return text.replace("\\", "\\\\").replace("\n", "\\n").replace("\r", "\\r")


def shown(value: object, max_len: int = 40) -> str:
    """A value for a message: numbers as Python writes them, text in quotes with its line breaks
    escaped; at most max_len characters in all (cut with '...')."""
    if isinstance(value, str):
        body = _escaped(value)
        if len(body) > max_len - 2:
            body = body[: max_len - 5] + "..."
        return f"'{body}'"
    text = repr(value).replace("\n", "\\n")
    return text if len(text) <= max_len else text[: max_len - 3] + "..."


def shown_path(path: object, max_len: int = 80) -> str:
    """A file path for a message, in quotes as ``shown`` writes text; a long one loses its start
    ('...' first), never its file name."""
    body = _escaped(str(path))
    if len(body) > max_len - 2:
        body = "..." + body[-(max_len - 5) :]
    return f"'{body}'"


def line_column(text: str, pos: int) -> tuple[int, int]:
    """The 1-based line and column of offset pos in text (for a message about a file)."""
    return text.count("\n", 0, pos) + 1, pos - text.rfind("\n", 0, pos)


def overlong_number(text: str) -> str:
    """Where the first integer too long for Python to read is in a text file (the JSON and TOML
    readers raise a bare ValueError on one, with no position): 'line L, column C: a number of N
    digits, ...'. No accepted value comes near such a number."""
    limit = sys.get_int_max_str_digits() or 4300
    m = re.search(rf"\d{{{limit + 1},}}", text)
    where = ""
    if m is not None:
        line, column = line_column(text, m.start())
        where = f"line {line}, column {column}: "
    digits = f"{len(m.group())} digits" if m is not None else f"over {limit} digits"
    return f"{where}a number of {digits}, more than can be read and far outside any range"


class TwinError(Exception):
    """Base of every error the twin raises on purpose (bad input, unreachable request)."""


class CellConfigError(TwinError, ValueError):
    """A cell description (geometry, limits, sensor) is invalid; the message names the field."""


class KinematicsError(TwinError):
    """A kinematic request has no valid answer."""


class WorkspaceError(KinematicsError):
    """The requested pose is outside a robot's workspace (the message names the leg or joint)."""


class SingularityError(KinematicsError):
    """The request sits at or too near a singular configuration."""


class JointLimitError(KinematicsError):
    """A joint would leave its position range (the message names the joint and the limit)."""


class PlantError(TwinError):
    """The plant was asked something it cannot do (unknown joint, wrong array shape)."""


class MeshError(TwinError, ValueError):
    """A mesh is empty, degenerate, non-finite, absurdly sized or too large."""


class ScenarioError(TwinError, ValueError):
    """A scenario setting is wrong. ``field`` names it, so a face can say which option or control."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field
        """The scenario field (or gain) at fault, e.g. ``arm_error_mm`` or ``k_s1``."""


class RangeError(ScenarioError):
    """A number lies outside its documented range (``twin.model.ranges.NumberRange``).

    The parts are kept apart so that a face can name the setting its own way (an option, a
    field of the page): ``f"{option} must be {e.range_text}, got {e.value_text}"``.
    """

    def __init__(self, field: str, range_text: str, value_text: str) -> None:
        super().__init__(field, f"{field} must be {range_text}, got {value_text}")
        self.range_text = range_text
        """The accepted range as users read it ('in [0, 5] mm')."""
        self.value_text = value_text
        """The value given, cut to a few dozen characters."""


class CourseError(TwinError):
    """A course cannot be run in this cell (for example the arm cannot reach its start)."""
