"""errors.png of a headless run: the error norms over time, drawn here or by a helper process.

Drawing needs matplotlib, whose import (about 0.6 s) and drawing (about 0.65 s) were a sixth of a
single headless run's wall time on the 2-core test machine. While one method runs on one core,
the other is idle: ``ErrorPlotter`` starts a helper process at the start of the run that imports
matplotlib there, builds the figure and draws it once with stand-in curves, and at the end hands
it the curves (plain arrays, computed here) to draw while this process writes the CSVs and the
summary. The warmed figure draws them in about half the time of a new one (0.23 against 0.48 s
here), byte for byte the same file. With no core to spare (several methods in parallel
processes, or one core), the plot is drawn in this process, as it always was.

The helper ignores Ctrl-C (it is started with SIGINT ignored, ``child_signals``): the run's own
process takes the interrupt and ends the helper, so an interrupted run prints no helper traceback.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from pathlib import Path
from types import TracebackType

import numpy as np
from numpy.typing import NDArray

from twin.control.registry import METHODS
from twin.model.pose_error import pose_error_mm_deg
from twin.run.child_signals import children_start_ignoring_sigint
from twin.run.experiment import MethodRun
from twin.run.phases import COURSE

__all__ = ["ErrorCurves", "error_curves", "draw_errors", "ErrorPlotter"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class ErrorCurves:
    """What errors.png shows, as plain arrays (cheap to send to a helper process)."""

    t: dict[str, Vec]
    """Time of each method's samples [s]."""
    position_mm: dict[str, Vec]
    """|relative position error| [mm] per method (floored at 1e-4 for the log scale)."""
    orientation_deg: dict[str, Vec]
    """|relative orientation error| [deg] per method (floored at 1e-4)."""
    leader_mm: dict[str, Vec]
    """|leader position error| [mm] per method."""
    labels: dict[str, str]
    """The methods' display names."""
    colors: dict[str, str]
    """The methods' colours."""
    course_s: tuple[float, float] | None
    """Start and end of the course phase [s] (None if the run had none)."""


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


def draw_errors(path: Path, curves: ErrorCurves) -> None:
    """Write errors.png: relative position and orientation error norms, and the leader's."""
    _ErrorFigure().draw(path, curves)


class _ErrorFigure:
    """errors.png's figure: the axes, labels and grids first, the curves when they come.

    Built ahead and drawn once with stand-in curves (``warm``), a figure draws its real curves in
    about half the time of a new one: matplotlib makes its ticks, their labels and the text
    layout at the first draw and reuses them after. The picture is the same, pixel for pixel
    (tests/run/test_error_plot.py)."""

    def __init__(self) -> None:
        import matplotlib  # here, not at the top: matplotlib costs half a second to import

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self._plt = plt
        self.fig, self.axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
        for ax in self.axes:
            ax.grid(True, which="both", alpha=0.3)
        self.axes[0].set_yscale("log")
        self.axes[1].set_yscale("log")
        self.axes[0].set_ylabel("relative position error |e| [mm]")
        self.axes[1].set_ylabel("relative orientation error |e| [deg]")
        self.axes[2].set_ylabel("leader position error |e| [mm]")
        self.axes[2].set_xlabel("time [s] (shaded: course; before: settle; after: hold)")
        # Fixed margins for this fixed figure: tight_layout would measure every label again (a
        # third of the plot's time) to arrive at about the same.
        self.fig.subplots_adjust(left=0.085, right=0.985, top=0.985, bottom=0.06, hspace=0.08)

    def warm(self) -> None:
        """Draw the figure once with stand-in curves (a run's usual ranges), then take them out."""
        import io

        t = np.linspace(0.0, 30.0, 50)
        log = 10.0 ** np.linspace(-4.0, 2.0, 50)
        drawn = [
            self.axes[0].plot(t, log, label="warm-up [mm]")[0],
            self.axes[1].plot(t, log)[0],
            self.axes[2].plot(t, t / 30.0)[0],
            self.axes[0].legend(loc="upper right", ncol=4),
            *(ax.axvspan(5.0, 25.0, color="0.93", zorder=0) for ax in self.axes),
        ]
        self.fig.savefig(io.BytesIO(), format="png", dpi=90)
        for artist in drawn:
            artist.remove()

    def draw(self, path: Path, curves: ErrorCurves) -> None:
        """Add the curves and write the figure at path (once; the figure is closed after)."""
        axes = self.axes
        try:
            for m, t in curves.t.items():
                style = {"label": curves.labels[m], "color": curves.colors[m], "lw": 1}
                axes[0].plot(t, curves.position_mm[m], **style)
                axes[1].plot(t, curves.orientation_deg[m], **style)
                axes[2].plot(t, curves.leader_mm[m], **style)
            for ax in axes:
                if curves.course_s is not None:
                    ax.axvspan(*curves.course_s, color="0.93", zorder=0)
                ax.relim()
                ax.autoscale_view()
            axes[0].legend(loc="upper right", ncol=4)
            self.fig.savefig(path, dpi=90)
        finally:
            self._plt.close(self.fig)


def _helper(conn: Connection) -> None:
    """The helper process: import matplotlib and make the figure while the run goes on, then draw
    what arrives and answer None or the error's text (nothing if the run ends without a plot)."""
    figure = _ErrorFigure()
    figure.warm()
    try:
        job = conn.recv()
    except EOFError:  # the run ended without a plot (an error, Ctrl-C)
        return
    try:
        figure.draw(*job)
    except OSError as e:  # the file cannot be written: the run says so as for its other files
        conn.send((e.errno, e.strerror, e.filename))
    except Exception as e:  # noqa: BLE001 (reported to the run, which raises it)
        conn.send(f"{type(e).__name__}: {e}")
    else:
        conn.send(None)


class ErrorPlotter:
    """Draws errors.png, in a helper process when a core is free for it (``processes_busy``
    is how many processes the run itself keeps busy). Use as a context manager: leaving it
    waits for the plot (and raises what the helper raised); leaving on an error stops it."""

    def __init__(self, processes_busy: int) -> None:
        self._proc: BaseProcess | None = None
        self._conn: Connection | None = None
        self._sent = False
        if (os.cpu_count() or 1) > processes_busy:
            ctx = mp.get_context("spawn")
            ours, theirs = ctx.Pipe()
            proc = ctx.Process(target=_helper, args=(theirs,), daemon=True, name="errors.png")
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
