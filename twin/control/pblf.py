"""The PBLF follower: photogrammetry-based pose tracking, PBPT (Eq. 32-37), and PBLF-FF.

Per sample, from the measurement only (never the serial base calibration):

* Eq. 32-34: J_w = blockdiag(I3, inv(T_ra)) blockdiag(R_ref_sb, R_ref_sb) J_g,s(q_s), with
  R_ref_sb = R_ref_se(measured) R_sb_se(q_s)^T (FK of the encoders) and T_ra the Euler-rate
  matrix (Eq. 33) at the measured relative angles. The paper prints R^ref_se; the rotation that
  maps F_sb's Jacobian into F_ref is R_ref_sb, and taking it from the measurement keeps the
  follower free of the base calibration.
* Eq. 35: e_r(k) = p^d_r,s(k) - p_r,s(k), angle errors wrapped.
* Eq. 36: s(k) = inv(J_w) (lambda e_r(k) + e_r(k) - e_r(k-1)).
* Eq. 37: u_s(k) = k_s1 s(k) + inv(J_w) (k_s2 e_r(k) + p^d(k+1) - p^d(k)).

**PBLF-FF** (ours, SPEC 7): Eq. 34 treats F_ref as standing still, but OTP moves it so that the
course comes to the head; the published law then lags by about v dt / (k_s1 lambda + k_s2). PBLF-FF
subtracts from the feedforward the relative motion that F_ref's own motion will cause over the
next sample, delta_frame = pose(inv(D) T_ref_se) - p_r,s, with D the increment of F_ref. D comes
from the leader's own commands for that sample, expressed through the measured frames:
D = inv(FK(q_c) T_pe_ref(theta_f)) FK(q_c + u_p) T_pe_ref(theta_f + u_theta), where q_c are the
crank angles of the measured platform pose (Eq. 27) and u_p, u_theta the leader's commands. No
term involves T_pb_sb. PBLF-FF also evaluates J_w a second time, at the middle of the interval
(q_s + u/2): joints move at a constant rate for 30 ms, and where the head turns fast (about 2 deg per
sample at the semicircle's fillets) the start-of-interval Jacobian misses ~0.1 mm per sample, which
the law's low gains turn into a 1.5 mm lag (measured; see the README).

Near a singular J_w a damped inverse is used and reported; the law never emits NaN.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.control.gains import Gains
from twin.kinematics.rss import rss_fk
from twin.kinematics.serial import arm_fk_and_jacobian
from twin.model.cell import Cell
from twin.model.errors import KinematicsError
from twin.model.frames import T_from_pose, T_ra, damped_inverse, pose_from_T, se3_inv, wrap_angle
from twin.sensing.observer import T_pe_ref

__all__ = ["FollowerCommand", "PBLFFollower", "frame_increment", "pose_error", "J_w"]

Vec = NDArray[np.float64]


class FollowerCommand(NamedTuple):
    """One sample's follower command."""

    u: Vec
    """(6,) joint displacement wanted over the next sample [rad]."""
    error: Vec
    """(6,) the error the law acted on [m, rad] (zeros before the first measurement)."""
    damped: bool
    """Whether the Jacobian inverse had to be damped (near a singularity)."""


def pose_error(p_d: ArrayLike, p: ArrayLike) -> Vec:
    """p_d - p (6,) with the angle differences wrapped to [-pi, pi) (Eq. 35)."""
    e = np.asarray(p_d, dtype=float) - np.asarray(p, dtype=float)
    e[3:] = wrap_angle(e[3:])
    return e


def J_w(cell: Cell, q_s: Vec, R_ref_se: Vec, p_rs: Vec) -> Vec:
    """Eq. 32-34: the task Jacobian (6, 6) from joint rates to [p_dot in F_ref; ZYX angle rates]."""
    T_sb_se, Jg = arm_fk_and_jacobian(cell.arm, cell.head, q_s)
    R_ref_sb = R_ref_se @ T_sb_se[:3, :3].T
    J = np.empty((6, 6))
    J[:3] = R_ref_sb @ Jg[:3]
    J[3:] = np.linalg.solve(T_ra(p_rs[3], p_rs[4]), R_ref_sb @ Jg[3:])
    return J


def frame_increment(
    cell: Cell, p_p_measured: Vec, q_c: Vec, u_p: Vec, theta_f: float, u_theta: float
) -> Vec:
    """D (4, 4): F_ref at k+1 in F_ref at k, as the leader's commands for this sample will move it."""
    T_now = T_from_pose(p_p_measured)
    try:
        T_next = rss_fk(cell.leader, q_c + u_p, T_now)
    except KinematicsError:
        T_next = (
            T_now  # the cranks would jam: the frame will not move as commanded; assume it holds
        )
    # FK(q_c) equals the measured pose (q_c is its IK), so the platform part is T_now^-1 T_next.
    return se3_inv(T_now @ T_pe_ref(theta_f)) @ T_next @ T_pe_ref(theta_f + u_theta)


class PBLFFollower:
    """Eq. 32-37 (``feedforward_frame=False``: PBLF as published) or PBLF-FF (True)."""

    def __init__(
        self,
        cell: Cell,
        gains: Gains,
        *,
        feedforward_frame: bool = False,
        midpoint: bool = True,
        max_cond: float = 1e4,
    ) -> None:
        """feedforward_frame: PBLF-FF; midpoint: with it, PBLF-FF's Jacobian at the interval's middle."""
        self.cell = cell
        self.gains = gains
        self.feedforward_frame = feedforward_frame
        self.midpoint = midpoint
        self.max_cond = max_cond
        self._e_prev: Vec | None = None

    def step(
        self,
        q_s: Vec,
        T_ref_se: Vec | None,
        p_rs: Vec | None,
        p_d: Vec,
        p_d_next: Vec,
        D: Vec | None = None,
    ) -> FollowerCommand:
        """One sample: encoders q_s (6,), measured relative pose (4, 4 and its vector), desired at k, k+1.

        D: the frame increment (``frame_increment``), used by PBLF-FF only.
        """
        if T_ref_se is None or p_rs is None:
            return FollowerCommand(np.zeros(6), np.zeros(6), False)
        g = self.gains
        Jw = J_w(self.cell, q_s, T_ref_se[:3, :3], p_rs)
        Jinv, damped = damped_inverse(Jw, self.max_cond)
        e = pose_error(p_d, p_rs)  # Eq. 35
        e_prev = e if self._e_prev is None else self._e_prev
        self._e_prev = e
        s = Jinv @ (g.lam * e + e - e_prev)  # Eq. 36
        ff = np.asarray(p_d_next, float) - np.asarray(
            p_d, float
        )  # p^d(k+1) - p^d(k), continuous angles
        if self.feedforward_frame and D is not None:
            # PBLF-FF: the relative motion F_ref's own motion causes if the head stood still.
            ff = ff - pose_error(pose_from_T(se3_inv(D) @ T_ref_se), p_rs)
        u = g.k_s1 * s + Jinv @ (g.k_s2 * e + ff)  # Eq. 37
        if self.feedforward_frame and self.midpoint:
            # PBLF-FF also takes the Jacobian at the middle of the interval: the joints move at a
            # constant rate for 30 ms, and at the course's corners the head turns by ~2 deg per
            # sample, where the start-of-interval Jacobian leaves ~0.1 mm per sample unaccounted.
            # (The measured relative orientation stands in for the mid-interval one.)
            J_mid, damped_mid = damped_inverse(
                J_w(self.cell, q_s + 0.5 * u, T_ref_se[:3, :3], p_rs), self.max_cond
            )
            u = g.k_s1 * (J_mid @ (g.lam * e + e - e_prev)) + J_mid @ (g.k_s2 * e + ff)
            damped = damped or damped_mid
        return FollowerCommand(u, e, damped)
