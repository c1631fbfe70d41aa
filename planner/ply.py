"""A ply: courses laid side by side, each one tow width across the surface from the last.

``offset_course(traj, surface, offset)`` moves every point of a course across it by ``offset``
[m] along b = n x t (n the outward normal, the course's -z_se; t its direction of travel: b points
to the left of travel seen from outside the part), projects the moved points onto the mandrel's
surface, smooths the surface normals there along the new curve and times the result like a
generated course (the same top speed, cosine ramps). It works on any course on any mesh; where the
offset runs off the part the projection keeps it on the nearest surface, and the feasibility
preview says whether the arm can follow. ``ply_courses`` makes the whole ply.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.courses import SurfaceCurve, time_course
from planner.surface import Surface
from planner.trajectory import RelativeTrajectory, TrajectoryError

__all__ = ["offset_course", "ply_courses", "across", "arc_across"]

Vec = NDArray[np.float64]
SMOOTH_M = 0.004
"""Gaussian width of the normal smoothing along the offset curve [m] (facets must not show)."""
RESAMPLE_M = 5e-4
"""Spacing of the points an offset course is built from [m]."""
MAX_COURSES = 20
"""Most courses in one ply."""


def across(traj: RelativeTrajectory) -> tuple[Vec, Vec]:
    """(b, n) per sample: the unit vector across the course (n x t) and the outward normal."""
    R = traj.rotation_matrices()
    n = -R[:, :, 2]
    t = np.gradient(traj.positions, axis=0)
    t -= np.einsum("ij,ij->i", t, n)[:, None] * n
    still = np.linalg.norm(t, axis=1) < 1e-12
    t[still] = R[still, :, 0]
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return np.cross(n, t), n


def _smooth(s: Vec, v: Vec, width: float) -> Vec:
    """v (N, 3) smoothed along arc length s (N,) with a Gaussian of width [m], renormalised."""
    out = np.empty_like(v)
    for i, si in enumerate(s):
        g = np.exp(-0.5 * ((s - si) / width) ** 2)
        out[i] = g @ v
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def arc_across(chord: Vec, n_a: Vec, n_b: Vec) -> Vec:
    """(N,) the distance along the surface between points a chord apart whose outward normals
    are n_a and n_b: the arc of the circle the two normals fit, chord (theta / 2) / sin(theta / 2)
    with theta the angle between them (the chord itself on a flat surface)."""
    c = np.linalg.norm(chord, axis=1)
    cos = np.clip(np.einsum("ij,ij->i", n_a, n_b), -1.0, 1.0)
    half = 0.5 * np.arccos(cos)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(half > 1e-9, half / np.sin(half), 1.0)
    return c * k


def offset_course(
    traj: RelativeTrajectory,
    surface: Surface,
    offset_m: float,
    name: str | None = None,
    steps: int = 8,
) -> RelativeTrajectory:
    """The course moved across itself by offset_m along the surface, on the surface, re-timed.

    The move is made in ``steps`` equal steps, each along the surface's tangent plane at the
    point reached and projected back onto the mesh, so that on a curved part the distance
    covered along the surface is the offset (a single tangent step of w on a tube of radius R
    would land R atan(w / R) away: 2 % short for a 1/4 in tow on a 25 mm tube).
    """
    b, n = across(traj)
    P = traj.positions
    # Resample by arc length (the ramps of a slow course crowd thousands of samples into a
    # millimetre, where tangents from differences would be noise).
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    L = float(s[-1])
    if L < 3 * RESAMPLE_M:
        raise TrajectoryError(f"{traj.name}: a course of {L * 1e3:.2f} mm is too short to offset")
    keep = np.concatenate([[True], np.diff(s) > 1e-9])
    sq = np.linspace(0.0, L, int(np.ceil(L / RESAMPLE_M)) + 1)

    def along(v: Vec, unit: bool) -> Vec:
        out = np.column_stack([np.interp(sq, s[keep], v[keep, k]) for k in range(3)])
        return out / np.linalg.norm(out, axis=1, keepdims=True) if unit else out

    Q, b, n = along(P, False), along(b, True), along(n, True)
    t = np.cross(b, n)  # the course direction (b = n x t)
    normal = n
    for _ in range(steps):
        moved = surface.closest(Q + (offset_m / steps) * b)
        Q, normal = moved.points, moved.normal
        nn = _smooth_open(Q, normal)
        b = np.cross(nn, t - np.einsum("ij,ij->i", t, nn)[:, None] * nn)
        b /= np.linalg.norm(b, axis=1, keepdims=True)
    seg = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    ok = np.concatenate([[True], seg > 1e-6])
    Q, normal = Q[ok], normal[ok]
    if len(Q) < 3:
        raise TrajectoryError(
            f"{traj.name}: offset by {offset_m * 1e3:.2f} mm the course collapses to a point"
        )
    n_s = _smooth_open(Q, normal)
    speed = float(np.max(traj.speed()))
    label = name or f"{traj.name} {offset_m * 1e3:+.2f} mm"
    return time_course(
        SurfaceCurve(Q, n_s), label, speed=speed, dt=float(np.median(np.diff(traj.t)))
    )


def _smooth_open(Q: Vec, normal: Vec) -> Vec:
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
    return _smooth(s, normal, SMOOTH_M)


def ply_courses(
    traj: RelativeTrajectory, surface: Surface, n: int, width_m: float
) -> list[RelativeTrajectory]:
    """n courses: the given one, then each offset by width_m from the one before."""
    if not 1 <= n <= MAX_COURSES:
        raise TrajectoryError(f"ply: the number of courses must be in [1, {MAX_COURSES}], got {n}")
    out = [traj]
    for i in range(1, n):
        out.append(offset_course(out[-1], surface, width_m, name=f"{traj.name} course {i + 1}"))
    return out
