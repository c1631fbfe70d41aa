"""Offline trajectory planning, OTP (Sec. 3.3, Algorithm 1, Eq. 19-25 and 29-31).

From the relative trajectory p^d_r,s(k) (head tip in F_ref) it plans the stage angle theta_d(k)
and the leader pose p_d,p(k) = [x_p, y_p, z_p, gamma_p, beta_p, alpha_p] in F_pb:

* Eq. 19 (stage): theta_d(k) = unwrap(atan2(y_r, x_r)) + offset; with Eq. 17's Rz(theta)^T this
  turns the manufacturing point to azimuth -offset in F_pe (offset 0: towards the follower at +x).
  Where x_r = y_r = 0 the previous value is held. Continuous over any number of turns.
* Eq. 29: x_p = y_p = gamma_p = alpha_p = 0.  Eq. 31: z_p(0) = z_0, beta_p(0) = 0.
* Eq. 30: phi(k) = angle between the head's z axis and F_ref's z axis.
* Eq. 23: phi_m = phi - pi/2.  Eq. 22: beta_delta(k) = sgn(phi_m(k)) (phi(k) - phi(k-1)).
  Eq. 24: dz(k) = z_r(k) - z_r(k-1).
  Eq. 20: beta_p(k) = beta_p(k-1) + k_t1 beta_delta(k) under Eq. 25's condition
  |beta_p(k-1)| < beta_max and phi_min < |phi_m(k)|;
  Eq. 21: z_p(k) = z_p(k-1) - k_t2 dz(k) + k_t3 beta_delta(k) when z_min < |z_r(k)| < z_max;
  otherwise the previous value is held.

One choice of ours: the beta condition is tested on beta_p(k-1), so as printed one step could carry
beta_p past beta_max; we clip it to [-beta_max, beta_max] so the limit always holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from planner.trajectory import RelativeTrajectory, TrajectoryError

__all__ = ["OtpParams", "Plan", "plan_otp"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class OtpParams:
    """Algorithm 1's parameters; defaults are the paper's (Sec. 4)."""

    k_t1: float = 0.020
    """Gain of beta_p on the head's tilt change [-]."""
    k_t2: float = 0.015
    """Gain of z_p on the course's height change [-]."""
    k_t3: float = 0.032
    """Gain of z_p on the head's tilt change [m/rad]."""
    beta_max: float = 0.26
    """Leader tilt limit [rad]."""
    phi_min: float = 0.087
    """Smallest |phi_m| at which the leader tilts [rad]."""
    z_min: float = 0.23
    """Lower bound of the height window in which z_p adapts [m]."""
    z_max: float = 0.28
    """Upper bound of the height window [m]."""
    z_0: float = 0.30
    """Leader height at the start, z_p(0) [m] (the 6-RSS home height)."""
    theta_offset: float = 0.0
    """Constant added to Eq. 19's azimuth [rad]; 0 turns the point towards the follower (+x)."""

    def __post_init__(self) -> None:
        for name in (
            "k_t1",
            "k_t2",
            "k_t3",
            "beta_max",
            "phi_min",
            "z_min",
            "z_max",
            "z_0",
            "theta_offset",
        ):
            if not math.isfinite(getattr(self, name)):
                raise TrajectoryError(f"OTP: parameter {name} must be finite")
        if not 0 <= self.z_min < self.z_max:
            raise TrajectoryError(f"OTP: need 0 <= z_min < z_max, got {self.z_min}, {self.z_max}")
        if self.beta_max < 0 or self.phi_min < 0:
            raise TrajectoryError("OTP: beta_max and phi_min must be >= 0")


class Plan(NamedTuple):
    """OTP's output, one row per sample of the relative trajectory."""

    t: Vec
    """(N,) time [s]."""
    theta_d: Vec
    """(N,) stage angle [rad], continuous (unwrapped)."""
    p_dp: Vec
    """(N, 6) leader pose [x, y, z, gamma, beta, alpha] in F_pb [m, rad]."""
    phi: Vec
    """(N,) Eq. 30's head tilt phi [rad]."""
    beta_adapting: NDArray[np.bool_]
    """(N,) whether beta_p's update condition held at k."""
    z_adapting: NDArray[np.bool_]
    """(N,) whether z_p's update condition held at k."""


def plan_otp(traj: RelativeTrajectory, params: OtpParams | None = None) -> Plan:
    """Algorithm 1 over a relative trajectory (sampled at the control interval)."""
    prm = params or OtpParams()
    p = traj.poses
    n = len(traj)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    # Eq. 19: unwrapped azimuth, holding the previous value on the axis.
    az = np.empty(n)
    prev = 0.0
    for k in range(n):
        if abs(x[k]) < 1e-12 and abs(y[k]) < 1e-12:
            az[k] = prev
        else:
            a = math.atan2(y[k], x[k])
            if k > 0:
                a = prev + (a - prev + math.pi) % (2 * math.pi) - math.pi
            az[k] = a
        prev = az[k]
    theta_d = az + prm.theta_offset
    # Eq. 30: phi = angle between the head z axis (third column of R_r) and F_ref's z.
    R = traj.rotation_matrices()
    phi = np.arccos(np.clip(R[:, 2, 2], -1.0, 1.0))
    phi_m = phi - math.pi / 2  # Eq. 23
    beta = np.zeros(n)
    zp = np.full(n, prm.z_0)
    b_on = np.zeros(n, bool)
    z_on = np.zeros(n, bool)
    for k in range(1, n):
        beta_delta = (
            math.copysign(1.0, phi_m[k]) * (phi[k] - phi[k - 1]) if phi_m[k] != 0 else 0.0
        )  # Eq. 22
        dz = z[k] - z[k - 1]  # Eq. 24
        b_on[k] = abs(beta[k - 1]) < prm.beta_max and prm.phi_min < abs(phi_m[k])  # Eq. 25
        beta[k] = beta[k - 1] + prm.k_t1 * beta_delta if b_on[k] else beta[k - 1]  # Eq. 20
        beta[k] = min(max(beta[k], -prm.beta_max), prm.beta_max)
        z_on[k] = prm.z_min < abs(z[k]) < prm.z_max
        zp[k] = (
            zp[k - 1] - prm.k_t2 * dz + prm.k_t3 * beta_delta if z_on[k] else zp[k - 1]
        )  # Eq. 21
    p_dp = np.zeros((n, 6))
    p_dp[:, 2] = zp  # Eq. 29: x_p = y_p = gamma_p = alpha_p = 0
    p_dp[:, 4] = beta
    return Plan(traj.t.copy(), theta_d, p_dp, phi, b_on, z_on)
