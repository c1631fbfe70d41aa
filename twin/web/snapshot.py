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

__all__ = [
    "LaidPath",
    "TowRibbon",
    "GapMarks",
    "LaidTow",
    "PlacementPlot",
    "SceneSnapshot",
    "PlotData",
    "PanelSnapshot",
]

Vec = NDArray[np.float64]


class LaidPath(NamedTuple):
    """The course as laid so far: true tip positions in F_ref and their errors."""

    points_ref: Vec
    """(K, 3) true head tip in the true F_ref [m]."""
    error_mm: Vec
    """(K,) relative position error norm [mm]."""


class TowRibbon(NamedTuple):
    """One course's tow as laid: its centre line on the part and the deviations along it."""

    laid_ref: Vec
    """(M, 3) laid points on the mandrel, in F_ref [m]."""
    across_ref: Vec
    """(M, 3) unit vectors across the course (b)."""
    normal_ref: Vec
    """(M, 3) outward surface normals (n)."""
    values: dict[str, Vec]
    """Deviation -> (M,) values [mm or deg] (``twin.run.placement.QUANTITIES``)."""


class GapMarks(NamedTuple):
    """Where neighbouring tows of a ply leave a gap or overlap beyond tolerance."""

    start_ref: Vec
    """(G, 3) on the edge of one tow, in F_ref [m]."""
    end_ref: Vec
    """(G, 3) on the facing edge of its neighbour."""
    gap: NDArray[np.bool_]
    """(G,) True for a gap, False for an overlap."""


class LaidTow(NamedTuple):
    """The tows laid so far by the shown method, one ribbon per course, and the ply's marks."""

    ribbons: tuple[TowRibbon, ...]
    """Finished courses, then the one being laid."""
    tolerances: dict[str, float]
    """Deviation -> its tolerance [mm or deg] (``twin.run.placement.tolerances``)."""
    width_m: float
    """Tow width [m]."""
    marks: GapMarks | None
    """Gaps and overlaps beyond tolerance between neighbouring courses (None: none yet)."""


class PlacementPlot(NamedTuple):
    """The deviations of the course being laid, against its arc length, for the placement plot."""

    arc_mm: Vec
    """(M,) arc length along the desired course [mm]."""
    values: dict[str, Vec]
    """Deviation -> (M,) values [mm or deg]."""
    tolerances: dict[str, float]
    """Deviation -> tolerance [mm or deg]."""
    course: int
    """Which course of the ply (1-based)."""
    method: str
    """The method whose tow this is (a registry key)."""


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
    """Changes whenever ``laid`` or ``tow`` does (the scene re-sends them only then)."""
    tow: LaidTow | None
    """The tow as laid on the mandrel (None: no mandrel, or nothing laid yet)."""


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
    method: str
    """The shown method's key (whose errors and dropouts these are)."""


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
    ply_planned: tuple[PlannedCourse, ...]
    """A ply's further courses, planned (empty for a single course)."""
    placement: PlacementPlot | None
    """The shown method's deviations on the course being laid (None: no mandrel or no run)."""
