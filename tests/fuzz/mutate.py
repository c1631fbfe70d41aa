"""Hypothesis strategies that break valid files the way careless tools and hostile users do:
bytes flipped, the file cut short, a stretch repeated or dropped, bytes inserted, and numbers
replaced by ones no file should hold (huge, NaN, negative, too long to convert)."""

from __future__ import annotations

import json
import re
import struct
from typing import Any

from hypothesis import strategies as st

from tests.fuzz.bad_files import glb

__all__ = ["HOSTILE_NUMBERS", "mutated", "mutated_glb", "hostile_json_value"]

HOSTILE_NUMBERS = (
    b"1e308",
    b"-1e308",
    b"1e309",
    b"-1e309",
    b"nan",
    b"NaN",
    b"inf",
    b"-Infinity",
    b"-1",
    b"0",
    b"-0.0",
    b"4294967296",
    b"18446744073709551617",
    b"9" * 5000,
    b"1e-320",
    b"0x10",
    b"1_000",
    b"",
)
"""What a number in a file is replaced by."""

_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


@st.composite
def _one(draw: Any, data: bytes, numbers: bool) -> bytes:
    kinds = ["flip", "cut", "repeat", "drop", "insert"] + ["number"] * (3 if numbers else 0)
    kind = draw(st.sampled_from(kinds))
    n = len(data)
    if kind == "number":
        spans = [m.span() for m in _NUMBER.finditer(data)]
        if spans:
            a, b = draw(st.sampled_from(spans))
            return data[:a] + draw(st.sampled_from(HOSTILE_NUMBERS)) + data[b:]
        kind = "flip"
    if n == 0:
        return draw(st.binary(max_size=16))
    i = draw(st.integers(0, n - 1))
    if kind == "flip":
        return data[:i] + bytes([data[i] ^ (1 << draw(st.integers(0, 7)))]) + data[i + 1 :]
    if kind == "cut":
        return data[:i]
    j = draw(st.integers(i, min(n, i + 4096)))
    if kind == "repeat":
        return data[:j] + data[i:j] * draw(st.integers(1, 8)) + data[j:]
    if kind == "drop":
        return data[:i] + data[j:]
    junk = draw(st.one_of(st.binary(max_size=16), st.sampled_from([b",", b"\n", b"\0", b"\xff"])))
    return data[:i] + junk + data[i:]


@st.composite
def mutated(draw: Any, data: bytes, numbers: bool = True, most: int = 4) -> bytes:
    """``data`` changed by 1 to ``most`` mutations (number replacements only when ``numbers``)."""
    for _ in range(draw(st.integers(1, most))):
        data = draw(_one(data, numbers))
    return data


def hostile_json_value() -> st.SearchStrategy[Any]:
    """A JSON value a field should not hold: a huge, negative or fractional number, NaN, text,
    a list or an object."""
    return st.one_of(
        st.sampled_from([10**12, -1, -(2**31), 2**64, 1e308, float("nan"), 0.5, True, None]),
        st.text(max_size=8),
        st.lists(st.integers(-3, 3), max_size=3),
        st.dictionaries(st.sampled_from(["a", "count", "mesh"]), st.integers(-2, 2), max_size=2),
    )


def _paths(doc: Any, here: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [here]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*here, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*here, i))
    return out


@st.composite
def mutated_glb(draw: Any, data: bytes) -> bytes:
    """A GLB whose JSON layout has some values replaced by hostile ones (and its chunks re-laid
    so the layout is read), or, one time in four, whose bytes are mutated as they are."""
    if draw(st.integers(0, 3)) == 0:
        return draw(mutated(data, numbers=False))
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    binary = data[20 + length + 8 :]
    for _ in range(draw(st.integers(1, 4))):
        path = draw(st.sampled_from(_paths(doc)[1:]))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        value = draw(hostile_json_value())
        if draw(st.booleans()) and isinstance(parent[path[-1]], list):
            parent[path[-1]] = parent[path[-1]] * draw(st.integers(2, 50))  # more of it
        else:
            parent[path[-1]] = value
    return glb(doc, binary)
