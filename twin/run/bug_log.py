"""Failures of ours (not the user's) written to the server's log, marked so tests can find them."""

from __future__ import annotations

import sys
import traceback

__all__ = ["BUG_LOG_MARK", "log_bug"]

BUG_LOG_MARK = "failed (a bug; please report it)"
"""In the server's log line of a failure that is ours, not the user's (the browser tests look
for it)."""


def log_bug(what: str, e: Exception) -> None:
    """Write a failure of ours to the server's log (stderr) with its traceback."""
    trace = "".join(traceback.format_exception(e))
    print(f"twin: {what} {BUG_LOG_MARK}:\n{trace}", file=sys.stderr, flush=True)
