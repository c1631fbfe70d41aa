"""Gains files: a tuning's ``gains.json`` (or one written by hand), read into a ``Gains``.

The file is a JSON object whose ``gains`` maps gain names (the ``Gains`` fields: every registered
method's gains) to numbers; the gains it leaves out keep the values of its ``base`` preset (``sim``
when it names none); its ``method``, when given, must name a registered method (the one the gains
were tuned for), and its ``kind``,
when given, must be ``afp-twin gains`` (another kind of JSON file is refused). Anything else in
it (the tuning's objective, stability verdict, seeds) is kept for the reader and ignored here.
Every mistake is one ``ScenarioError`` (field ``gains``) naming the file, the line and column (or
the field) and the fix. A path is read as an untrusted file (``twin.files``): a regular file
(a FIFO or a device is refused before a byte is read) of at most 1 MiB, counted while read.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

from twin.control.gains import GAIN_PRESETS, Gains, gain_names, gain_spec
from twin.control.registry import method_keys
from twin.files import NotTextError, UntrustedFileError, read_text
from twin.model.errors import ScenarioError, overlong_number, shown
from twin.model.ranges import finite_number

__all__ = [
    "LoadedGains",
    "gains_from_text",
    "load_gains_file",
    "gains_option",
    "MAX_GAINS_BYTES",
    "GAINS_KIND",
]

MAX_GAINS_BYTES = 1 << 20
"""Largest gains file accepted [bytes]."""
GAINS_KIND = "afp-twin gains"
"""A gains file's ``kind`` when it has one (a tuning writes it)."""


class LoadedGains(NamedTuple):
    """A gains file's gains and the rest of its document."""

    gains: Gains
    """The gains it sets (the others from its base preset)."""
    document: dict[str, Any]
    """The whole JSON object (objective, stability, seeds, ... when a tuning wrote it)."""


def _line_of_key(text: str, key: str) -> str:
    m = re.search(rf'"{re.escape(key)}"\s*:', text)
    if m is None:
        return ""
    return f", line {text.count(chr(10), 0, m.start()) + 1}"


def gains_from_text(text: str, source: str) -> LoadedGains:
    """Parse a gains file's text (source names it in messages)."""

    def fail(where: str, message: str) -> ScenarioError:
        return ScenarioError("gains", f"{source}{where}: {message}")

    try:
        doc = json.loads(text.removeprefix("\ufeff"))  # a byte-order mark some editors write
    except json.JSONDecodeError as e:
        raise fail(
            f", line {e.lineno}, column {e.colno}", f"not valid JSON ({e.msg}); fix the file"
        ) from None
    except RecursionError:
        raise fail("", "nested too deeply to be a gains file; fix the file") from None
    except ValueError:  # an integer too long to convert (not a JSONDecodeError)
        raise fail(f", {overlong_number(text)}", "fix the file") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("gains"), dict):
        raise fail(
            "",
            'a gains file is a JSON object with "gains": {"k_s1": 0.3, ...} '
            "(python app.py --tune writes one)",
        )
    kind = doc.get("kind", GAINS_KIND)
    if kind != GAINS_KIND:
        raise fail(
            _line_of_key(text, "kind"),
            f"kind {shown(kind)} is not a gains file's; a gains file has kind "
            f'"{GAINS_KIND}" or none',
        )
    base = doc.get("base", "sim")
    if not isinstance(base, str) or base not in GAIN_PRESETS:
        raise fail(
            _line_of_key(text, "base"),
            f"base {shown(base)} is not a preset; use one of {', '.join(GAIN_PRESETS)}",
        )
    method = doc.get("method")
    keys = method_keys()
    if method is not None and (not isinstance(method, str) or method not in keys):
        raise fail(
            _line_of_key(text, "method"),
            f"method {shown(method)} is not a method; use one of {', '.join(keys)} "
            "(the method the gains were tuned for) or leave it out",
        )
    names = gain_names()
    values: dict[str, float] = {}
    for k, v in doc["gains"].items():
        where = _line_of_key(text, k) + f", field gains.{shown(k, 42)[1:-1]}"  # a key cut short
        if k not in names:
            raise fail(where, f"unknown gain; the gains are {' '.join(names)}")
        if not finite_number(v):
            raise fail(where, f"{shown(v)} is not a finite number")
        rng = gain_spec(k).range
        if not rng.contains(float(v)):
            raise fail(where, f"{shown(v)} is not {rng.text()}; choose a gain there")
        values[k] = float(v)
    return LoadedGains(replace(GAIN_PRESETS[base], **values), doc)


def load_gains_file(path: str | Path) -> LoadedGains:
    """Read a gains file from disk (as an untrusted file: regular, within the cap)."""
    p = Path(path)
    try:
        text = read_text(p, MAX_GAINS_BYTES)
    except NotTextError as e:
        raise ScenarioError("gains", str(e)) from None
    except UntrustedFileError as e:
        raise ScenarioError("gains", f"{e} (a gains file)") from None
    except OSError as e:
        raise ScenarioError("gains", f"{p}: cannot read the gains file ({e.strerror})") from None
    return gains_from_text(text, str(p))


def gains_option(value: str) -> Gains:
    """``--gains``: a preset name, or the path of a gains file (ends in .json)."""
    if value in GAIN_PRESETS:
        return GAIN_PRESETS[value]
    if value.lower().endswith(".json"):
        return load_gains_file(value).gains
    raise ScenarioError(
        "gains",
        f"--gains takes a preset ({', '.join(GAIN_PRESETS)}) or a gains file PATH.json, "
        f"got {shown(value)}",
    )
