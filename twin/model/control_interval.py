"""The control interval: one constant that every default of the twin reads (design.md §10).

The photogrammetry bar samples at most every 30 ms; the loop, the planner's resampling, the
filters, the plant's physics stepping and the web page's pacing all run on that grid.
"""

from __future__ import annotations

__all__ = ["CONTROL_DT"]

CONTROL_DT = 0.03
"""Control interval [s]: the photogrammetry sensor's fastest sample."""
