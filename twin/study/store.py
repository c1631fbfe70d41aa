"""Finished runs of a study on disk, one small JSON file per run, keyed by its scenario's hash.

Each result is written the moment its run finishes (to a temporary name, then renamed, so an
interruption never leaves half a file). Running the same study again finds them and computes only
what is missing; a changed option changes the hash, so nothing stale is reused (design.md §15).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

__all__ = ["ResultStore"]


def _encode(row: dict[str, Any]) -> dict[str, Any]:
    # JSON has no NaN: store it as null and read it back as NaN.
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}


def _decode(doc: dict[str, Any]) -> dict[str, Any]:
    return {k: (math.nan if v is None else v) for k, v in doc.items()}


class ResultStore:
    """DIR/runs/<key>.json for every finished run."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        """The stored row of a run, or None (also for a file that cannot be read back)."""
        try:
            doc = json.loads(self._path(key).read_text())
        except (OSError, ValueError):
            return None
        return _decode(doc) if isinstance(doc, dict) else None

    def has(self, key: str) -> bool:
        """Whether the run's row is stored."""
        return self.get(key) is not None

    def put(self, key: str, row: dict[str, Any]) -> None:
        """Store a run's row (atomically)."""
        tmp = self.folder / f".{key}.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(_encode(row), sort_keys=True))
        os.replace(tmp, self._path(key))
