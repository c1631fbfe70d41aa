"""A study's plots: every metric against every swept option, one line per method; heat maps.

``metrics_<option>.png``: a panel per metric (rows MAE, RMSE, steady, max; columns the six axes;
a last row for the placement figures when there are any), the metric averaged over the seeds and
the other swept options, one line per method (a scatter for randomly drawn options).
``map_<a>__<b>.png``: for each pair of grid options, the course RMSE of the position (the mean
over x, y, z [mm]) per method, averaged over seeds and the other options: the robustness map.
Failed runs are left out of every average.

Each plot is a ``Figure``: a plain description of one PNG (its rows and what to draw) that
``draw`` turns into the PNG's bytes in any process, so a study draws its figures side by side on
its Dask workers (design.md §15) and ``write_plots`` one after another where there are none.
"""

from __future__ import annotations

import io
import math
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twin.control.registry import METHODS
from twin.run.error_figure import PNG_OPTIONS, agg_pyplot
from twin.study.spec import StudySpec, option_label, written

__all__ = [
    "Figure",
    "figures",
    "draw",
    "warm",
    "pyplot",
    "write_plots",
    "position_rmse",
    "axis_label",
]


def position_rmse(row: dict[str, Any]) -> float:
    """The course RMSE of the position, the mean over x, y and z [mm]."""
    return float(np.mean([float(row[f"rmse_{a}_mm"]) for a in "xyz"]))


def axis_label(option: str) -> str:
    """An option's axis label: its name in the study file and its unit (``latency_ms [ms]``)."""
    unit = option_label(option)[1]
    return f"{option} [{unit}]" if unit else option


def _method(key: str) -> tuple[str, str | None]:
    """A method's legend label and colour, as on the web page (the key for an unknown one)."""
    m = METHODS.get(key)
    return (m.label, m.color) if m is not None else (key, None)


def _number(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def _axis_values(spec: StudySpec, option: str, rows: list[dict[str, Any]]) -> list[str]:
    """The option's values in the file's order (grid) or sorted (random)."""
    if option in spec.grid:
        return [written(v) for v in spec.grid[option]]
    return sorted({r[option] for r in rows}, key=lambda s: _number(s) or 0.0)


def _ok(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r.get("status") == "ok"]


def _methods(rows: list[dict[str, Any]]) -> list[str]:
    return list(dict.fromkeys(r["method"] for r in rows))


@dataclass(frozen=True)
class Figure:
    """One plot of a study, described in plain data (picklable, for a worker to draw)."""

    name: str
    """The PNG's file name: ``metrics_<option>.png`` or ``map_<a>__<b>.png``."""
    rows: tuple[dict[str, Any], ...]
    """The finished runs' rows (status ``ok``)."""
    methods: tuple[str, ...]
    """The methods, in the order of their first row."""
    options: tuple[str, ...]
    """The option plotted along x (one), or the two options of a map."""
    values: tuple[tuple[str, ...], ...]
    """Each option's values as written in the file: the grid's order, or sorted (random)."""
    from_grid: bool
    """Whether the (first) option is a grid's (lines through the means) or drawn (a scatter)."""


def figures(spec: StudySpec, rows: list[dict[str, Any]]) -> list[Figure]:
    """The study's plots: a metrics figure per swept option, then a map per pair of grid
    options (none when no run finished)."""
    ok = tuple(_ok(rows))
    if not ok:
        return []
    methods = tuple(_methods(list(ok)))
    out = [
        Figure(
            f"metrics_{option}.png",
            ok,
            methods,
            (option,),
            (tuple(_axis_values(spec, option, list(ok))),),
            option in spec.grid,
        )
        for option in spec.swept
    ]
    grid = list(spec.grid)
    for i, a in enumerate(grid):
        for b in grid[i + 1 :]:
            va, vb = (tuple(written(v) for v in spec.grid[o]) for o in (a, b))
            out.append(Figure(f"map_{a}__{b}.png", ok, methods, (a, b), (va, vb), True))
    return out


def pyplot() -> Any:
    """matplotlib.pyplot as errors.png draws with it (``agg_pyplot``)."""
    return agg_pyplot()


def warm() -> None:
    """Import matplotlib and draw a throwaway figure (its fonts and caches loaded), so that the
    first real ``draw`` in this process does not wait for them."""
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1], "o-")
    ax.set_title("warm", fontsize=9)
    fig.savefig(io.BytesIO(), dpi=72, **PNG_OPTIONS)
    plt.close(fig)


def draw(figure: Figure) -> bytes:
    """The figure's PNG."""
    plt = pyplot()

    if len(figure.options) == 2:  # a map
        fig, dpi = _heat_map(figure, plt), 90
    else:
        fig, dpi = _metrics(figure, plt), 72
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, **PNG_OPTIONS)
    plt.close(fig)
    return buf.getvalue()


def write_plots(
    spec: StudySpec,
    rows: list[dict[str, Any]],
    out: Path,
    draw_all: Callable[[Sequence[Figure]], list[bytes]] | None = None,
) -> list[str]:
    """Write the plots into out; their file names. draw_all: draws the figures (in their
    order), e.g. on a Dask cluster; by default they are drawn here, one after another."""
    todo = figures(spec, rows)
    pngs = draw_all(todo) if draw_all is not None else [draw(f) for f in todo]
    for f, png in zip(todo, pngs, strict=True):
        (out / f.name).write_bytes(png)
    return [f.name for f in todo]


def _metrics(figure: Figure, plt: Any) -> Any:
    """Every metric against one option: a panel per metric, a line (or scatter) per method."""
    from twin.model.pose_error import AXES
    from twin.study.runs import PLACEMENT_COLUMNS

    ok, methods, (option,), (values,) = figure.rows, figure.methods, figure.options, figure.values
    stats = (("mae", "course MAE"), ("rmse", "course RMSE"), ("steady", "steady"), ("max", "max"))
    extra = [c for c in PLACEMENT_COLUMNS if any(_is_num(r.get(c)) for r in ok)]
    numeric = all(_number(v) is not None for v in values)
    xs = [_number(v) if numeric else i for i, v in enumerate(values)]
    n_rows = len(stats) + (1 if extra else 0)
    fig, axes = plt.subplots(n_rows, 6, figsize=(18, 2.6 * n_rows), squeeze=False)
    panels = [
        (f"{s}_{a}", f"{label} {a.rsplit('_', 1)[0]} [{a.rsplit('_', 1)[1]}]")
        for s, label in stats
        for a in AXES
    ]
    for c in extra:
        name, unit = c.rsplit("_", 1)
        panels.append((c, f"{name.replace('_', ' ')} [{'%' if unit == 'pct' else unit}]"))
    for ax in axes.flat[len(panels) :]:
        ax.axis("off")
    for ax, (col, title) in zip(axes.flat, panels, strict=False):
        for m in methods:
            mine = [r for r in ok if r["method"] == m and _is_num(r.get(col))]
            if figure.from_grid:
                ys = []
                for v in values:
                    sel = [float(r[col]) for r in mine if r[option] == v]
                    ys.append(float(np.mean(sel)) if sel else math.nan)
                ax.plot(xs, ys, "o-", color=_method(m)[1], label=_method(m)[0], ms=3)
            else:
                ax.plot(
                    [float(r[option]) for r in mine],
                    [float(r[col]) for r in mine],
                    "o",
                    color=_method(m)[1],
                    label=_method(m)[0],
                    ms=3,
                )
        # A title at a given height: matplotlib would otherwise measure every tick label's box
        # to place it above them (a quarter of the figure's time).
        ax.set_title(title, fontsize=9, y=1.0, pad=3)
        ax.set_xlabel(axis_label(option), fontsize=7, labelpad=1)
        ax.tick_params(labelsize=7)
        ax.locator_params(axis="y", nbins=4)  # fewer tick labels: text is most of the cost
        if not numeric and figure.from_grid:
            ax.set_xticks(xs, values, rotation=30, fontsize=7)
        else:
            ax.locator_params(axis="x", nbins=5)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(
        f"Every metric against {option}: {option_label(option)[0]} "
        "(mean over seeds and the other options)"
    )
    # Fixed margins: tight_layout would draw every one of the panels' ticks twice more.
    fig.subplots_adjust(left=0.04, right=0.99, bottom=0.07, top=0.92, wspace=0.3, hspace=0.6)
    return fig


def _is_num(v: Any) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def _heat_map(figure: Figure, plt: Any) -> Any:
    """The robustness map of two grid options: a panel per method."""
    ok, methods, (a, b), (va, vb) = figure.rows, figure.methods, figure.options, figure.values
    cells: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for r in ok:
        cells[(r["method"], r[a], r[b])].append(position_rmse(r))
    fig, axes = plt.subplots(1, len(methods), figsize=(4.2 * len(methods), 3.8), squeeze=False)
    grids = {
        m: np.array(
            [[np.mean(cells[(m, x, y)]) if cells[(m, x, y)] else np.nan for x in va] for y in vb]
        )
        for m in methods
    }
    finite = np.concatenate([g[np.isfinite(g)] for g in grids.values()])
    lo, hi = (float(finite.min()), float(finite.max())) if len(finite) else (0.0, 1.0)
    from matplotlib.colors import LogNorm, Normalize

    # A log scale when the methods' errors span decades (a diverging loop beside a good one).
    norm: Normalize = Normalize(lo, hi)
    if lo > 0 and hi / lo > 20:
        norm = LogNorm(max(lo, 1e-3), max(hi, 2e-3))
    for ax, m in zip(axes[0], methods, strict=True):
        g = grids[m]
        im = ax.imshow(g, origin="lower", cmap="viridis", norm=norm, aspect="auto")
        for (iy, ix), v in np.ndenumerate(g):
            if np.isfinite(v):
                bright = norm(v) > 0.6  # viridis turns yellow: dark text there
                ax.text(
                    ix,
                    iy,
                    f"{v:.3g}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="k" if bright else "w",
                )
        ax.set_xticks(range(len(va)), va, rotation=30, fontsize=8)
        ax.set_yticks(range(len(vb)), vb, fontsize=8)
        ax.set_xlabel(axis_label(a))
        ax.set_ylabel(axis_label(b))
        ax.set_title(_method(m)[0], y=1.0)
    # Room on the right for the colour bar and its two-line label (fixed margins, as above).
    fig.subplots_adjust(left=0.08, right=0.82, bottom=0.22, top=0.85, wspace=0.35)
    cax = fig.add_axes((0.84, 0.22, 0.015, 0.63))
    fig.colorbar(im, cax=cax, label="course RMSE of position,\nmean of x, y, z [mm]")
    fig.suptitle(f"Robustness map: {a} x {b}", x=0.45)
    return fig
