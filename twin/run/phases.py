"""The three phases of a run, by number and name (design.md §10)."""

from __future__ import annotations

__all__ = ["SETTLE", "COURSE", "HOLD", "PHASES"]

SETTLE, COURSE, HOLD = 0, 1, 2
"""Settle at the first set-points (not scored), the course (scored), hold at the last ones."""
PHASES = ("settle", "course", "hold")
"""Phase names by phase number."""
