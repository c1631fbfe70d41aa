"""errors.png's figure: drawing the error norms of a headless run with matplotlib.

This module imports nothing of the twin and matplotlib only when a figure is made, so that the
helper process ``twin.run.error_plot.ErrorPlotter`` starts loads numpy, matplotlib and this file
alone: importing the module that runs the loop would cost the helper a third of a second.
"""

from __future__ import annotations

from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ErrorCurves", "agg_pyplot", "draw_errors", "helper", "PNG_OPTIONS"]

Vec = NDArray[np.float64]

PNG_OPTIONS: dict[str, Any] = {"pil_kwargs": {"compress_level": 1}}
"""How the twin's figures are written (``savefig`` keywords): zlib's fastest level. The pixels
are the same; errors.png takes 0.18 instead of 0.24 s to write and is about a quarter larger
(260 against 210 kB). A study's figures, mostly white, are written as fast either way."""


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


def draw_errors(path: Path, curves: ErrorCurves) -> None:
    """Write errors.png: relative position and orientation error norms, and the leader's."""
    _ErrorFigure().draw(path, curves)


def agg_pyplot() -> Any:
    """matplotlib.pyplot on the file-only Agg backend, imported at the first call (matplotlib
    takes half a second to import: only a process that draws pays for it). Its font lookup's
    warnings are kept off stderr: a stale font cache (met once, in a fresh clone whose venv was
    made again at the same path) made it print a 'findfont: ... not found' line per font on a
    command's stderr, while its figure falls back to DejaVu Sans anyway."""
    import logging

    import matplotlib

    matplotlib.use("Agg")
    logging.getLogger("matplotlib.font_manager").setLevel(logging.ERROR)
    import matplotlib.pyplot as plt

    return plt


class _ErrorFigure:
    """errors.png's figure: the axes, labels and grids first, the curves when they come.

    Built ahead and drawn once with stand-in curves (``warm``), a figure draws its real curves in
    about half the time of a new one: matplotlib makes its ticks, their labels and the text
    layout at the first draw and reuses them after. The picture is the same, pixel for pixel
    (tests/run/test_error_plot.py)."""

    def __init__(self) -> None:
        plt = agg_pyplot()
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
        self.fig.savefig(io.BytesIO(), format="png", dpi=90, **PNG_OPTIONS)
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
            self.fig.savefig(path, dpi=90, **PNG_OPTIONS)
        finally:
            self._plt.close(self.fig)


def helper(conn: Connection) -> None:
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
