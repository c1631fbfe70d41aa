"""The methods the twin can run: one entry each, read by the loop's builder and every face.

The command line's choices, the web page's dropdowns and legends, the results tables, the gains
(``Gains``' fields and presets, the gains files) and the delay check all come from the registered
``MethodInfo``s. A method's module declares its entry (how it is shown, how it is built, the gains
it reads, its loop for the delay check); ``register_method`` adds it, here for the built-ins, at
run time for any other (a plug-in's import, a test), and ``unregister_method`` takes it away again
with its own gains (design.md §13).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager

from twin.control.gains import (
    PRESET_NAMES,
    Gains,
    GainSpec,
    declare_gains,
    gain_names,
    gain_spec,
    withdraw_gains,
)
from twin.control.loop_model import LoopModel
from twin.control.method import LoopTiming, Method, MethodInfo
from twin.control.nonc import NONC_INFO
from twin.control.pblf import PBLF_INFO
from twin.control.pblf_ff import PBLF_FF_INFO
from twin.control.sots import SOTS_INFO
from twin.model.cell import Cell
from twin.model.errors import RangeError, ScenarioError, TwinError, shown

__all__ = [
    "METHODS",
    "METHOD_KEYS",
    "MethodError",
    "method_info",
    "method_keys",
    "build_method",
    "register_method",
    "unregister_method",
    "registered_method",
]

_KEY = re.compile(r"[a-z][a-z0-9_]*")
_GAIN = re.compile(r"[a-z][A-Za-z0-9_]*")
_COLOR = re.compile(r"#[0-9a-fA-F]{6}")


class MethodError(TwinError, ValueError):
    """A method's entry cannot be registered (its key is taken, a gain it declares clashes with
    another declaration, ...); the message names the method and the fix."""


METHODS: dict[str, MethodInfo] = {}
"""Every registered method by key, in the order the faces list them (the built-ins first). The
same dict for the whole process: registering adds to it, unregistering removes from it."""


def method_keys() -> tuple[str, ...]:
    """The registered method keys, in registry order (read at each use: a method registered
    later is in it)."""
    return tuple(METHODS)


def _check(info: MethodInfo) -> None:
    """Refuse an entry that would break a face or the gains (``MethodError`` naming the fix)."""
    name = f"method {shown(info.key)}"

    def fail(message: str) -> MethodError:
        return MethodError(f"{name}: {message}")

    if not isinstance(info, MethodInfo):
        raise MethodError(f"register_method takes a MethodInfo, got {type(info).__name__}")
    if not isinstance(info.key, str) or not _KEY.fullmatch(info.key):
        raise fail("a key is lower case letters, digits and '_', starting with a letter")
    if info.key in METHODS:
        raise fail(f"the key is taken by {METHODS[info.key].label}; choose another key")
    if not info.label.strip():
        raise fail("give it a label (its name on screens and in legends)")
    if not _COLOR.fullmatch(info.color):
        raise fail(f"colour {shown(info.color)} is not #rrggbb")
    if not callable(info.build):
        raise fail("build must make the method from (cell, gains, timing)")
    if not isinstance(info.loop, LoopModel):
        raise fail("loop must be its LoopModel (twin.control.loop_model) for the delay check")
    seen: set[str] = set()
    for spec in info.gain_specs:
        if not isinstance(spec, GainSpec):
            raise fail(f"gain_specs holds GainSpecs, got {type(spec).__name__}")
        g = f"gain {shown(spec.name)}"
        if spec.name in seen:
            raise fail(f"{g} is listed twice")
        seen.add(spec.name)
        declared = spec.name in gain_names()
        if not _GAIN.fullmatch(spec.name) or (hasattr(Gains, spec.name) and not declared):
            raise fail(f"{g}: a gain's name is an identifier, not one of Gains' own attributes")
        if declared and gain_spec(spec.name) != spec:
            raise fail(
                f"{g} is declared already, differently (by the module of another method); "
                "read that declaration, or name your gain otherwise"
            )
        if set(spec.presets) != set(PRESET_NAMES):
            raise fail(f"{g} needs a value for each preset ({', '.join(PRESET_NAMES)}), no other")
        for preset, value in spec.presets.items():
            try:
                spec.range.check(spec.name, value)
            except RangeError as e:
                raise fail(f"{g}'s {preset} value: {e}") from None


def register_method(info: MethodInfo) -> MethodInfo:
    """Add a method to the registry, after the others, and its gains not declared yet to
    ``Gains`` (and the presets); ``MethodError`` if the entry is refused (then nothing changes).
    Registration is per process: a run in a spawned worker sees only the methods registered by
    the modules it imports."""
    _check(info)
    declare_gains(info.gain_specs)
    METHODS[info.key] = info
    return info


def unregister_method(key: str) -> MethodInfo:
    """Remove a registered method, and the gains no other registered method reads; its entry."""
    info = method_info(key)
    del METHODS[key]
    still = {n for m in METHODS.values() for n in m.gains}
    withdraw_gains([n for n in info.gains if n not in still])
    return info


@contextmanager
def registered_method(info: MethodInfo) -> Iterator[MethodInfo]:
    """The method registered for the block, and unregistered after it (tests, experiments)."""
    register_method(info)
    try:
        yield info
    finally:
        unregister_method(info.key)


for _built_in in (PBLF_INFO, PBLF_FF_INFO, NONC_INFO, SOTS_INFO):
    register_method(_built_in)
del _built_in

METHOD_KEYS = method_keys()
"""The built-in method keys, in registry order, as registered at import. A tuple taken once: a
module that copies it at import keeps that list; ``method_keys()`` reads the registry now."""


def method_info(key: str) -> MethodInfo:
    """The registry entry of a method key; ``ScenarioError`` naming the choices otherwise."""
    try:
        return METHODS[key]
    except KeyError:
        raise ScenarioError(
            "methods", f"unknown method {shown(key)}; choose from {', '.join(METHODS)}"
        ) from None


def build_method(key: str, cell: Cell, gains: Gains, timing: LoopTiming | None = None) -> Method:
    """A fresh instance of the method ``key`` for the nominal cell, a gain set and the loop
    timing the controller is configured for (default: no delays)."""
    return method_info(key).build(cell, gains, timing or LoopTiming())
