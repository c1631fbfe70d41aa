"""The stability check of design.md §9: the paper's conditions (Eq. 39-51) and the real recursion.

The paper writes the closed loop as e_r(k+1) = mu_1 + mu_2 e_r(k) with (gains as scalars times I)
    mu_2 = -J_w (k_s1 (inv(J_w) lambda + 2 inv(J_w)) + k_s2)          (Eq. 41)
    mu_4 = (inv(J_w) lambda + I) mu_2 - I                              (Eq. 44)
and proves stability when 2 mu_2^T mu_2 - I and 2 mu_4^T mu_4 - I are negative definite. The proof
is loose (mu_4 mixes units through inv(J_w) lambda), so we also report what a user can trust: the
spectral radius of the error recursion of the law as built. With every task term through inv(J_w)
and F_ref still, J_w cancels and each axis obeys
    e(k+1) = (1 - k_s1 (1 + lambda) - k_s2) e(k) + k_s1 e(k-1),
stable iff both roots of z^2 - a z - k_s1 lie inside the unit circle.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains
from twin.control.pblf import J_w
from twin.kinematics.serial import arm_fk
from twin.model.cell import Cell
from twin.model.control_interval import CONTROL_DT
from twin.model.frames import pose_from_T

__all__ = ["StabilityReport", "stability_check", "stability_at_home"]

Vec = NDArray[np.float64]


class StabilityReport(NamedTuple):
    """Verdicts of both checks at one pose."""

    paper_conditions_hold: bool
    """Both 2 mu^T mu - I negative definite (Eq. 45-51)."""
    mu2_margin: float
    """-(largest eigenvalue of 2 mu_2^T mu_2 - I): > 0 means negative definite, by that margin."""
    mu4_margin: float
    """-(largest eigenvalue of 2 mu_4^T mu_4 - I)."""
    spectral_radius: float
    """Largest |root| of the law's real error recursion [-]."""
    recursion_stable: bool
    """spectral_radius < 1."""
    lag_per_speed_s: float
    """Steady lag of the published law per unit of unfed relative speed [s]: e / v = dt / (k_s1
    lambda + k_s2) (design.md §9; 0.41 s for the sim gains, 8.2 mm at 20 mm/s)."""


def stability_check(gains: Gains, J_w: Vec, dt: float = CONTROL_DT) -> StabilityReport:
    """Both checks for a gain set at a pose whose task Jacobian is J_w (6, 6); dt [s]."""
    g = gains
    J = np.asarray(J_w, dtype=float)
    Jinv = np.linalg.pinv(J)
    eye = np.eye(6)
    mu2 = -J @ (g.k_s1 * (Jinv * g.lam + 2.0 * Jinv) + g.k_s2 * eye)  # Eq. 41 as printed
    mu4 = (Jinv * g.lam + eye) @ mu2 - eye  # Eq. 44
    m2 = float(np.max(np.linalg.eigvalsh(2.0 * mu2.T @ mu2 - eye)))
    m4 = float(np.max(np.linalg.eigvalsh(2.0 * mu4.T @ mu4 - eye)))
    a = 1.0 - g.k_s1 * (1.0 + g.lam) - g.k_s2
    roots = np.roots([1.0, -a, -g.k_s1])
    rho = float(np.max(np.abs(roots)))
    denom = g.k_s1 * g.lam + g.k_s2
    lag = dt / denom if denom > 0 else float("inf")
    return StabilityReport(m2 < 0 and m4 < 0, -m2, -m4, rho, rho < 1.0, lag)


def stability_at_home(cell: Cell, gains: Gains) -> StabilityReport:
    """``stability_check`` with the task Jacobian of the arm at its home configuration."""
    q = np.array(cell.arm.home_q)
    T = arm_fk(cell.arm, cell.head, q)
    return stability_check(gains, J_w(cell, q, T[:3, :3], pose_from_T(T)))
