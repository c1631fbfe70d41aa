"""Built-in relative trajectories (design.md §8) and the timing shared by every generated course.

A course is a curve on the mandrel's surface with its outward normal. The head frame F_se sits on
it with z_se = -normal (compaction into the surface), x_se = the travel direction (fiber) and
y_se = z_se x x_se. Timing: the head accelerates with a cosine ramp to the course speed, runs at
it, and slows the same way to a stop (no step in velocity, acceleration <= pi v / (2 T_ramp)).

* ``semicircle``: once round the D-prism's outline (flat side + fillets + half circle), starting
  where the flat side meets the round part, at one height inside [z_min, z_max], 0.02 m/s.
* ``y_shape``: on the Y tube. A-B: a constant-pitch helix along F_ref's -y on the trunk, over its
  upper half (the stage and platform block the underside from the head); B-C: a curve that eases
  the helix out to the right side of the tube and follows the bend; C-D: a line along the right
  branch.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from planner.mandrels import DPrism, YShape
from planner.trajectory import RelativeTrajectory, TrajectoryError
from twin.model.control_interval import CONTROL_DT
from twin.model.rotation_arrays import zyx_from_matrices

__all__ = [
    "SurfaceCurve",
    "time_course",
    "semicircle",
    "y_shape",
    "builtin_trajectory",
    "BUILTIN_TRAJECTORIES",
]

Vec = NDArray[np.float64]
PAPER_SPEED = 0.02
"""Course speed of the paper's scenarios [m/s]."""


class SurfaceCurve(NamedTuple):
    """A course on a surface, densely sampled."""

    p: Vec
    """(N, 3) points in F_ref [m]."""
    normal: Vec
    """(N, 3) unit outward surface normals."""


def _frames(p: Vec, normal: Vec) -> Vec:
    """(N, 3, 3) R_ref_se: x along the travel direction (made normal to n), z = -n."""
    t = np.gradient(p, axis=0)
    t -= np.einsum("ij,ij->i", t, normal)[:, None] * normal
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    z = -normal
    y = np.cross(z, t)
    return np.stack([t, y, z], axis=2)


def time_course(
    curve: SurfaceCurve,
    name: str,
    speed: float = PAPER_SPEED,
    ramp_s: float = 1.0,
    dt: float = CONTROL_DT,
) -> RelativeTrajectory:
    """Sample a surface curve in time: cosine speed ramps of ramp_s [s], cruise at speed [m/s]."""
    if not (speed > 0 and ramp_s >= 0 and dt > 0):
        raise TrajectoryError(
            f"{name}: speed and dt must be > 0 and ramp >= 0 (got {speed}, {ramp_s}, {dt})"
        )
    seg = np.linalg.norm(np.diff(curve.p, axis=0), axis=1)
    s_curve = np.concatenate([[0.0], np.cumsum(seg)])
    L = float(s_curve[-1])
    if L <= 0:
        raise TrajectoryError(f"{name}: the course has zero length")
    # Each cosine ramp covers speed * ramp / 2 of path; shorten the ramps if the course is short.
    Tr = min(ramp_s, L / speed)
    T = L / speed + Tr  # cruise time L / v - Tr, plus the two ramps
    n = int(math.ceil(T / dt)) + 1
    t = dt * np.arange(n, dtype=np.float64)

    def s_of(tq: Vec) -> Vec:
        out = np.empty_like(tq)
        if Tr > 0:
            a = tq < Tr
            out[a] = speed * (tq[a] / 2 - Tr / (2 * math.pi) * np.sin(math.pi * tq[a] / Tr))
        else:
            a = np.zeros_like(tq, bool)
        c = (tq >= Tr) & (tq <= T - Tr)
        out[c] = speed * Tr / 2 + speed * (tq[c] - Tr)
        d = tq > T - Tr
        td = np.minimum(T - tq[d], Tr)
        out[d] = (
            L - speed * (td / 2 - Tr / (2 * math.pi) * np.sin(math.pi * td / Tr)) if Tr > 0 else L
        )
        return np.clip(out, 0.0, L)

    s = s_of(t)
    R_fine = _frames(curve.p, curve.normal)
    pos = np.column_stack([np.interp(s, s_curve, curve.p[:, k]) for k in range(3)])
    # Orientation: interpolate the frame's columns and re-orthonormalise (dense curve: tiny steps).
    Rk = np.stack(
        [
            np.column_stack([np.interp(s, s_curve, R_fine[:, i, j]) for j in range(3)])
            for i in range(3)
        ],
        axis=1,
    )
    U, _, Vt = np.linalg.svd(Rk)
    Rk = U @ Vt
    ang = zyx_from_matrices(Rk)
    return RelativeTrajectory(t, np.hstack([pos, np.unwrap(ang, axis=0)]), name)


def semicircle(
    height: float = 0.255,
    d: DPrism | None = None,
    speed: float = PAPER_SPEED,
    dt: float = CONTROL_DT,
) -> RelativeTrajectory:
    """The paper's semicircle (design.md §8): once round the D-prism at ``height`` [m] in F_ref, head normal to the wall."""
    d = d or DPrism()
    if not 0.0 < height < d.top_z:
        raise TrajectoryError(
            f"semicircle: height {height} m must lie on the prism (0 .. {d.top_z} m)"
        )
    o = d.outline(ds=2e-4)
    p = np.column_stack([o.p, np.full(len(o.s), height)])
    normal = np.column_stack([o.n, np.zeros(len(o.s))])
    return time_course(SurfaceCurve(p, normal), "semicircle", speed=speed, dt=dt)


def y_shape(
    y: YShape | None = None,
    helix_y: tuple[float, float] = (-0.04, -0.09),
    helix_psi_deg: tuple[float, float] = (-45.0, 45.0),
    branch_psi_deg: float = 75.0,
    branch_run: float = 0.08,
    speed: float = PAPER_SPEED,
    dt: float = CONTROL_DT,
) -> RelativeTrajectory:
    """The paper's Y-shape course on the Y tube (design.md §8).

    psi is the angle round the tube from its top towards the right side (normal = cos psi z +
    sin psi right). A-B: psi grows linearly from helix_psi_deg[0] to [1] while the spine advances
    from y = helix_y[0] to [1] (constant pitch). B-C: psi eases (continuous slope) to branch_psi_deg
    by the fork, then holds through the bend. C-D: branch_run [m] along the right branch.
    """
    y = y or YShape()
    sp = y.spine(ds=2e-4)
    r = y.tube_radius
    s0 = y.trunk_start_y - helix_y[0]  # spine arc length of A (the trunk runs along -y)
    sB = y.trunk_start_y - helix_y[1]
    s_fork = y.trunk_start_y - y.fork_y
    s_bend_end = s_fork + y.bend_radius * math.radians(y.branch_angle_deg)
    sD = s_bend_end + branch_run
    if not (0 <= s0 < sB < s_fork and sD <= sp.s[-1] + 1e-9):
        raise TrajectoryError(
            "y_shape: the course does not fit the tube (check helix_y and branch_run)"
        )
    p0, p1 = (math.radians(v) for v in helix_psi_deg)
    pc = math.radians(branch_psi_deg)
    k = (p1 - p0) / (sB - s0)  # helix rate [rad/m]
    # Ease from slope k at B to slope 0 at the fork: psi = p1 + k u - k u^2 / (2 Le) reaches
    # p1 + k Le / 2; choose Le so that this is pc.
    Le = 2 * (pc - p1) / k
    if not 0 < Le <= s_fork - sB + 1e-12:
        raise TrajectoryError(
            "y_shape: cannot ease from the helix to the branch angle before the fork"
        )
    sel = (sp.s >= s0) & (sp.s <= sD)
    s = sp.s[sel]
    psi = np.where(
        s <= sB,
        p0 + k * (s - s0),
        np.where(s <= sB + Le, p1 + k * (s - sB) - k * (s - sB) ** 2 / (2 * Le), pc),
    )
    up = np.array([0.0, 0.0, 1.0])
    normal = np.cos(psi)[:, None] * up + np.sin(psi)[:, None] * sp.n[sel]
    # On a bend the tube surface at angle psi is the spine point plus r times that normal.
    p = sp.p[sel] + r * normal
    return time_course(SurfaceCurve(p, normal), "y_shape", speed=speed, dt=dt)


BUILTIN_TRAJECTORIES = {"semicircle": ("d_prism", semicircle), "y_shape": ("y_shape", y_shape)}
"""Built-in course name -> (its mandrel, its builder)."""


def builtin_trajectory(
    name: str, dt: float = CONTROL_DT, speed: float = PAPER_SPEED
) -> RelativeTrajectory:
    """A built-in course by name (``semicircle`` or ``y_shape``) sampled at dt [s], run at
    speed [m/s] (with the same ramps at its ends)."""
    if name not in BUILTIN_TRAJECTORIES:
        raise TrajectoryError(
            f"unknown built-in trajectory {name!r}; choose one of {', '.join(BUILTIN_TRAJECTORIES)}"
        )
    return BUILTIN_TRAJECTORIES[name][1](dt=dt, speed=speed)  # type: ignore[operator]
