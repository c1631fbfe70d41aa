"""What the simulation thread publishes for the page: immutable snapshots, never live objects.

The session (the one thread that owns pybullet) builds a ``SceneSnapshot`` per scene frame and a
``PanelSnapshot`` per panel update; the scene and the panel only copy them into viser handles
(design.md §14). Arrays in a snapshot are fresh copies: nothing in it changes after it is made.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.plant.plant import PartPoses
from twin.run.course import PlannedCourse
from twin.run.scenario import Scenario

__all__ = ["LaidPath", "SceneSnapshot", "PlotData", "PanelSnapshot"]

Vec = NDArray[np.float64]


class LaidPath(NamedTuple):
    """The course as laid so far: true tip positions in F_ref and their errors."""

    points_ref: Vec
    """(K, 3) true head tip in the true F_ref [m]."""
    error_mm: Vec
    """(K,) relative position error norm [mm]."""


class SceneSnapshot(NamedTuple):
    """One frame of the 3D scene, all in F_pb."""

    parts: PartPoses
    """Every visible part of the shown cell."""
    T_pb_se: Vec
    """(4, 4) the head tip."""
    T_pb_sb_true: Vec
    """(4, 4) the arm's true base (beside its nominal one, the calibration error)."""
    reflectors_pb: Vec
    """(N, 3) where the reflectors truly are: platform's, then head's [m]."""
    reflectors_seen: NDArray[np.bool_] | None
    """(N,) which both cameras saw in the last measurement (None: nothing measured yet)."""
    ghosts: dict[str, Vec]
    """Method key -> (4, 4) head tip of the methods not shown (Compare)."""
    laid: LaidPath | None
    """The laid course of the shown method (None: nothing laid)."""
    laid_version: int
    """Changes whenever ``laid`` does (the scene re-sends the path only then)."""


class PlotData(NamedTuple):
    """Rolling buffers of the shown method, in display units."""

    t: Vec
    """(K,) simulated time [s]."""
    relative_mm_deg: Vec
    """(K, 6) relative error [mm, deg]."""
    leader_mm_deg: Vec
    """(K, 6) leader error [mm, deg]."""
    dropout: NDArray[np.bool_]
    """(K, 2) platform and head measurement lost."""
    norm_mm: dict[str, Vec]
    """Method key -> (K,) relative position error norm [mm] (every method in Compare)."""


class PanelSnapshot(NamedTuple):
    """What the panel shows besides the scene."""

    status: str
    """The status line."""
    plots: PlotData | None
    """Plot buffers (None: nothing run yet)."""
    planned: PlannedCourse | None
    """The loaded course with its plan and feasibility preview."""
    summary: dict[str, Any] | None
    """The finished run's summary.json document."""
    downloads: dict[str, bytes]
    """File name -> bytes offered for download (summary.json, runs.zip)."""
    scenario: Scenario
    """The scenario of the loops now built (errors, gains, seed)."""
    method: str
    """The method setting they were built for (a key, or 'compare')."""
    running: bool
    """The loops are stepping."""
    preview_k: int
    """The plan sample the preview posed last."""
    playing_plan: bool
    """The plan preview is playing."""
