"""Scenario files: a run written down as TOML, and read back into the same run (design.md §12).

A scenario file holds option values by name, as a study file's ``[base]`` does::

    schema = 1                 # optional; the layout's version
    trajectory = "semicircle"
    calib_error = [20.0, 20.0, 0.0, 0.0, 0.0, 0.0]
    latency_ms = 40

Gains that are not a preset may be a ``[gains]`` table of values, and a timing that is not a
named profile a ``[timing]`` table (``latency_ms``, ``transport_ms`` and ``[timing.arm]``,
``[timing.cranks]``, ``[timing.stage]`` with ``tau_s`` and ``accel_max``). Relative file names in it
start at the file's folder. Every run writes ``scenario.toml`` beside its results
(``scenario_toml``): every saved option's value, exact (floats as Python writes them, file names
made absolute), so ``run DIR/scenario.toml`` repeats the run.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any, NamedTuple

from twin.model.errors import ScenarioError
from twin.run.options import option, options, spelled
from twin.run.scenario import Scenario
from twin.run.toml_text import FileSpot, parse_toml, read_toml_text

__all__ = [
    "SCENARIO_SCHEMA",
    "ScenarioFile",
    "ScenarioFileError",
    "load_scenario_file",
    "scenario_file_from_text",
    "scenario_toml",
    "names_file",
    "FILE_VALUED",
]

SCENARIO_SCHEMA = 1
"""Version of the scenario file's layout."""
FILE_VALUED = ("trajectory", "mandrel", "gains")
"""Options whose value may name a file."""


class ScenarioFileError(ScenarioError):
    """A scenario file is wrong: the message names the file, the line and key of every problem
    and how to fix each."""

    def __init__(self, message: str) -> None:
        super().__init__("scenario", message)


class ScenarioFile(NamedTuple):
    """A scenario file read and checked."""

    path: Path
    """Where it was read from."""
    text: str
    """Its text."""
    values: dict[str, Any]
    """Option name -> value as the file wrote it (file names made absolute)."""


def names_file(value: str) -> bool:
    """Whether a course, mandrel or gains value is a file path rather than a built-in name
    (built-in names have neither a slash nor a dot)."""
    return "/" in value or "." in value


def known_keys_hint(key: str) -> str:
    """'did you mean ...?' for a key that is no option, and where the options are listed."""
    close = difflib.get_close_matches(key, [o.name for o in options()], n=1)
    hint = f"did you mean {close[0]}? " if close else ""
    return (
        f"{hint}the keys are the options' names (python app.py run --help, dashes as underscores)"
    )


def load_scenario_file(path: str | Path) -> ScenarioFile:
    """Read and check a scenario file (``ScenarioFileError`` naming every bad key)."""
    p = Path(path)
    return scenario_file_from_text(read_toml_text(p, "scenario file", ScenarioFileError), p)


def scenario_file_from_text(text: str, path: Path) -> ScenarioFile:
    """A scenario file from its text (path: where it came from, for messages and relative file
    names). Every key is checked; all the problems are said at once."""
    doc = parse_toml(text, path, "scenario file", ScenarioFileError)
    spot = FileSpot(path, text, ScenarioFileError)
    other = (
        ("tuning", "tune", "[tune] table")
        if "tune" in doc
        else ("study", "study", "[base] and [grid] tables")
        if "grid" in doc or "base" in doc
        else None
    )
    if other is not None:  # the twin's other TOML files: say which command reads them
        kind, verb, tables = other
        raise ScenarioFileError(
            f"{path}: this is a {kind} file (its {tables}), not a scenario: `python app.py "
            f"{verb} {path.name} --out DIR` runs it; a scenario file holds options at its top "
            "level (a run's scenario.toml, or the page's Download the scenario, is one)"
        )
    problems: list[str] = []
    schema = doc.pop("schema", SCENARIO_SCHEMA)
    if schema != SCENARIO_SCHEMA:
        problems.append(
            spot.message(
                None, "schema", f"this twin reads scenario files of schema {SCENARIO_SCHEMA}"
            )
        )
    values: dict[str, Any] = {}
    for key, raw in doc.items():
        try:
            opt = option(key)
        except KeyError:
            problems.append(spot.message(None, key, f"unknown option; {known_keys_hint(key)}"))
            continue
        try:
            opt.parse(raw)
        except ScenarioError as e:
            problems.append(spot.message(None, key, spelled(e, lambda o: o.name)))
            continue
        if key in FILE_VALUED and isinstance(raw, str) and names_file(raw):
            p = Path(raw).expanduser()
            raw = str(p if p.is_absolute() else (path.parent / p).resolve())
        values[key] = raw
    if problems:  # the file named once, then each problem at its line
        rest = [m.removeprefix(f"{path}, ") for m in problems[1:]]
        raise ScenarioFileError("; ".join([problems[0], *rest]))
    return ScenarioFile(path, text, values)


def _toml_value(v: Any) -> str:
    """One value as TOML writes it (strings quoted, floats exact)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"{v} has no TOML form here")
        return repr(v)
    if isinstance(v, str):
        escaped = v.replace("\\", "\\\\").replace('"', '\\"')
        escaped = "".join(
            c if ord(c) >= 0x20 and c != "\x7f" else f"\\u{ord(c):04x}" for c in escaped
        )
        return f'"{escaped}"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"{type(v).__name__} has no TOML form here")


def _absolute(v: Any) -> Any:
    if isinstance(v, str) and names_file(v):
        return str(Path(v).expanduser().resolve())
    return v


def scenario_toml(sc: Scenario, note: str = "") -> str:
    """The scenario file that repeats ``sc`` exactly (note: a comment line on top)."""
    lines = [
        "# An afp-twin scenario: python app.py run THIS_FILE --out DIR repeats the run.",
        *([f"# {note}"] if note else []),
        f"schema = {SCENARIO_SCHEMA}",
    ]
    tables: list[str] = []
    values = {}
    for opt in options():
        if not opt.saved:
            continue
        v = opt.get(sc)
        if v is None:
            continue
        values[opt.name] = _absolute(v) if opt.name in FILE_VALUED else v
    for name, v in values.items():
        if isinstance(v, dict):
            tables.append(f"\n[{name}]")
            for k, x in v.items():
                if not isinstance(x, dict):
                    tables.append(f"{k} = {_toml_value(x)}")
            for k, x in v.items():
                if isinstance(x, dict):
                    tables.append(f"\n[{name}.{k}]")
                    tables += [f"{kk} = {_toml_value(xx)}" for kk, xx in x.items()]
        else:
            lines.append(f"{name} = {_toml_value(v)}")
    return "\n".join(lines + tables) + "\n"
