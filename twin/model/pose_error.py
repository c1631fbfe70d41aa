"""Pose errors, one sample or a whole run in the same call (Eq. 35), and their display units.

``pose_error(p_d, p)`` is desired minus actual for pose vectors ``[x, y, z, gamma, beta, alpha]``
[m, rad] with the angle differences wrapped to [-pi, pi). It takes any leading shape: (6,) in the
control laws, (N, 6) in the metrics and reports. ``MM_DEG`` turns such errors into the units of
files and screens, whose per-axis names are ``AXES`` (design.md §2).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["AXES", "MM_DEG", "pose_error", "pose_error_mm_deg"]

Vec = NDArray[np.float64]
AXES = ("x_mm", "y_mm", "z_mm", "gamma_deg", "beta_deg", "alpha_deg")
"""Per-axis names of errors in display units (units in the names)."""
MM_DEG = np.array([1e3, 1e3, 1e3, 180.0 / math.pi, 180.0 / math.pi, 180.0 / math.pi])
"""(6,) factors from [m, rad] to [mm, deg], axis by axis."""


def pose_error(p_d: ArrayLike, p: ArrayLike) -> Vec:
    """p_d - p, shape (..., 6) [m, rad], angle differences wrapped to [-pi, pi) (Eq. 35)."""
    e = np.asarray(p_d, dtype=float) - np.asarray(p, dtype=float)
    e[..., 3:] = (e[..., 3:] + math.pi) % (2.0 * math.pi) - math.pi
    return e


def pose_error_mm_deg(p_d: ArrayLike, p: ArrayLike) -> Vec:
    """``pose_error`` in [mm, mm, mm, deg, deg, deg], shape (..., 6)."""
    return pose_error(p_d, p) * MM_DEG
