"""Feasibility preview: can the nominal cell do this plan? Findings per sample, with reasons.

For each sample of a relative trajectory and its OTP plan, with the *nominal* cell (what a user
can know before a run):

* leader: the 6-RSS IK of p_d,p exists and keeps the cranks in range;
* follower: T_sb_se = inv(T_pb_sb) T_pb_pe(p_d,p) T_pe_ref(theta_d) T_ref_se(p^d_r,s) is reachable
  (IK from the previous sample's solution), inside the joint ranges and away from singularity
  (manipulability, and the conditioning of T_ra, the Euler-rate matrix of Eq. 33);
* clearance: in a kinematically posed pybullet plant, the head may touch the mandrel at its roller
  but not dig into it, and no other arm link may come closer than a margin to the mandrel, the
  platform/stage, the rods or the leader base;
* sensing: at least the sensor's minimum of reflectors of both objects in view (field of view,
  visibility cone, and lines of sight through the posed cell, mandrel included).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from planner.otp import Plan
from planner.trajectory import RelativeTrajectory
from twin.kinematics.rss import rss_ik
from twin.kinematics.serial import arm_ik, arm_jacobian, check_joint_limits, manipulability
from twin.model.cell import Cell
from twin.model.cell_frames import follower_setpoint
from twin.model.errors import JointLimitError, KinematicsError
from twin.model.frames import T_from_pose, T_ra
from twin.model.triangles import Triangles
from twin.plant.plant import Plant
from twin.sensing.sensor import PhotogrammetrySensor, SensorConfig

__all__ = [
    "FeasibilityConfig",
    "FindingKind",
    "Finding",
    "FeasibilityReport",
    "ArmSweep",
    "Progress",
    "arm_course",
    "check_feasibility",
    "follower_setpoints",
]

Vec = NDArray[np.float64]


class FindingKind(StrEnum):
    """Kinds of finding, each an error except ``CLEARANCE`` (a warning). Values are the names
    written in plan.json."""

    LEADER_WORKSPACE = "leader_workspace"
    """The 6-RSS has no assembly for the planned platform pose."""
    LEADER_JOINT_LIMIT = "leader_joint_limit"
    """A crank would leave its range."""
    UNREACHABLE = "unreachable"
    """The arm's IK finds no solution for the head's set-point."""
    JOINT_LIMIT = "joint_limit"
    """An arm joint would leave its range."""
    NEAR_SINGULAR = "near_singular"
    """Low arm manipulability, or T_ra (Eq. 33) near its lock."""
    COLLISION = "collision"
    """The head digs into the mandrel, or another arm link hits a body."""
    CLEARANCE = "clearance"
    """An arm link comes closer to a body than the margin (a warning)."""
    OCCLUDED = "occluded"
    """Too few reflectors of the platform or the head in view."""

    @property
    def is_error(self) -> bool:
        """Whether a finding of this kind makes the plan infeasible."""
        return self is not FindingKind.CLEARANCE


@dataclass(frozen=True)
class FeasibilityConfig:
    """Thresholds of the preview."""

    min_manipulability: float = 0.01
    """Arm manipulability sqrt(det(J J^T)) below which a sample is near-singular [m^3] (about
    1/30 of the value at home)."""
    max_tra_cond: float = 100.0
    """Largest condition number of T_ra (Eq. 33) before the Euler-rate map is near-singular [-]."""
    head_penetration_m: float = 0.001
    """How far the head's hull may dig into the mandrel before it is a collision [m] (the roller
    touches by design; faceting of curved meshes gives a fraction of a millimetre)."""
    link_clearance_m: float = 0.005
    """Arm links other than the head closer than this to another body draw a warning [m]."""
    every: int = 1
    """Check every n-th sample (1 = all)."""


class Finding(NamedTuple):
    """One problem at one sample."""

    k: int
    """Sample index."""
    t: float
    """Time [s]."""
    kind: FindingKind
    """What kind of problem."""
    detail: str
    """What exactly, with numbers and units."""


class FeasibilityReport(NamedTuple):
    """The preview's result."""

    findings: list[Finding]
    """Every finding, in sample order."""
    q_arm: Vec
    """(N, 6) arm joint solution per sample [rad] (NaN where unreachable)."""
    q_cranks: Vec
    """(N, 6) crank angles per sample [rad] (NaN where outside the workspace)."""
    visible: NDArray[np.int_]
    """(N, 2) visible reflectors of platform and head per sample (-1 where not checked)."""

    @property
    def feasible(self) -> bool:
        """No error-kind finding (warnings allowed)."""
        return not any(f.kind.is_error for f in self.findings)

    @property
    def first_failure(self) -> Finding | None:
        """The first error-kind finding, or None."""
        return next((f for f in self.findings if f.kind.is_error), None)

    def first_failure_before(self, n: int) -> Finding | None:
        """The first error-kind finding among the first ``n`` samples (a course cut after them
        never reaches the others), or None."""
        ff = self.first_failure
        return ff if ff is not None and ff.k < n else None


class ArmSweep(NamedTuple):
    """Arm IK followed along a whole course from one start solution."""

    q: Vec
    """(N, 6) joint angles [rad], NaN from the first failure on."""
    failure: tuple[int, FindingKind, str] | None
    """(sample, kind, message) of the first failure, or None."""


Progress = Callable[[float], None]
"""progress(fraction done in [0, 1]), called now and then by the long loops; it may raise to stop
them (the web page cancels a planning this way)."""
PROGRESS_EVERY = 200
"""Samples between two progress calls."""


def _sweep(
    cell: Cell, T_sb_se: Vec, q0: Vec, every: int, progress: Progress | None = None
) -> ArmSweep:
    n = len(T_sb_se)
    q = np.full((n, 6), np.nan)
    prev = q0
    for k in range(0, n, every):
        if progress is not None and k % PROGRESS_EVERY == 0:
            progress(k / n)
        try:
            sol = arm_ik(cell.arm, cell.head, T_sb_se[k], prev, min_manipulability=0.0).q
        except JointLimitError as e:
            return ArmSweep(q, (k, FindingKind.JOINT_LIMIT, str(e)))
        except KinematicsError as e:
            return ArmSweep(q, (k, FindingKind.UNREACHABLE, str(e)))
        try:
            check_joint_limits(cell.arm, sol)
        except JointLimitError as e:
            return ArmSweep(q, (k, FindingKind.JOINT_LIMIT, str(e)))
        q[k] = prev = sol
    return ArmSweep(q, None)


START_SEEDS = (
    (0, 0, 0, 0, 0, 0),
    (0, 0.2, -0.2, 0, 0.3, 0),
    (0, -0.2, 0.2, 0, -0.3, 0),
    (0, 0, 0, 1.5, 0, -1.5),
    (0, 0, 0, -1.5, 0, 1.5),
    (0, 0, 0, 3.0, 0, 0),
    (0, 0, 0, -3.0, 0, 0),
)
"""Offsets from home_q [rad] that seed the first sample's IK (elbow, wrist and J4/J6 families)."""


def _equivalents(cell: Cell, q: Vec) -> list[Vec]:
    """Configurations with the same tip pose: the wrist flip (q4 + pi, -q5, q6 + pi) and 2 pi
    shifts of J4 and J6, within the joint ranges."""
    out = []
    for flip in (0.0, math.pi):
        base = q.copy()
        if flip:
            base[3] += math.pi
            base[4] = -base[4]
            base[5] += math.pi
        for d4 in (-2 * math.pi, 0.0, 2 * math.pi):
            for d6 in (-2 * math.pi, 0.0, 2 * math.pi):
                c = base.copy()
                c[3] += d4
                c[5] += d6
                if np.all(c >= cell.arm.lower) and np.all(c <= cell.arm.upper):
                    out.append(c)
    return out


def arm_course(
    cell: Cell, T_sb_se: Vec, every: int = 1, progress: Progress | None = None
) -> ArmSweep:
    """The arm's joint path along a course: from each start solution found from ``START_SEEDS``,
    follow the course by IK from sample to sample; keep the first that never fails (else the one
    that fails latest). So a wrist family that runs into J4's range mid-course is avoided."""
    home = np.array(cell.arm.home_q)
    best: ArmSweep | None = None
    starts: list[Vec] = []
    last_error = "no IK solution"
    for seed in START_SEEDS:
        try:
            q_ik = arm_ik(
                cell.arm, cell.head, T_sb_se[0], home + np.array(seed), min_manipulability=0.0
            ).q
        except KinematicsError as e:
            last_error = str(e)
            continue
        for q0 in _equivalents(cell, q_ik):
            if any(np.allclose(q0, s, atol=1e-3) for s in starts):
                continue
            starts.append(q0)
            sweep = _sweep(cell, T_sb_se, q0, every, progress)
            if sweep.failure is None:
                return sweep
            if best is None or (best.failure is not None and sweep.failure[0] > best.failure[0]):
                best = sweep
    if best is None:
        return ArmSweep(
            np.full((len(T_sb_se), 6), np.nan),
            (
                0,
                FindingKind.UNREACHABLE,
                f"no start configuration of the arm reaches it ({last_error})",
            ),
        )
    return best


def follower_setpoints(cell: Cell, traj: RelativeTrajectory, plan: Plan) -> Vec:
    """(N, 4, 4) head tip set-points T_sb_se in the nominal cell: the plan seen from the arm."""
    T_ref_se = traj.matrices()
    return np.array(
        [
            follower_setpoint(cell, plan.p_dp[k], float(plan.theta_d[k]), T_ref_se[k])
            for k in range(len(traj))
        ]
    )


def check_feasibility(
    cell: Cell,
    traj: RelativeTrajectory,
    plan: Plan,
    mandrel_mesh: Triangles | None,
    config: FeasibilityConfig | None = None,
    *,
    arm: ArmSweep | None = None,
    progress: Progress | None = None,
) -> FeasibilityReport:
    """Check every (every-th) sample of a plan against the nominal cell; see the module docstring.

    arm: the arm's path along this course if already computed (``arm_course`` with the same
    ``every``, or of every sample, as the planning makes it); computed here otherwise.
    progress: told the fraction of samples checked.
    """
    cfg = config or FeasibilityConfig()
    n = len(traj)
    findings: list[Finding] = []
    q_arm = np.full((n, 6), np.nan)
    q_cr = np.full((n, 6), np.nan)
    visible = np.full((n, 2), -1, dtype=int)
    sensor = PhotogrammetrySensor(cell, SensorConfig(pixel_noise_px=0.0))
    every = max(1, cfg.every)
    if arm is None:
        arm = arm_course(cell, follower_setpoints(cell, traj, plan), every)
    with Plant(cell, mandrel_mesh) as plant:
        for k in range(0, n, every):
            if progress is not None and k % PROGRESS_EVERY == 0:
                progress(k / n)
            t = float(traj.t[k])

            def add(kind: FindingKind, detail: str, k: int = k, t: float = t) -> None:
                findings.append(Finding(k, t, kind, detail))

            p_p = plan.p_dp[k]
            try:
                q_cr[k] = rss_ik(cell.leader, p_p)
            except JointLimitError as e:
                add(FindingKind.LEADER_JOINT_LIMIT, str(e))
                continue
            except KinematicsError as e:
                add(FindingKind.LEADER_WORKSPACE, str(e))
                continue
            sol = arm.q[k]
            if arm.failure is not None and k >= arm.failure[0]:
                # Said once, at the sample that failed (an arm path of every sample can fail
                # between two checked ones).
                kf = arm.failure[0]
                if k - every < kf:
                    T_ref_se = T_from_pose(traj.poses[kf])
                    T_sb_se = follower_setpoint(
                        cell, plan.p_dp[kf], float(plan.theta_d[kf]), T_ref_se
                    )
                    T_pb_se = cell.T_pb_sb @ T_sb_se
                    add(
                        arm.failure[1],
                        f"head tip at {np.round(T_pb_se[:3, 3] * 1e3, 1).tolist()} mm in F_pb: {arm.failure[2]}",
                        kf,
                        float(traj.t[kf]),
                    )
                continue
            q_arm[k] = sol
            w = manipulability(arm_jacobian(cell.arm, cell.head, sol))
            if w < cfg.min_manipulability:
                add(
                    FindingKind.NEAR_SINGULAR,
                    f"arm manipulability {w:.4f} m^3 < {cfg.min_manipulability} (wrist or elbow alignment)",
                )
            g, b = traj.poses[k, 3], traj.poses[k, 4]
            c = np.linalg.cond(T_ra(g, b))
            if not c < cfg.max_tra_cond:
                add(
                    FindingKind.NEAR_SINGULAR,
                    f"T_ra (Eq. 33) condition number {c:.0f} > {cfg.max_tra_cond:.0f}: beta_r = {math.degrees(b):.1f} deg is near +-90 deg",
                )
            try:
                plant.reset(sol, p_p, float(plan.theta_d[k]))
            except KinematicsError as e:  # pragma: no cover - IK above already passed
                add(FindingKind.LEADER_WORKSPACE, str(e))
                continue
            closest = plant.closest_distances(cfg.link_clearance_m)
            for (a, b), d in sorted(closest.items()):
                if a == "follower/head" and b == "mandrel":
                    if d < -cfg.head_penetration_m:
                        add(FindingKind.COLLISION, f"head digs {-d * 1e3:.1f} mm into the mandrel")
                elif d < 0:
                    add(FindingKind.COLLISION, f"{a} hits {b} ({-d * 1e3:.1f} mm deep)")
                else:
                    add(FindingKind.CLEARANCE, f"{a} only {d * 1e3:.1f} mm from {b}")
            m = sensor.measure(plant)
            visible[k] = (int(m.platform.visible.sum()), int(m.head.visible.sum()))
            for obj, om in (("platform", m.platform), ("head", m.head)):
                if om.T_ps_obj is None:
                    add(FindingKind.OCCLUDED, f"{obj}: {om.reason}")
    return FeasibilityReport(findings, q_arm, q_cr, visible)
