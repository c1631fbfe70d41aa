"""Ctrl-C and the run's child processes: the run's own process takes the interrupt and ends them.

A terminal sends Ctrl-C (SIGINT) to every process of the foreground job, children included. A
Python child would answer with a KeyboardInterrupt traceback of its own, printed over the run's
one-line "interrupted" message, or, while still starting, in the middle of its imports. So the
run's children (the errors.png helper, the workers that run methods in parallel) are started while
this process ignores SIGINT: an ignored signal is inherited, and Python keeps it ignored at
start-up, so there is no moment at which a child could still print a traceback. The run ends its
children itself when it is interrupted.

The price is a few milliseconds per child (starting one is a fork and an exec) in which a Ctrl-C
reaches nobody; pressing it again ends the run. Blocking the signal instead of ignoring it would
keep it pending, but multiprocessing's spawn clears the signal mask of the child (measured with
Python 3.11), so the child would take it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["children_start_ignoring_sigint"]


@contextlib.contextmanager
def children_start_ignoring_sigint() -> Iterator[None]:
    """Processes started inside the block begin with SIGINT ignored, and keep ignoring it; this
    process's own handling is restored at the block's end (only in the main thread, the one that
    may set signal handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, saved)
