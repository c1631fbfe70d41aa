"""pybullet, imported without its build-time banner on stderr.

The banner ('pybullet build time: ...') is printed by the C extension at import; the CLI promises
one clear message on stderr for bad input, so the import runs with file descriptor 2 pointed at
/dev/null for its duration.
"""

from __future__ import annotations

import os
import sys
from typing import Any


def _quiet_import() -> Any:
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        import pybullet as pb

        return pb
    sys.stderr.flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        import pybullet as pb
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)
    return pb


pybullet = _quiet_import()

__all__ = ["pybullet"]
