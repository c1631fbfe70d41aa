"""errors.png of a headless run: the error norms over time, drawn here or by a helper process.

Drawing needs matplotlib, whose import (about 0.6 s) and drawing (about 0.65 s) were a sixth of a
single headless run's wall time on the 2-core test machine. While one method runs on one core,
the other is idle: ``ErrorPlotter`` starts a helper process at the start of the run (forked where
it can be, ``_start_method``) that imports matplotlib there, builds the figure and draws it once
with stand-in curves, and at the end hands it the curves (plain arrays, computed here) to draw
while this process writes the CSVs and the summary. The warmed figure draws them in about half the time of a new one (0.23 against 0.48 s
here), byte for byte the same file. With no core to spare (several methods in parallel
processes, or one core), the plot is drawn in this process, as it always was.

The helper ignores Ctrl-C (it is started with SIGINT ignored, ``child_signals``): the run's own
process takes the interrupt and ends the helper, so an interrupted run prints no helper traceback.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import threading
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from pathlib import Path
from types import TracebackType

import numpy as np
from numpy.typing import NDArray

from twin.control.registry import METHODS
from twin.model.pose_error import pose_error_mm_deg
from twin.run.child_signals import children_start_ignoring_sigint
from twin.run.error_figure import ErrorCurves, draw_errors, helper
from twin.run.experiment import MethodRun
from twin.run.phases import COURSE

__all__ = ["ErrorCurves", "error_curves", "draw_errors", "ErrorPlotter"]

Vec = NDArray[np.float64]


def error_curves(results: dict[str, MethodRun]) -> ErrorCurves:
    """The curves of errors.png from the methods' records."""
    t, pos, ori, lead = {}, {}, {}, {}
    for m, run in results.items():
        rec = run.record
        e = pose_error_mm_deg(rec.p_rs_d, rec.p_rs_true)
        el = pose_error_mm_deg(rec.p_dp_plan, rec.p_p_true)
        t[m] = np.asarray(rec.t, dtype=float)
        pos[m] = np.maximum(np.linalg.norm(e[:, :3], axis=1), 1e-4)
        ori[m] = np.maximum(np.linalg.norm(e[:, 3:], axis=1), 1e-4)
        lead[m] = np.linalg.norm(el[:, :3], axis=1)
    rec0 = next(iter(results.values())).record
    c = rec0.t[rec0.phase == COURSE]
    return ErrorCurves(
        t,
        pos,
        ori,
        lead,
        {m: METHODS[m].label for m in results},
        {m: METHODS[m].color for m in results},
        (float(c[0]), float(c[-1])) if len(c) else None,
    )


def _start_method() -> str:
    """How to start the helper: forked where this process runs no other thread yet (the fork
    shares the modules already imported, so the helper is drawing 0.3 s sooner than a new
    interpreter that imports numpy and the project again), else spawned (a fork copies only the
    thread that forks, and a lock another thread held would stay held in the copy)."""
    if "fork" in mp.get_all_start_methods() and threading.active_count() == 1:
        return "fork"
    return "spawn"


class ErrorPlotter:
    """Draws errors.png, in a helper process when a core is free for it (``processes_busy``
    is how many processes the run itself keeps busy). Use as a context manager: leaving it
    waits for the plot (and raises what the helper raised); leaving on an error stops it."""

    def __init__(self, processes_busy: int) -> None:
        self._proc: BaseProcess | None = None
        self._conn: Connection | None = None
        self._sent = False
        if (os.cpu_count() or 1) > processes_busy:
            fork = _start_method() == "fork"
            ctx = mp.get_context("fork") if fork else mp.get_context("spawn")
            ours, theirs = ctx.Pipe()
            proc = ctx.Process(target=helper, args=(theirs,), daemon=True, name="errors.png")
            sys.stdout.flush()  # a forked helper would write out what is still buffered again
            sys.stderr.flush()
            with children_start_ignoring_sigint():  # the run ends the helper itself
                try:
                    proc.start()
                except OSError:  # no process to spare on this machine: draw here
                    return
                theirs.close()
                self._proc, self._conn = proc, ours

    def draw(self, path: Path, results: dict[str, MethodRun]) -> None:
        """Start (or, without a helper, do) the drawing of errors.png at path."""
        curves = error_curves(results)
        if self._conn is not None:
            try:
                self._conn.send((path, curves))
                self._sent = True
                return
            except OSError:  # the helper is gone: draw here
                self._stop()
        draw_errors(path, curves)

    def _stop(self) -> None:
        """Close the pipe and end the helper."""
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        if proc is not None:
            proc.terminate()
            proc.join()
        if conn is not None:
            conn.close()

    def __enter__(self) -> ErrorPlotter:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        conn, proc = self._conn, self._proc
        if kind is not None or conn is None or proc is None or not self._sent:
            self._stop()
            return
        try:
            answer = conn.recv()
        except EOFError:
            answer = f"the helper process ended (exit code {proc.exitcode})"
        self._stop()  # the answer comes after the file is closed: nothing is left to wait for
        if isinstance(answer, tuple):
            raise OSError(*answer)
        if answer is not None:
            raise RuntimeError(f"drawing errors.png failed: {answer}")
