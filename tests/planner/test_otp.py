"""planner/otp.py: Algorithm 1 (Eq. 19-25, 29-31) with the paper's parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.courses import semicircle, y_shape
from planner.otp import OtpParams, plan_otp
from planner.trajectory import RelativeTrajectory
from twin.model.frames import rot_z


def _spiral(turns: float = 3.0) -> RelativeTrajectory:
    """A course round the axis several times, rising, head tilting: exercises every branch."""
    t = np.arange(0.0, 60.0, 0.03)
    a = 2 * math.pi * turns * t / t[-1]
    r = 0.08
    z = 0.235 + 0.04 * t / t[-1]
    tilt = 0.4 * np.sin(a / 3)
    poses = np.column_stack(
        [r * np.cos(a), r * np.sin(a), z, a + math.pi, math.pi / 2 + tilt, np.zeros_like(a)]
    )
    return RelativeTrajectory(t, poses, "spiral")


def test_theta_is_continuous_over_several_turns() -> None:
    """Over three turns theta_d grows by 6 pi without a single 2 pi jump."""
    plan = plan_otp(_spiral())
    assert np.max(np.abs(np.diff(plan.theta_d))) < 0.05
    assert plan.theta_d[-1] - plan.theta_d[0] == pytest.approx(6 * math.pi, abs=1e-6)


def test_theta_turns_the_manufacturing_point_towards_the_follower() -> None:
    """With Eq. 17's Rz(theta)^T, every point ends up on F_pe's +x axis (azimuth 0)."""
    tr = semicircle()
    plan = plan_otp(tr)
    p_pe = np.einsum("kij,kj->ki", np.array([rot_z(th).T for th in plan.theta_d]), tr.positions)
    az = np.arctan2(p_pe[:, 1], p_pe[:, 0])
    np.testing.assert_allclose(az, 0.0, atol=1e-9)
    assert np.all(p_pe[:, 0] > 0)


def test_theta_holds_on_the_axis() -> None:
    """At x_r = y_r = 0 theta_d keeps its previous value."""
    t = np.array([0.0, 0.03, 0.06])
    poses = np.array(
        [[0.01, 0.01, 0.25, 0, 0, 0], [0.0, 0.0, 0.25, 0, 0, 0], [0.0, 0.0, 0.25, 0, 0, 0]]
    )
    plan = plan_otp(RelativeTrajectory(t, poses))
    assert plan.theta_d[1] == plan.theta_d[0] == plan.theta_d[2]


def test_leader_pose_obeys_eq_29_and_31_and_the_limits() -> None:
    """x, y, gamma, alpha stay 0; z_p(0) = z_0, beta_p(0) = 0; |beta_p| <= beta_max; z_p holds outside the window."""
    prm = OtpParams(k_t1=3.0)  # a strong gain drives beta_p into its limit
    tr = _spiral()
    plan = plan_otp(tr, prm)
    np.testing.assert_array_equal(plan.p_dp[:, [0, 1, 3, 5]], 0.0)
    assert plan.p_dp[0, 2] == prm.z_0 and plan.p_dp[0, 4] == 0.0
    assert np.all(np.abs(plan.p_dp[:, 4]) <= prm.beta_max + 1e-12)
    assert np.abs(plan.p_dp[:, 4]).max() == pytest.approx(prm.beta_max)
    outside = ~((tr.poses[:, 2] > prm.z_min) & (tr.poses[:, 2] < prm.z_max))
    idx = np.flatnonzero(outside[1:]) + 1
    np.testing.assert_array_equal(plan.p_dp[idx, 2], plan.p_dp[idx - 1, 2])


def test_beta_update_follows_eq_25_by_hand() -> None:
    """Two samples computed by hand: beta_p and z_p change by k_t1 beta_delta and -k_t2 dz + k_t3 beta_delta."""
    prm = OtpParams()
    # R = Ry(beta_r): the head's z axis is (sin beta_r, 0, cos beta_r), so phi = beta_r:
    # phi = pi/2 - 0.3 then pi/2 - 0.35 (phi_m = -0.3, -0.35: beyond phi_min), z 0.25 -> 0.251.
    t = np.array([0.0, 0.03])
    poses = np.array(
        [[0.1, 0, 0.25, 0, math.pi / 2 - 0.3, 0], [0.1, 0, 0.251, 0, math.pi / 2 - 0.35, 0]]
    )
    plan = plan_otp(RelativeTrajectory(t, poses), prm)
    phi = plan.phi
    np.testing.assert_allclose(phi, [math.pi / 2 - 0.3, math.pi / 2 - 0.35], atol=1e-9)
    beta_delta = -1.0 * (phi[1] - phi[0])  # Eq. 22 with sgn(phi_m) = -1: +0.05
    assert plan.p_dp[1, 4] == pytest.approx(prm.k_t1 * beta_delta)
    assert plan.p_dp[1, 2] == pytest.approx(prm.z_0 - prm.k_t2 * 0.001 + prm.k_t3 * beta_delta)


def test_paper_parameters_give_smooth_plans() -> None:
    """Fig. 6: with the paper's parameters the leader plan has no sudden changes on the built-ins.

    No step bigger than the course itself moves in one sample (0.6 mm at 20 mm/s); the rate does
    kink where z_r leaves the [z_min, z_max] window and z_p is held, as Algorithm 1 says."""
    for tr in (semicircle(), y_shape()):
        plan = plan_otp(tr)
        assert np.max(np.abs(np.diff(plan.p_dp[:, 2]))) < 6e-4  # [m] per sample
        assert np.max(np.abs(np.diff(plan.p_dp[:, 4]))) < 1e-3  # [rad] per sample (0.06 deg)
        assert np.max(np.abs(np.diff(plan.theta_d))) < 0.05
