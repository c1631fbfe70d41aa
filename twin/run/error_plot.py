"""errors.png of a headless run: the error norms over time, drawn here or by a helper process.

Drawing needs matplotlib, whose import (about 0.6 s) and drawing (about 0.65 s) were a sixth of a
single headless run's wall time on the 2-core test machine. While one method runs on one core,
the other is idle: a helper process (twin/run/plot_helper.py, started at the start of the command
or, failing that, of the run) imports matplotlib there, builds the figure and draws it once with
stand-in curves, and ``ErrorPlotter`` at the end hands it the curves (plain arrays, computed here)
to draw while this process writes the CSVs and the summary. The warmed figure draws them in about
half the time of a new one (0.23 against 0.48 s here), byte for byte the same file. With no core
to spare (several methods in parallel processes, or one core), the plot is drawn in this process,
as it always was.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType

import numpy as np
from numpy.typing import NDArray

from twin.control.registry import METHODS
from twin.model.pose_error import pose_error_mm_deg
from twin.run.error_figure import ErrorCurves, draw_errors
from twin.run.experiment import MethodRun
from twin.run.phases import COURSE
from twin.run.plot_helper import Helper, start_helper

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


class ErrorPlotter:
    """Draws errors.png, in a helper process when a core is free for it (``processes_busy``
    is how many processes the run itself keeps busy). Use as a context manager: leaving it
    waits for the plot (and raises what the helper raised); leaving on an error stops it."""

    def __init__(self, processes_busy: int, helper: Helper | None = None) -> None:
        """helper: one started earlier (``start_helper``), which this plotter then owns."""
        self._helper: Helper | None = None
        self._sent = False
        if (os.cpu_count() or 1) <= processes_busy:
            if helper is not None:  # no core to spare for it after all
                helper.stop()
            return
        self._helper = helper if helper is not None else start_helper()

    def draw(self, path: Path, results: dict[str, MethodRun]) -> None:
        """Start (or, without a helper, do) the drawing of errors.png at path."""
        curves = error_curves(results)
        if self._helper is not None:
            try:
                self._helper.conn.send((path, curves))
                self._sent = True
                return
            except OSError:  # the helper is gone: draw here
                self._stop()
        draw_errors(path, curves)

    def _stop(self) -> None:
        """Close the pipe and end the helper."""
        helper, self._helper = self._helper, None
        if helper is not None:
            helper.stop()

    def __enter__(self) -> ErrorPlotter:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        helper = self._helper
        if kind is not None or helper is None or not self._sent:
            self._stop()
            return
        try:
            answer = helper.conn.recv()
        except EOFError:
            answer = f"the helper process ended (exit code {helper.proc.exitcode})"
        self._stop()  # the answer comes after the file is closed: nothing is left to wait for
        if isinstance(answer, tuple):
            raise OSError(*answer)
        if answer is not None:
            raise RuntimeError(f"drawing errors.png failed: {answer}")
