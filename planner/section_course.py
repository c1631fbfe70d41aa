"""Course generator: cut a mandrel with a plane and turn the section into a relative trajectory.

For a user who has a mandrel but no path: ``course_from_section(mesh, origin, normal)`` intersects
the mesh (in F_ref) with the plane through ``origin`` [m] with normal ``normal``, chains the cut
segments into curves, keeps the longest (closed or open), and follows it at the given speed with
the head normal to the surface (z_se = -surface normal, x_se along the curve), using the same
cosine speed ramps as the built-in courses.

Surface normals come from the faces the curve crosses, smoothed along the curve with a Gaussian of
``smooth_m`` (a faceted cylinder's normals step by 360/n deg per facet; the head must not).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.courses import PAPER_SPEED, SurfaceCurve, time_course
from planner.mandrels import as_trimesh
from planner.trajectory import RelativeTrajectory, TrajectoryError
from twin.model.control_interval import CONTROL_DT
from twin.model.triangles import Triangles

__all__ = ["section_curves", "course_from_section"]

Vec = NDArray[np.float64]


def section_curves(
    triangles: Triangles, origin: ArrayLike, normal: ArrayLike
) -> list[tuple[Vec, Vec, bool]]:
    """Chains of the plane section: [(points (N, 3), face normals (N-1, 3), closed)], longest first."""
    import trimesh.intersections

    mesh = as_trimesh(triangles)
    n = np.asarray(normal, dtype=float)
    if not (n.shape == (3,) and np.all(np.isfinite(n)) and np.linalg.norm(n) > 0):
        raise TrajectoryError(
            f"section: plane normal must be a finite non-zero 3-vector, got {n.tolist()}"
        )
    segs, faces = trimesh.intersections.mesh_plane(
        mesh, n / np.linalg.norm(n), np.asarray(origin, float), return_faces=True
    )
    if len(segs) == 0:
        lo, hi = np.round(np.asarray(mesh.bounds, float) * 1e3, 1)
        raise TrajectoryError(
            f"section: the plane through {np.round(np.asarray(origin, float) * 1e3, 1).tolist()} mm "
            f"with normal {np.round(n, 3).tolist()} does not cut the mandrel, which spans "
            f"{lo.tolist()} to {hi.tolist()} mm in F_ref; move the plane into the part"
        )
    fn = mesh.face_normals[faces]
    tol = 1e-7 * max(1.0, float(mesh.scale))
    keys = [tuple(np.round(p / tol).astype(np.int64)) for p in segs.reshape(-1, 3)]
    ends: dict[tuple[int, ...], list[int]] = {}
    for i, k in enumerate(keys):
        ends.setdefault(k, []).append(i // 2)
    used = np.zeros(len(segs), bool)
    chains = []
    for start in range(len(segs)):
        if used[start]:
            continue
        used[start] = True
        pts = [segs[start, 0], segs[start, 1]]
        nrm = [fn[start]]
        # Grow forwards from the end, then backwards from the start.
        for forward in (True, False):
            while True:
                tip = pts[-1] if forward else pts[0]
                k = tuple(np.round(tip / tol).astype(np.int64))
                nxt = next((j for j in ends.get(k, []) if not used[j]), None)
                if nxt is None:
                    break
                used[nxt] = True
                a, b = segs[nxt]
                other = b if tuple(np.round(a / tol).astype(np.int64)) == k else a
                if forward:
                    pts.append(other)
                    nrm.append(fn[nxt])
                else:
                    pts.insert(0, other)
                    nrm.insert(0, fn[nxt])
        P = np.array(pts)
        closed = bool(np.linalg.norm(P[0] - P[-1]) < 10 * tol) and len(P) > 3
        chains.append((P, np.array(nrm), closed))
    chains.sort(key=lambda c: -float(np.sum(np.linalg.norm(np.diff(c[0], axis=0), axis=1))))
    return chains


def course_from_section(
    mesh: Triangles,
    origin: ArrayLike,
    normal: ArrayLike,
    *,
    speed: float = PAPER_SPEED,
    dt: float = CONTROL_DT,
    smooth_m: float = 0.004,
    reverse: bool = False,
    name: str = "section",
) -> RelativeTrajectory:
    """A relative trajectory along the longest curve of a plane section of the mandrel (F_ref)."""
    P, FN, closed = section_curves(mesh, origin, normal)[0]
    seg_len = np.linalg.norm(np.diff(P, axis=0), axis=1)
    keep = np.concatenate([[True], seg_len > 1e-12])
    P, FN = P[keep], FN[keep[1:]]
    if len(P) < 2:
        raise TrajectoryError(
            f"{name}: the section is a single point; move the plane into the part"
        )
    if reverse:
        P, FN = P[::-1], FN[::-1]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    L = float(s[-1])
    if L < 0.01:
        raise TrajectoryError(
            f"{name}: the section is only {L * 1e3:.1f} mm long; a course needs at least 10 mm"
        )
    # Dense resampling (0.5 mm) of points; segment normals live at segment midpoints.
    sq = np.linspace(0.0, L, max(3, int(math.ceil(L / 5e-4)) + 1))
    p = np.column_stack([np.interp(sq, s, P[:, k]) for k in range(3)])
    s_mid = 0.5 * (s[1:] + s[:-1])
    w = seg_len[keep[1:]] if len(seg_len[keep[1:]]) == len(FN) else np.ones(len(FN))
    # Gaussian smoothing of the face normals along the curve (wrapping round for a closed curve).
    nq = np.zeros((len(sq), 3))
    for i, si in enumerate(sq):
        d = s_mid - si
        if closed:
            d = (d + L / 2) % L - L / 2
        g = w * np.exp(-0.5 * (d / smooth_m) ** 2)
        nq[i] = g @ FN
    norm = np.linalg.norm(nq, axis=1)
    if np.any(norm < 1e-9):
        n_hat = np.asarray(normal, float) / np.linalg.norm(normal)
        along = np.asarray(mesh.vertices) @ n_hat * 1e3
        at = float(np.asarray(origin, float) @ n_hat) * 1e3
        across = abs(n_hat[2]) > 0.99  # already across the built-in parts' axis
        fix = (
            f"move the plane to another place along its normal: the part spans "
            f"{along.min():.0f} to {along.max():.0f} mm that way and this cut is at {at:.0f} mm"
            if across
            else "cut across its axis (for the built-in parts, normal 0, 0, 1)"
        )
        raise TrajectoryError(
            f"{name}: the surface normal is undefined along the section: faces closer than "
            f"{smooth_m * 1e3:.0f} mm face opposite ways there (a knife edge, a plane that "
            f"slices a thin wall, or where two branches meet); {fix}"
        )
    nq /= norm[:, None]
    return time_course(SurfaceCurve(p, nq), name, speed=speed, dt=dt)
