"""Values made from objects, kept by the objects' identity: the last few, for the hot paths.

A frozen configuration object (a robot, a mesh) is met again and again while a run lasts, and
what is derived from it (packed arrays for compiled code, a surface index) is dear to make each
time. ``IdentityCache`` keeps the value of the most recent objects by their ``id``s, and holds
the objects with it: an id is reused only after its object is gone, so while the entry lasts its
ids name these very objects and need no other check. It drops the oldest entries beyond its
size, so a long-lived process that meets a new object per run (a study's worker, the web twin)
does not grow for ever.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Generic, TypeVar

__all__ = ["IdentityCache"]

V = TypeVar("V")


class IdentityCache(Generic[V]):
    """``get(make, *objects)``: make(*objects) once per combination of these very objects."""

    def __init__(self, kept: int) -> None:
        self.kept = kept
        """How many combinations are kept (the most recently made)."""
        self._values: dict[tuple[int, ...], tuple[tuple[Any, ...], V]] = {}
        """ids of the objects -> (the objects, held so that their ids stay theirs; the value)."""

    def get(self, make: Callable[..., V], *objects: Any) -> V:
        """The value made from objects, made now if these objects have none."""
        key = (id(objects[0]),) if len(objects) == 1 else tuple(map(id, objects))
        hit = self._values.get(key)
        if hit is not None:
            return hit[1]
        value = make(*objects)
        self._values[key] = (objects, value)
        for old in list(self._values)[: -self.kept]:  # a copy: another thread may add one
            self._values.pop(old, None)
        return value

    def __len__(self) -> int:
        return len(self._values)
