"""Placement quality: what a run's errors do to the laid tow and to a ply (design.md §10).

Per course sample, the **laid point** is the true roller contact point (the true head tip, F_se's
origin) projected onto the true mandrel surface (its mesh, exactly: ``planner.surface``). The
deviations are expressed in the desired course's surface frame at the foot of the laid point on
the desired path: t along the course (the path's tangent), n the outward surface normal (the
designed head's -z_se, which every generated course sets normal to the part) and b = n x t across
it, in the surface:

* **lateral** (b): where the tow's centre line lands across the course; gaps and overlaps with
  the neighbours come from it;
* **normal** (n): the signed distance of the true tip from the surface: above (lift-off, the
  roller leaves the part once beyond the compaction stroke's half) or into the part (over-
  compaction, a collision beyond the stroke);
* **along-course**: the arc length between the laid point's foot and where the plan wanted the
  head at that instant (a lag along the course lays the tow late, not off its line);
* **fiber angle**: the true head's heading (x_se) turned about n against the designed one
  (right-handed about n, in deg);
* **roller tilt**: the true roller axis (y_se = -b) turned out of the surface about t against
  the designed one (right-handed about t, in deg; one edge of the roller presses harder).

The share of course length within every tolerance is weighted by the desired path's arc length.
A **ply** is several courses laid side by side, each one tow width across from the last;
neighbouring as-laid tow edges give its gaps (positive) and overlaps (negative), measured along
the surface across the course.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from planner.ply import arc_across
from planner.surface import Surface
from twin.model.frames import rot_zyx_many
from twin.model.tow import TowSpec
from twin.run.phases import COURSE

__all__ = [
    "Placement",
    "placement",
    "ply_gaps",
    "PlyGaps",
    "QUANTITIES",
    "TOLERANCED",
    "tolerances",
    "CourseFrame",
    "Deviations",
    "gaps_between",
]

Vec = NDArray[np.float64]
WINDOW_S = 6.0
"""The foot of a laid point is searched within this much of the desired course either side of the
sample's own instant [s]: a closed course must not match its start to its end, and no method here
lags by seconds."""
QUANTITIES = ("lateral_mm", "normal_mm", "along_mm", "fiber_angle_deg", "tilt_deg")
"""The per-sample deviations, with their units, as summary.json and the CSVs name them."""


class Placement(NamedTuple):
    """One course as laid by one method: per course sample, and summed up."""

    k: NDArray[np.int_]
    """(M,) the record's sample index of each course sample."""
    arc_mm: Vec
    """(M,) arc length of the foot along the desired course [mm]."""
    laid_ref: Vec
    """(M, 3) laid points in F_ref [m]."""
    across_ref: Vec
    """(M, 3) the unit vector across the course (b) at each foot, in F_ref."""
    normal_ref: Vec
    """(M, 3) the course's outward surface normal (n) at each foot, in F_ref."""
    values: dict[str, Vec]
    """Deviation name (``QUANTITIES``) -> (M,) values [mm or deg]."""
    within: NDArray[np.bool_]
    """(M,) every tolerance holds at this sample."""
    summary: dict[str, Any]
    """summary.json's ``placement`` of the method."""


def _rotations(poses: Vec) -> Vec:
    """The rotations (N, 3, 3) of poses (N, 6) [m, rad]."""
    return rot_zyx_many(poses[:, 3:])


def _stats(v: Vec) -> dict[str, float]:
    if len(v) == 0:
        return {"mae": math.nan, "rmse": math.nan, "max_abs": math.nan}
    return {
        "mae": float(np.mean(np.abs(v))),
        "rmse": float(np.sqrt(np.mean(v**2))),
        "max_abs": float(np.max(np.abs(v))),
    }


def _surface_frames(P_d: Vec, R_d: Vec) -> tuple[Vec, Vec, Vec]:
    """(t, b, n) of the desired course at each sample: n = -z_se, t the path tangent made
    normal to n (the designed heading where the head stands still), b = n x t."""
    n = -R_d[:, :, 2]
    t = np.gradient(P_d, axis=0) if len(P_d) > 1 else R_d[:, :, 0]
    t = t - np.einsum("ij,ij->i", t, n)[:, None] * n
    norm = np.linalg.norm(t, axis=1)
    still = norm < 1e-9
    t[still] = R_d[still, :, 0]
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(n, t)
    return t, b, n


def _to_segments(p: Vec, a: Vec, d: Vec, dd: Vec, s: NDArray[np.int_]) -> tuple[Vec, Vec, Vec]:
    """For points p (K, 3) and segments s (K,) of the polyline (starts a, steps d, squared lengths
    dd): the squared distances (K,), the nearest points (K, 3) and their fractions along the
    segments (K,)."""
    aa, dv, d2 = a[s], d[s], dd[s]
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.clip(np.einsum("ij,ij->i", p - aa, dv) / d2, 0.0, 1.0)
    f[d2 == 0] = 0.0
    q = aa + f[:, None] * dv
    r = q - p
    return np.einsum("ij,ij->i", r, r), q, f


_FEET_CHUNK = 64
"""Laid points whose windows are searched together (arrays of 64 x 2 windows of segments)."""


def _feet(P: Vec, j0: NDArray[np.int_], P_d: Vec, window: int) -> tuple[Vec, NDArray[np.int_], Vec]:
    """For each laid point P[i] of course sample j0[i], the nearest point on the desired
    polyline's segments within ``window`` samples of j0[i] (the first of equally near ones):
    (foot points, segment index, fraction along the segment).

    Exactly measured are only the segments that can be as near as the segment of the point's own
    sample: a segment lies no nearer than the distance to its midpoint less half its length.
    """
    m = len(P_d)
    if m == 1:
        return np.repeat(P_d, len(P), axis=0), np.zeros(len(P), int), np.zeros(len(P))
    a, d = P_d[:-1], np.diff(P_d, axis=0)
    dd = np.einsum("ij,ij->i", d, d)
    mid, half = a + 0.5 * d, 0.5 * np.sqrt(dd)
    j0 = np.asarray(j0, int)
    lo_all = np.maximum(0, j0 - window)
    hi_all = np.minimum(m - 1, j0 + window)
    own = np.minimum(np.maximum(j0, lo_all), hi_all - 1)  # the point's own segment, in its window
    bound = np.sqrt(_to_segments(P, a, d, dd, own)[0]) + 1e-9  # [m]; the margin covers rounding
    offsets = np.arange(2 * window)
    foot = np.empty_like(P)
    seg = np.empty(len(P), int)
    frac = np.empty(len(P))
    for c in range(0, len(P), _FEET_CHUNK):
        sl = slice(c, c + _FEET_CHUNK)
        lo, p = lo_all[sl], P[sl]
        idx = lo[:, None] + offsets
        valid = idx < hi_all[sl, None]
        idx = np.minimum(idx, m - 2)
        to_mid = p[:, None, :] - mid[idx]
        near = np.sqrt(np.einsum("nwj,nwj->nw", to_mid, to_mid)) - half[idx] <= bound[sl, None]
        cand = valid & near
        cand[np.arange(len(lo)), own[sl] - lo] = True
        rows, cols = np.nonzero(cand)
        d2, q, f = _to_segments(p[rows], a, d, dd, idx[rows, cols])
        dist = np.full(cand.shape, np.inf)
        dist[rows, cols] = d2
        k = np.argmin(dist, axis=1)  # the first nearest, in the window's order
        at = np.full(cand.shape, -1)
        at[rows, cols] = np.arange(len(rows))
        pick = at[np.arange(len(k)), k]
        foot[sl], seg[sl], frac[sl] = q[pick], lo + k, f[pick]
    return foot, seg, frac


class Deviations(NamedTuple):
    """Placement deviations of some course samples."""

    arc_mm: Vec
    """(M,) arc length of each foot along the desired course [mm]."""
    laid_ref: Vec
    """(M, 3) laid points in F_ref [m]."""
    across_ref: Vec
    """(M, 3) unit vector across the course (b) at each foot."""
    normal_ref: Vec
    """(M, 3) the course's outward surface normal (n) at each foot."""
    values: dict[str, Vec]
    """``QUANTITIES`` -> (M,) [mm or deg]."""
    ratio: Vec
    """(M, 4) |deviation| / tolerance for lateral, normal, fiber angle, tilt."""


TOLERANCED = ("lateral_mm", "normal_mm", "fiber_angle_deg", "tilt_deg")
"""The deviations with a tolerance, in the order of ``Deviations.ratio``'s columns."""


def tolerances(tow: TowSpec) -> dict[str, float]:
    """Each toleranced deviation's allowed magnitude (``TOLERANCED``) [mm or deg]."""
    return {
        "lateral_mm": tow.lateral_tol_mm,
        "normal_mm": tow.normal_tol_mm,
        "fiber_angle_deg": tow.fiber_angle_tol_deg,
        "tilt_deg": tow.tilt_tol_deg,
    }


class CourseFrame:
    """A desired course's surface frame along its whole length, to place samples against.

    desired: (M, 6) the desired tip poses of the course samples, in order [m, rad].
    """

    def __init__(self, desired: Vec, surface: Surface, tow: TowSpec, dt: float) -> None:
        self.surface = surface
        self.tow = tow
        d = np.asarray(desired, float)
        self.P_d = d[:, :3]
        self.R_d = _rotations(d)
        self.t_d, self.b_d, self.n_d = _surface_frames(self.P_d, self.R_d)
        steps = np.linalg.norm(np.diff(self.P_d, axis=0), axis=1)
        self.s_d = np.concatenate([[0.0], np.cumsum(steps)])
        self.window = max(2, round(WINDOW_S / dt))
        self.tol = tolerances(tow)

    def __len__(self) -> int:
        return len(self.P_d)

    def deviations(self, j: NDArray[np.int_], true_poses: Vec) -> Deviations:
        """The deviations of course samples j (indices into the course) with true tip poses."""
        j = np.asarray(j, int)
        true_poses = np.asarray(true_poses, float).reshape(-1, 6)
        R_t = _rotations(true_poses)
        near = self.surface.closest(true_poses[:, :3])
        laid = near.points
        foot, seg, frac = _feet(laid, j, self.P_d, self.window)
        j1 = np.minimum(seg + 1, len(self.P_d) - 1)

        def at_foot(v: Vec) -> Vec:
            out = (1 - frac)[:, None] * v[seg] + frac[:, None] * v[j1]
            return out / np.linalg.norm(out, axis=1, keepdims=True)

        t, n = at_foot(self.t_d), at_foot(self.n_d)
        t = t - np.einsum("ij,ij->i", t, n)[:, None] * n
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        b = np.cross(n, t)
        s_foot = self.s_d[seg] + frac * (self.s_d[j1] - self.s_d[seg])
        heading, roller = at_foot(self.R_d[:, :, 0]), at_foot(self.R_d[:, :, 1])
        fiber = _turned(R_t[:, :, 0], n, heading)
        # The roller axis is y_se = -b: turned about t by a, -y_se gains sin(a) along n.
        tilt = np.arcsin(np.clip(-np.einsum("ij,ij->i", R_t[:, :, 1], n), -1, 1)) - np.arcsin(
            np.clip(-np.einsum("ij,ij->i", roller, n), -1, 1)
        )
        values = {
            "lateral_mm": np.einsum("ij,ij->i", laid - foot, b) * 1e3,
            "normal_mm": near.distance * 1e3,
            "along_mm": (s_foot - self.s_d[np.clip(j, 0, len(self.s_d) - 1)]) * 1e3,
            "fiber_angle_deg": np.degrees(fiber),
            "tilt_deg": np.degrees(tilt),
        }
        ratio = np.stack([np.abs(values[q]) / self.tol[q] for q in TOLERANCED], axis=1)
        return Deviations(s_foot * 1e3, laid, b, n, values, ratio)


def _turned(v: Vec, axis: Vec, ref: Vec) -> Vec:
    """Angle from ref to v turned about axis, both projected normal to it [rad]."""
    vp = v - np.einsum("ij,ij->i", v, axis)[:, None] * axis
    rp = ref - np.einsum("ij,ij->i", ref, axis)[:, None] * axis
    return np.arctan2(np.einsum("ij,ij->i", np.cross(rp, vp), axis), np.einsum("ij,ij->i", rp, vp))


def placement(
    p_rs_d: Vec,
    p_rs_true: Vec,
    phase: NDArray[np.int_],
    surface: Surface,
    tow: TowSpec,
    dt: float,
) -> Placement:
    """Placement deviations of one run's course samples (poses in F_ref [m, rad])."""
    k = np.flatnonzero(np.asarray(phase) == COURSE)
    frame = CourseFrame(np.asarray(p_rs_d, float)[k], surface, tow, dt)
    dev = frame.deviations(np.arange(len(k)), np.asarray(p_rs_true, float)[k])
    within = np.all(dev.ratio <= 1.0, axis=1)
    ds = np.gradient(frame.s_d) if len(k) > 1 else np.ones(len(k))
    weight = ds if ds.sum() > 0 else np.ones_like(ds)
    total = weight.sum()
    summary: dict[str, Any] = {q: _stats(dev.values[q]) for q in QUANTITIES}

    def share(mask: NDArray[np.bool_]) -> float:
        return float(100.0 * weight[mask].sum() / total) if len(k) and total > 0 else math.nan

    nrm = dev.values["normal_mm"]
    summary["within_tolerance_pct"] = share(within)
    summary["lift_off_pct"] = share(nrm > tow.normal_tol_mm)
    summary["into_part_pct"] = share(nrm < -tow.normal_tol_mm)
    tilt = np.radians(dev.values["tilt_deg"])
    summary["roller_edge_press_mm"] = (
        float(max(tow.edge_press_mm(float(a)) for a in tilt)) if len(k) else math.nan
    )
    summary["worst"] = None
    if len(k):
        worst = int(np.argmax(dev.ratio.max(axis=1)))
        what = TOLERANCED[int(np.argmax(dev.ratio[worst]))]
        summary["worst"] = {
            "sample": int(k[worst]),
            "arc_length_mm": float(dev.arc_mm[worst]),
            "quantity": what,
            "value": float(dev.values[what][worst]),
            "tolerance": float(frame.tol[what]),
        }
    return Placement(
        k, dev.arc_mm, dev.laid_ref, dev.across_ref, dev.normal_ref, dev.values, within, summary
    )


class PlyGaps(NamedTuple):
    """Gaps and overlaps between neighbouring courses of a ply, as laid."""

    gap_mm: list[Vec]
    """Per pair (i, i + 1): the gap along course i's laid points [mm] (negative: overlap; NaN where
    course i + 1 does not run beside it)."""
    summary: dict[str, Any]
    """summary.json's ``ply`` of the method."""


def gaps_between(
    laid_a: Vec, across_a: Vec, normal_a: Vec, laid_b: Vec, normal_b: Vec, width_m: float
) -> tuple[Vec, Vec]:
    """Gap [mm] along course A's laid points to the tow of course B beside it (B one tow width
    along +b of A; negative: overlap; NaN where B does not run beside A), and the nearest point
    of B's laid centre line to each point of A (M, 3)."""
    if len(laid_a) == 0 or len(laid_b) < 2:
        return np.full(len(laid_a), np.nan), np.zeros_like(laid_a)
    from scipy.spatial import cKDTree  # here: a third of a second to import, needed after the run

    _, j = cKDTree(laid_b).query(laid_a)
    # Refine on B's two segments at the nearest point.
    best = np.full(len(laid_a), np.inf)
    Q = np.zeros_like(laid_a)
    for dj in (-1, 0):
        i0 = np.clip(j + dj, 0, len(laid_b) - 2)
        a, d = laid_b[i0], laid_b[i0 + 1] - laid_b[i0]
        dd = np.einsum("ij,ij->i", d, d)
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.clip(np.einsum("ij,ij->i", laid_a - a, d) / dd, 0, 1)
        f[dd == 0] = 0
        q = a + f[:, None] * d
        dist = np.linalg.norm(q - laid_a, axis=1)
        better = dist < best
        best[better], Q[better] = dist[better], q[better]
    off = Q - laid_a
    across = np.einsum("ij,ij->i", off, across_a)
    beside = np.abs(across) > 0.5 * np.linalg.norm(off, axis=1)  # B runs beside, not ahead
    # Along the surface, not the chord: on a 25 mm tube a tow width's chord is 0.2 % short.
    g = (np.sign(across) * arc_across(off, normal_a, normal_b[j]) - width_m) * 1e3
    g[~beside] = np.nan
    return g, Q


def ply_gaps(courses: list[Placement], tow: TowSpec) -> PlyGaps:
    """Gaps and overlaps of the as-laid tow edges of neighbouring courses (course i + 1 lies one
    tow width along +b of course i)."""
    w = tow.tow_width_mm * 1e-3
    gaps: list[Vec] = []
    weights: list[Vec] = []
    for A, B in zip(courses[:-1], courses[1:], strict=True):
        g, _ = gaps_between(A.laid_ref, A.across_ref, A.normal_ref, B.laid_ref, B.normal_ref, w)
        gaps.append(g)
        arc = A.arc_mm
        weights.append(np.gradient(arc) if len(arc) > 1 else np.ones(len(arc)))
    all_g = np.concatenate(gaps) if gaps else np.zeros(0)
    all_w = np.abs(np.concatenate(weights)) if weights else np.zeros(0)
    ok = np.isfinite(all_g)
    within = ok & (all_g <= tow.gap_tol_mm) & (all_g >= -tow.overlap_tol_mm)
    total = all_w[ok].sum()
    summary = {
        "courses": len(courses),
        "max_gap_mm": float(max(0.0, np.max(all_g[ok]))) if ok.any() else math.nan,
        "max_overlap_mm": float(max(0.0, -np.min(all_g[ok]))) if ok.any() else math.nan,
        "within_gap_overlap_pct": float(100.0 * all_w[within].sum() / total)
        if total > 0
        else math.nan,
        "per_course": [c.summary["within_tolerance_pct"] for c in courses],
    }
    return PlyGaps(gaps, summary)
