"""The process that draws a headless run's errors.png, started before the run imports anything.

A headless run is worth drawing beside: its loop keeps one core busy while the other would idle,
and the figure costs matplotlib's import and a first drawing, about 0.7 s. ``start_helper`` forks
the helper at the very start of the command (app.py calls it before importing the run's modules,
so a fork shares nothing but the interpreter: this module imports only the standard library),
and the helper imports matplotlib and warms errors.png's figure (twin/run/error_figure.py) while
the run parses its options, plans and runs. Started there instead of beside the run's first
sample, it is ready about 0.15 s sooner, which is when a short run is waiting for it. Where no fork
can be made (another thread already runs, or the platform has none), the run starts its helper
itself, as a new interpreter (``ErrorPlotter``, twin/run/error_plot.py).

The helper ignores Ctrl-C: the run's own process takes the interrupt and ends the helper
(``Helper.stop``), so an interrupted run prints no helper traceback.
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import threading
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess

from twin.run.child_signals import children_start_ignoring_sigint

__all__ = ["Helper", "start_helper", "start_method"]


@dataclass
class Helper:
    """A started helper process and this process's end of the pipe to it."""

    proc: BaseProcess
    conn: Connection

    def stop(self) -> None:
        """End the helper (at once if it is still running) and close the pipe; idempotent."""
        if self.proc.is_alive():
            self.proc.terminate()
        self.proc.join()
        self.conn.close()


def start_method() -> str:
    """How to start the helper: forked where this process runs no other thread yet (the fork
    shares the modules already imported, so the helper draws sooner than a new interpreter that
    imports them again), else spawned (a fork copies only the thread that forks, and a lock
    another thread held would stay held in the copy)."""
    if "fork" in mp.get_all_start_methods() and threading.active_count() == 1:
        return "fork"
    return "spawn"


def start_helper(*, fork_only: bool = False) -> Helper | None:
    """Start the helper process, or None where none can be started (or, with fork_only, where
    it could only be spawned: early in the command a spawned interpreter gains nothing)."""
    fork = start_method() == "fork"
    if fork_only and not fork:
        return None
    ctx = mp.get_context("fork") if fork else mp.get_context("spawn")
    ours, theirs = ctx.Pipe()
    # The helper is handed this end too, to close it: a forked child inherits it, and the pipe
    # would then never tell the helper that the run died (killed, the helper waited forever).
    proc = ctx.Process(target=_helper_main, args=(theirs, ours), daemon=True, name="errors.png")
    sys.stdout.flush()  # a forked helper would write out again what is still buffered
    sys.stderr.flush()
    with children_start_ignoring_sigint():  # the run ends the helper itself
        try:
            proc.start()
        except OSError:  # no process to spare on this machine
            ours.close()
            theirs.close()
            return None
    theirs.close()
    return Helper(proc, ours)


def _helper_main(conn: Connection, runs_end: Connection) -> None:
    runs_end.close()  # only the run holds its end: the helper reads EOF when the run dies
    from twin.run.error_figure import helper

    helper(conn)
