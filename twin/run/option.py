"""One option of a scenario: what it is, how it is written and how its values are read.

``Option`` describes a setting once (name, label, unit, range, step, help, group; how it reads and
sets a ``Scenario``); ``twin.run.options`` holds the table of them. ``Option.parse`` turns a value
as it arrives (text from a command line, a TOML value from a file, a number from a page field)
into the option's value, or raises a ``ScenarioError`` whose ``field`` is the option's name and
whose message starts with it, so that each face can put its own spelling in front.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from twin.model.errors import RangeError, ScenarioError, shown
from twin.model.ranges import NumberRange, finite_number
from twin.run.scenario import Scenario

__all__ = ["Option", "GROUPS", "KINDS", "Putter", "TABLE_VALUED", "what"]

GROUPS = {
    "course": "Course and mandrel",
    "errors": "Injected errors",
    "tow": "Tow and ply",
    "timing": "Timing",
    "run": "Run",
}
"""Group key -> what it holds (the page's folder of the same name)."""

KINDS = ("number", "integer", "choice", "name", "numbers", "names", "flag")
"""What an option's value is: a number, a whole number, one of named choices, a name or path,
a list of numbers (a vector), a list of names, or on/off."""

Putter = Callable[[Scenario, Any, Mapping[str, Any]], Scenario]
"""put(scenario, value, given): the scenario with the option set; given: every value of the same
application (an option whose meaning depends on another's presence reads it)."""


@dataclass(frozen=True)
class Option:
    """One setting of a scenario, as every face shows it."""

    name: str
    """Key in scenario, study and tuning files; ``--name`` with dashes on the command line."""
    label: str
    """What it is, for page fields, plot axes and messages ('Measurement latency')."""
    help: str
    """One sentence on what it does (the command line's help, the page's hint)."""
    group: str
    """A key of ``GROUPS``."""
    kind: str
    """A member of ``KINDS``."""
    get: Callable[[Scenario], Any]
    """Its value in a scenario (what scenario.toml and summary.json write)."""
    put: Putter
    """The scenario with it set."""
    unit: str = ""
    """SI-style unit of the value ('ms', 'mm', 'mm/s'; '' for none)."""
    range: NumberRange | None = None
    """Accepted values of a number (each part's, for a vector, is in ``parts``)."""
    multiple_of: float | None = None
    """Values must be whole multiples of this (delays: the 10 ms physics step)."""
    multiple_is: str = ""
    """What that step is, for messages ('physics step')."""
    step: float | None = None
    """The increment of its page field (``multiple_of`` when that is set)."""
    choices: Callable[[], Sequence[str]] | None = None
    """Accepted names, for a choice (and the built-in ones of a name)."""
    metavar: str = ""
    """How the command line's help writes its value."""
    parts: tuple[tuple[str, NumberRange], ...] = ()
    """A vector's components and their ranges, in order (a calibration error's dx ... rz)."""
    page: bool = False
    """It has a field in its group's folder of the page."""
    saved: bool = True
    """scenario.toml and summary.json carry it (False for an option that only changes a figure
    another option carries whole, e.g. ``latency_ms`` inside ``timing``)."""
    report: Callable[[Scenario], Any] | None = None
    """Its value in summary.json when that differs from ``get`` (None: ``get``'s)."""
    field: str = ""
    """The Scenario field it sets (dotted into a part: ``tow.tow_width_mm``), so an error a
    scenario raises about that field is said as this option's."""
    zero_means: str = ""
    """A page field shows an unset value as 0 with this meaning ('the whole course'); 0 typed
    there unsets it."""
    page_unset: float | None = None
    """What a page field shows while the scenario sets none (the course's own speed, say)."""
    part_steps: tuple[float, ...] = ()
    """The page's increments of a vector's parts, in order."""

    @property
    def flag(self) -> str:
        """Its command-line spelling."""
        return "--" + self.name.replace("_", "-")

    @property
    def shown_label(self) -> str:
        """Label with its unit, as a page field or plot axis shows it ('Latency [ms]')."""
        return f"{self.label} [{self.unit or '-'}]"

    @property
    def increment(self) -> float:
        """The page field's step."""
        return self.step or self.multiple_of or (1.0 if self.kind == "integer" else 0.01)

    def range_text(self) -> str:
        """Its accepted values in words ('in [0, 600] ms, a multiple of 10 ms')."""
        if self.parts:
            by_range: dict[str, list[str]] = {}
            for name, rng in self.parts:
                by_range.setdefault(rng.text(), []).append(name)
            return "; ".join(f"{', '.join(n)} {t}" for t, n in by_range.items())
        if self.choices is not None and self.kind == "choice":
            return "one of " + ", ".join(self.choices())
        if self.range is None:
            return ""
        text = self.range.text()
        if self.multiple_of and self.kind != "integer":
            text += f", a multiple of {self.multiple_of:g} {self.unit}".rstrip()
            text += f" (the {self.multiple_is})" if self.multiple_is else ""
        return text

    def parse(self, raw: Any) -> Any:
        """The option's value from text, a TOML value or a number; ``ScenarioError`` (field:
        this option's name, message starting with it) when it is not one."""
        return _PARSERS[self.kind](self, raw)

    def fail(self, message: str) -> ScenarioError:
        """An error about this option: ``'{name} {message}'``."""
        return ScenarioError(self.name, f"{self.name} {message}")


# ---------------------------------------------------------------------------- parsing values
def _as_typed(raw: Any) -> str:
    """A value for a message as the user typed it: a number's text bare, other text quoted."""
    if isinstance(raw, str):
        try:
            float(raw)
        except ValueError:
            return shown(raw)
        return shown(raw.strip())[1:-1]
    return shown(raw)


def _number(opt: Option, raw: Any) -> float:
    if isinstance(raw, str):
        try:
            value: Any = float(raw.strip())
        except ValueError:
            raise opt.fail(f"takes a number, got {shown(raw)}") from None
    elif isinstance(raw, bool) or not isinstance(raw, int | float):
        raise opt.fail(f"takes a number, got {what(raw)}")
    else:
        value = raw
    if not finite_number(value):
        raise RangeError(opt.name, opt.range.text() if opt.range else "finite", _as_typed(raw))
    v = float(value)
    if opt.range is not None and not opt.range.contains(v):
        raise RangeError(opt.name, opt.range.text(), _as_typed(raw))
    if opt.multiple_of and abs(v / opt.multiple_of - round(v / opt.multiple_of)) > 1e-9:
        step = " ".join(w for w in ("the", f"{opt.multiple_of:g}", opt.unit, opt.multiple_is) if w)
        raise opt.fail(f"must be a multiple of {step}, got {v:g}")
    return v


def _integer(opt: Option, raw: Any) -> int:
    if isinstance(raw, str):
        text = raw.strip()
        if not re.fullmatch(r"[+-]?\d{1,30}", text):
            raise opt.fail(f"takes a whole number, got {shown(raw)}")
        raw = int(text)
    elif isinstance(raw, float) and finite_number(raw) and raw.is_integer():
        raw = int(raw)
    elif isinstance(raw, bool) or not isinstance(raw, int):
        raise opt.fail(f"takes a whole number, got {what(raw)}")
    if opt.range is not None and not opt.range.contains(raw):
        raise RangeError(opt.name, opt.range.text(), _as_typed(raw))
    return int(raw)


def _choice(opt: Option, raw: Any) -> Any:
    assert opt.choices is not None
    if isinstance(raw, dict) and opt.name in TABLE_VALUED:
        return raw
    names = tuple(opt.choices())
    if not isinstance(raw, str) or raw.strip() not in names:
        got = shown(raw) if isinstance(raw, str) else what(raw)
        raise opt.fail(f"must be one of {', '.join(names)}, got {got}")
    return raw.strip()


def _name(opt: Option, raw: Any) -> Any:
    if isinstance(raw, dict) and opt.name in TABLE_VALUED:
        return raw
    if not isinstance(raw, str) or not raw.strip():
        raise opt.fail(f"takes a name or a file path, got {what(raw)}")
    return raw.strip()


def _numbers(opt: Option, raw: Any) -> tuple[float, ...]:
    if isinstance(raw, str):
        items: list[Any] = [s.strip() for s in raw.split(",")]
    elif isinstance(raw, list | tuple):
        items = list(raw)
    else:
        raise opt.fail(f"takes numbers separated by commas, got {what(raw)}")
    counts = sorted({3, len(opt.parts)})
    if len(items) not in counts:
        names = [n for n, _ in opt.parts]
        raise opt.fail(
            f"takes {' or '.join(map(str, counts))} numbers ({', '.join(names[:3])} in "
            f"{opt.parts[0][1].unit}, then {', '.join(names[3:])} in {opt.parts[-1][1].unit}), "
            f"got {len(items)}: {shown(raw)}"
        )
    out = []
    for i, (item, (part, rng)) in enumerate(zip(items, opt.parts, strict=False), start=1):
        try:
            v = float(item) if isinstance(item, str) else item
        except ValueError:
            raise ScenarioError(
                opt.name, f"{opt.name}: value {i} ({shown(item)}) is not a number"
            ) from None
        if isinstance(v, bool) or not finite_number(v) or not rng.contains(v):
            raise RangeError(part, rng.text(), _as_typed(item))
        out.append(float(v))
    return tuple(out + [0.0] * (len(opt.parts) - len(out)))


def _names(opt: Option, raw: Any) -> tuple[str, ...]:
    if isinstance(raw, str):
        items = [s.strip() for s in raw.split(",") if s.strip()]
    elif isinstance(raw, list | tuple) and all(isinstance(s, str) for s in raw):
        items = [s.strip() for s in raw]
    else:
        raise opt.fail(f"takes names separated by commas, got {what(raw)}")
    if not items:
        raise opt.fail("takes at least one name")
    if opt.choices is not None:
        known = tuple(opt.choices())
        for s in items:
            if s not in known:
                raise opt.fail(f"has an unknown name {shown(s)}; choose from {', '.join(known)}")
    return tuple(items)


def _flag(opt: Option, raw: Any) -> bool:
    if isinstance(raw, bool):
        return raw
    if isinstance(raw, str) and raw.strip().lower() in ("true", "false", "1", "0", "yes", "no"):
        return raw.strip().lower() in ("true", "1", "yes")
    raise opt.fail(f"is true or false, got {what(raw)}")


def what(raw: Any) -> str:
    """A value for a message, as a file writes it (true, [1, 2]) rather than Python."""
    if isinstance(raw, bool):
        return "true" if raw else "false"
    if isinstance(raw, str):
        return shown(raw)
    if isinstance(raw, list | tuple | dict) or hasattr(raw, "isoformat"):
        kind = (
            "a table"
            if isinstance(raw, dict)
            else "a date"
            if hasattr(raw, "isoformat")
            else "a list"
        )
        return f"{kind} ({shown(raw)})"
    return shown(raw)


_PARSERS: dict[str, Callable[[Option, Any], Any]] = {
    "number": _number,
    "integer": _integer,
    "choice": _choice,
    "name": _name,
    "numbers": _numbers,
    "names": _names,
    "flag": _flag,
}
TABLE_VALUED = frozenset({"gains", "timing"})
"""Options a file may give as a table of their parts (scenario.toml writes them so when they are
not a named preset or profile)."""
