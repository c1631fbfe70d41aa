"""Error metrics of a run (design.md §10), judged against the truth, per axis, in the paper's units.

Axes: x, y, z in mm and gamma, beta, alpha in deg. Over the **course**: MAE, RMSE (the true root
mean square, never below MAE), standard deviation and max |e|. Over the final second of the
**hold**: the steady error, the mean *signed* error (as Table 2 reports it).

Reduction vs Non-C, as the paper computes it: the mean over x, y, z (and over gamma, beta, alpha)
of the per-axis reductions 1 - m_method / m_NonC, in percent.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.model.pose_error import AXES
from twin.run.phases import COURSE, HOLD

__all__ = [
    "AxisStats",
    "PhaseMasks",
    "phase_masks",
    "error_stats",
    "reduction_pct",
]

Vec = NDArray[np.float64]


class PhaseMasks(NamedTuple):
    """Which samples are scored where."""

    course: NDArray[np.bool_]
    """Samples of the course."""
    steady: NDArray[np.bool_]
    """Samples of the hold's final second."""


def phase_masks(t: Vec, phase: NDArray[np.int_], steady_s: float = 1.0) -> PhaseMasks:
    """Course = the COURSE phase; steady = the HOLD phase within steady_s [s] of the last sample."""
    course = phase == COURSE
    hold = phase == HOLD
    steady = hold & (t > t[-1] - steady_s + 1e-9)
    return PhaseMasks(course, steady)


class AxisStats(NamedTuple):
    """Every metric, each a dict axis -> value (units in the axis names)."""

    mae: dict[str, float]
    rmse: dict[str, float]
    std: dict[str, float]
    max_abs: dict[str, float]
    steady: dict[str, float]

    def as_dict(self) -> dict[str, dict[str, float]]:
        """JSON-ready."""
        return {k: dict(v) for k, v in self._asdict().items()}


def _axes(v: Vec) -> dict[str, float]:
    return {a: float(x) for a, x in zip(AXES, v, strict=True)}


def error_stats(errors: Vec, masks: PhaseMasks) -> AxisStats:
    """Metrics of errors (N, 6) [mm, deg]; NaN rows (no measurement yet) are left out."""
    c = errors[masks.course]
    c = c[np.all(np.isfinite(c), axis=1)]
    s = errors[masks.steady]
    s = s[np.all(np.isfinite(s), axis=1)]
    nan6 = np.full(6, np.nan)
    if len(c):
        mae, rmse = np.mean(np.abs(c), axis=0), np.sqrt(np.mean(c**2, axis=0))
        std, mx = np.std(c, axis=0), np.max(np.abs(c), axis=0)
    else:
        mae = rmse = std = mx = nan6
    steady = np.mean(s, axis=0) if len(s) else nan6
    return AxisStats(_axes(mae), _axes(rmse), _axes(std), _axes(mx), _axes(steady))


def reduction_pct(method: dict[str, float], nonc: dict[str, float]) -> tuple[float, float]:
    """(position, orientation) mean per-axis reduction 1 - m / m_NonC [%] (the paper's way)."""

    def red(keys: tuple[str, ...]) -> float:
        vals = [1.0 - method[k] / nonc[k] for k in keys if nonc[k] > 0 and np.isfinite(nonc[k])]
        return float(100.0 * np.mean(vals)) if vals else float("nan")

    return red(AXES[:3]), red(AXES[3:])
