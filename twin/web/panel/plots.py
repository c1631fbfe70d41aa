"""The page's live plots: the relative and leader errors against simulated time, the lost
measurements, Compare's error norms, and the placement along the course being laid.

Plots are fed from the panel snapshot at 10 Hz; their axes are fixed ranges in a few steps, set
only when the data outgrow them (a change of scales rebuilds a plot on the page).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import viser
from numpy.typing import NDArray
from viser import uplot

from twin.control.registry import METHODS
from twin.model.control_interval import CONTROL_DT
from twin.web.session import BUFFER, COMPARE
from twin.web.snapshot import PanelSnapshot

__all__ = [
    "PlotsFolder",
    "time_plot",
    "plot_scales",
    "fitted_scales",
    "COLOUR_BY",
    "DROPOUT_RANGE",
]

Vec = NDArray[np.float64]

COLOUR_BY = {
    "lateral": "lateral_mm",
    "normal (lift-off +, into the part -)": "normal_mm",
    "fiber angle": "fiber_angle_deg",
    "roller tilt": "tilt_deg",
}
"""The tow ribbon's colouring (and the placement plot's quantity) -> the deviation it shows."""


def time_plot(
    gui: Any,
    title: str,
    series: list[tuple[str, str]],
    aspect: float = 1.6,
    y_range: tuple[float, float] | None = None,
    cursor: bool = False,
    y_ticks: tuple[float, ...] | None = None,
) -> viser.GuiUplotHandle:
    """A uPlot of series (label, colour) against simulated time [s] (not clock time); with
    cursor, one more series that repeats the first and marks one sample of it with a dot
    (``_cursor``); y_ticks: the y axis' tick values when uPlot's own would not do. No series may
    hold NaN: uPlot then draws nothing at all."""
    n = len(series) + (1 if cursor else 0)
    empty = tuple(np.zeros(1) for _ in range(n + 1))
    extra = (_cursor(0),) if cursor else ()
    return gui.add_uplot(
        empty,
        (
            uplot.Series(label="t [s]"),
            # No point markers: uPlot draws them on sparse data, so the one sample of an empty
            # plot would show as a measured zero.
            *(
                uplot.Series(label=lb, stroke=c, width=1.5, points={"show": False})
                for lb, c in series
            ),
            *extra,
        ),
        title=title,
        scales=plot_scales(y_range, empty=True),
        axes=None if y_ticks is None else (uplot.Axis(), uplot.Axis(splits=y_ticks)),
        aspect=aspect,
        padding=(18, 14, 6, 6),
    )


DROPOUT_RANGE = (-0.05, 1.05)
"""The dropout plot's y axis: 0 = measured, 1 = lost."""
NORM_EMPTY = (0.0, 1.0)
"""The y axis of Compare's norm plot before a run: a norm is never negative."""
EMPTY_PLOT_S = BUFFER * CONTROL_DT
"""The time axis of a plot with nothing in it yet [s]: the span the live plots keep (60 s)."""


PLACEMENT_EMPTY_MM = 100.0
"""The arc-length axis of the placement plot before a course is laid [mm]."""


def plot_scales(
    y_range: tuple[float, float] | None,
    empty: bool,
    x_span: float = EMPTY_PLOT_S,
    y_empty: tuple[float, float] = (-1.0, 1.0),
) -> dict[str, uplot.Scale]:
    """A plot's scales: fixed for an empty plot (x over [0, x_span], y over y_empty or the plot's
    own range), not uPlot's 0-100 for its one sample; fitted to the data once there is some."""
    x = (
        uplot.Scale(time=False, auto=False, range=(0.0, x_span))
        if empty
        else uplot.Scale(time=False)
    )
    if y_range is not None:
        return {"x": x, "y": uplot.Scale(auto=False, range=y_range)}
    return {"x": x, "y": uplot.Scale(auto=False, range=y_empty) if empty else uplot.Scale()}


def _stepped_span(lo: float, hi: float, pad: float = 0.0) -> tuple[float, float]:
    """[lo, hi] (widened by ``pad`` of its width) rounded outward to a fifth of the 1-2-5 width
    just above its own: a growing curve moves its axis in a few steps (a run's 30 s of time
    plots in some twenty), not at every update."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return (-1.0, 1.0)
    if hi - lo < 1e-9:
        return (lo - 1.0, hi + 1.0)
    w = hi - lo
    lo, hi = lo - pad * w, hi + pad * w
    decade = 10.0 ** math.floor(math.log10(hi - lo))
    nice = next(m * decade for m in (1.0, 2.0, 5.0, 10.0) if m * decade >= hi - lo)
    step = nice / 5.0
    return (
        float(f"{math.floor(lo / step) * step:.12g}"),
        float(f"{math.ceil(hi / step) * step:.12g}"),
    )


def fitted_scales(
    data: tuple[Vec, ...], y_range: tuple[float, float] | None, y_min: float | None = None
) -> dict[str, uplot.Scale]:
    """A plot's scales for its data: x over the data's extent and y over its values (or its own
    fixed range), both as fixed ranges in steps (``_stepped_span``); y_min: where the y axis
    starts at the lowest (a norm's 0: the padding and the steps would take it below).

    Fixed, because the page's own fitting of a plot whose data grows is not to be trusted: viser
    keeps an auto x axis at the share of the data it showed before, and that share drifted at
    every rebuild of the plot, so a page that watched a run ended with its placement plot on the
    course's first millimetres and its time plots twice as wide as their data, while a page
    opened afterwards drew them right."""
    x = data[0]
    x_span = _stepped_span(float(x[0]), float(x[-1])) if len(x) else (0.0, 1.0)
    if y_range is None:
        ys = np.concatenate([np.asarray(y, float) for y in data[1:]])
        ys = ys[np.isfinite(ys)]
        y_range = _stepped_span(float(ys.min()), float(ys.max()), 0.01) if len(ys) else None
    if y_min is not None:
        lo, hi = y_range or (-1.0, 1.0)
        y_range = (max(lo, y_min), max(hi, y_min + 1.0))
    return {
        "x": uplot.Scale(time=False, auto=False, range=x_span),
        "y": uplot.Scale(auto=False, range=y_range or (-1.0, 1.0)),
    }


def _placement_series(label: str) -> uplot.Series:
    """The placement plot's deviation series (no point markers, as ``_time_plot``'s)."""
    return uplot.Series(label=label, stroke="#1f77b4", width=1.5, points={"show": False})


def _cursor(k: int) -> uplot.Series:
    """A series drawn only as a dot at sample k (uPlot's point filter), no line."""
    return uplot.Series(
        label="sample", stroke="#000000", width=0, points={"show": True, "size": 10, "filter": (k,)}
    )


class PlotsFolder:
    """The Plots folder's widgets (built inside it) and their updates from snapshots."""

    def __init__(self, gui: Any, labels: dict[str, str]) -> None:
        """labels: every method setting's label (the method's, and Compare's)."""
        self.labels = labels
        xyz = ("#d62728", "#2ca02c", "#1f77b4")
        self.plot_pos = time_plot(
            gui,
            "relative position error [mm]",
            [(f"{a} [mm]", c) for a, c in zip("xyz", xyz, strict=True)],
        )
        self.plot_drop = time_plot(
            gui,
            "measurement lost [1 = lost, 0 = measured]",
            [("platform", "#000000"), ("head", "#9467bd")],
            aspect=2.6,  # lower, its 0 and 1 labels touched
            y_range=DROPOUT_RANGE,
            y_ticks=(0.0, 1.0),  # too short a plot for uPlot's own ticks to reach 1
        )
        self.plot_ang = time_plot(
            gui,
            "relative orientation error [deg]",
            [(f"{a} [deg]", c) for a, c in zip(("gamma", "beta", "alpha"), xyz, strict=True)],
        )
        self.plot_leader = time_plot(
            gui,
            "leader position error [mm]",
            [(f"{a} [mm]", c) for a, c in zip("xyz", xyz, strict=True)],
        )
        self.plot_cmp = time_plot(
            gui,
            "Compare: |relative position error| [mm]",
            [(m.label, m.color) for m in METHODS.values()],
            y_range=NORM_EMPTY,
        )
        self.plot_cmp.visible = False
        self._live_plots: list[tuple[viser.GuiUplotHandle, tuple[float, float] | None]] = [
            (self.plot_pos, None),
            (self.plot_drop, DROPOUT_RANGE),
            (self.plot_ang, None),
            (self.plot_leader, None),
            (self.plot_cmp, None),
        ]
        """The live plots and their fixed y ranges (None: fitted to the data)."""
        self._y_min = {id(self.plot_cmp): 0.0}
        """Per live plot (by id): where its fitted y axis starts at the lowest (a norm's 0)."""
        self._plot_titles = [
            (plot, plot.title or "")
            for plot in (self.plot_pos, self.plot_drop, self.plot_ang, self.plot_leader)
        ]
        """The single-method plots and their titles (Compare appends the shown method)."""
        self._plots_whose = ""
        self.plot_place = gui.add_uplot(
            tuple(np.zeros(1) for _ in range(4)),
            (
                uplot.Series(label="arc length [mm]"),
                _placement_series("lateral [mm]"),
                *(
                    uplot.Series(
                        label=f"{sign}tolerance",
                        stroke="#2ca02c",
                        width=1,
                        dash=(4.0, 4.0),
                        points={"show": False},
                    )
                    for sign in "+-"
                ),
            ),
            title="placement: lateral deviation along the course",
            scales=plot_scales(None, empty=True, x_span=PLACEMENT_EMPTY_MM),
            aspect=1.6,
            padding=(18, 14, 6, 6),
        )

        self._plot_fit: dict[int, object] = {}
        """Per live plot (by id): the axis ranges last sent to the page."""
        self._had_plots = False
        self._placement_shown: object = None
        self._place_title = ""
        self.colour_by = "lateral"
        """The placement plot's quantity (a key of COLOUR_BY; the Tow and ply folder sets it)."""

    def show(self, snap: PanelSnapshot) -> None:
        """The live plots and the placement plot from a panel snapshot."""
        a = snap.plots
        self._name_shown_method(snap.method == COMPARE and a is not None, a.method if a else "")
        if a is not None:
            self._had_plots = True
            t, e, el = a.t, a.relative_mm_deg, a.leader_mm_deg
            d = a.dropout.astype(float)
            cols = []
            for m in METHODS:  # zeros for a method not run (the plot shows only in Compare)
                v = a.norm_mm.get(m)
                cols.append(v if v is not None and len(v) == len(t) else np.zeros(len(t)))
            data = (
                (t, e[:, 0], e[:, 1], e[:, 2]),
                (t, d[:, 0], d[:, 1]),
                (t, e[:, 3], e[:, 4], e[:, 5]),
                (t, el[:, 0], el[:, 1], el[:, 2]),
                (t, *cols),
            )
            for (plot, y_range), values in zip(self._live_plots, data, strict=True):
                self._show_data(plot, values, y_range)
        elif self._had_plots:  # a reset, a new course or new settings: no stale curves
            self._had_plots = False
            # Back to the one-sample data the plots start with: uPlot given zero-length data
            # never draws again (its scales stay empty), so every later run showed blank plots.
            for plot, y_range in self._live_plots:
                plot.data = tuple(np.zeros(1) for _ in plot.data)
                low = self._y_min.get(id(plot))
                y_empty = (-1.0, 1.0) if low is None else (low, low + 1.0)
                plot.scales = plot_scales(y_range, empty=True, y_empty=y_empty)
                self._plot_fit.pop(id(plot), None)
        self._show_placement(snap)

    def placement_changed(self) -> None:
        """Draw the placement plot anew at the next snapshot (another quantity chosen)."""
        self._placement_shown = None

    def set_compare(self, comparing: bool) -> None:
        """Show Compare's plot of every method's error norm, or hide it."""
        self.plot_cmp.visible = comparing

    def _show_data(
        self, plot: viser.GuiUplotHandle, data: tuple[Vec, ...], y_range: tuple[float, float] | None
    ) -> None:
        """New data for a plot, and new scales when the data have outgrown its axes (a change of
        scales rebuilds the plot on the page, so only then)."""
        plot.data = data
        scales = fitted_scales(data, y_range, self._y_min.get(id(plot)))
        key = (scales["x"].get("range"), scales["y"].get("range"))
        if self._plot_fit.get(id(plot)) != key:
            self._plot_fit[id(plot)] = key
            plot.scales = scales

    def _show_placement(self, snap: PanelSnapshot) -> None:
        """The placement plot: the chosen deviation of the shown method along the course being
        laid, with its tolerance band (cleared when nothing is placed)."""
        pp = snap.placement
        if pp is self._placement_shown:
            return
        self._placement_shown = pp
        q = COLOUR_BY[self.colour_by]
        label = next(k for k, v in COLOUR_BY.items() if v == q).split(" (")[0]
        unit = q.rsplit("_", 1)[1]
        if pp is None or len(pp.arc_mm) < 2:
            self.plot_place.data = tuple(np.zeros(1) for _ in range(4))
            if self._plot_fit.pop(id(self.plot_place), None) is not None:  # it held a course
                self.plot_place.scales = plot_scales(None, empty=True, x_span=PLACEMENT_EMPTY_MM)
            return
        v = np.nan_to_num(pp.values[q])
        tol = pp.tolerances.get(q)
        band = np.full(len(v), tol if tol is not None else 0.0)
        course = f" (course {pp.course})" if pp.course > 1 or snap.ply_planned else ""
        whose = (
            f", {self.labels[pp.method]}"
            if snap.method == COMPARE and pp.method in self.labels
            else ""
        )
        title = f"placement: {label} [{unit}] along the course{course}{whose}"
        # Only on a change: a new title or series makes the page build the plot anew, and a
        # plot rebuilt at every update lost its x range (it stayed on the first mm of the course).
        if title != self._place_title:
            self._place_title = title
            self.plot_place.title = title
            self.plot_place.series = (
                uplot.Series(label="arc length [mm]"),
                _placement_series(f"{label} [{unit}]"),
                *self.plot_place.series[2:],
            )
        self._show_data(self.plot_place, (pp.arc_mm, v, band, -band), None)

    def _name_shown_method(self, comparing: bool, method: str) -> None:
        """In Compare the single-method plots say whose they are (``Shown in Compare``); the
        titles change only when that does (a new title makes the page build the plot anew)."""
        whose = f", {self.labels[method]}" if comparing and method in self.labels else ""
        if whose == self._plots_whose:
            return
        self._plots_whose = whose
        for plot, title in self._plot_titles:
            plot.title = title + whose
