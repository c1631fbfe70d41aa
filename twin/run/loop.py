"""The closed loop (SPEC 8): sense -> estimate -> control -> actuate -> physics, every 30 ms.

``ClosedLoop`` owns one plant (the true cell), one sensing chain and the controllers of one method.
The controllers see only the ``Observation`` (measurements, estimates, encoders), the plan and
the *nominal* cell. The truth is read only to record what metrics need.

Timeline: ``settle`` at the first set-points (the follower closes its initial offset; not scored),
the ``course`` (the plan, sample by sample), and a ``hold`` at the last set-points whose final
second gives the steady error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import trimesh
from numpy.typing import NDArray

from twin.control.gains import Gains
from twin.control.leader import LeaderPD
from twin.control.nonc import NonCFollower, nonc_setpoint, sots_offsets
from twin.control.pblf import PBLFFollower, frame_increment, pose_error
from twin.model.cell import Cell
from twin.model.errors import CellConfigError
from twin.model.frames import T_from_pose, pose_from_T, se3_inv
from twin.plant.plant import Plant, PlantConfig
from twin.sensing.observer import Sensing, SensingConfig

__all__ = ["METHODS", "RunPlan", "LoopConfig", "Sample", "Record", "ClosedLoop"]

Vec = NDArray[np.float64]
METHODS = ("pblf", "pblf_ff", "nonc", "sots")
"""Method keys: the published PBLF, PBLF with frame feedforward (ours), Non-C, SOTS (reconstruction)."""
SETTLE, COURSE, HOLD = 0, 1, 2


@dataclass(frozen=True)
class RunPlan:
    """The offline plan as data: what the loop follows (from planner.otp and the feasibility preview)."""

    p_rs_d: Vec
    """(N, 6) desired relative pose p^d_r,s in F_ref [m, rad], at the control interval."""
    theta_d: Vec
    """(N,) stage angle plan [rad]."""
    p_dp: Vec
    """(N, 6) leader pose plan in F_pb [m, rad]."""
    q_arm0: Vec
    """(6,) arm start configuration [rad] (IK of the first set-point in the nominal cell)."""


@dataclass(frozen=True)
class LoopConfig:
    """One run's method and timing."""

    method: str = "pblf"
    """One of METHODS."""
    gains: Gains = field(default_factory=Gains)
    """Controller gains."""
    settle_s: float = 3.0
    """Settle phase at the first set-points [s]."""
    hold_s: float = 3.0
    """Hold phase at the last set-points [s]."""
    dt: float = 0.03
    """Control interval [s]."""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise CellConfigError(
                f"loop: unknown method {self.method!r}; choose one of {', '.join(METHODS)}"
            )
        if not (self.settle_s >= 0 and self.hold_s >= 1.0):
            raise CellConfigError(
                "loop: settle_s must be >= 0 and hold_s >= 1 s (the steady error uses its last second)"
            )


class Sample(NamedTuple):
    """What one control sample records (desired, true and measured)."""

    k: int
    """Sample index."""
    t: float
    """Time [s]."""
    phase: int
    """0 settle, 1 course, 2 hold."""
    p_rs_d: Vec
    """(6,) desired relative pose."""
    p_rs_true: Vec
    """(6,) true relative pose (true head tip in the true F_ref)."""
    p_rs_meas: Vec
    """(6,) measured (filtered) relative pose, NaN before the first measurement."""
    p_dp: Vec
    """(6,) leader set-point actually used (SOTS moves it)."""
    p_dp_plan: Vec
    """(6,) leader plan."""
    p_p_true: Vec
    """(6,) true platform pose."""
    theta_d: float
    """Stage plan [rad]."""
    theta_true: float
    """True stage angle [rad]."""
    dropout: tuple[bool, bool]
    """(platform, head) measurement lost this sample."""
    damped: bool
    """The follower's Jacobian inverse was damped."""
    limited: bool
    """Some joint command was clamped by a speed or position limit in the last interval."""


class Record(NamedTuple):
    """A whole run as arrays (K samples)."""

    t: Vec
    phase: NDArray[np.int_]
    p_rs_d: Vec
    p_rs_true: Vec
    p_rs_meas: Vec
    p_dp: Vec
    p_dp_plan: Vec
    p_p_true: Vec
    theta_d: Vec
    theta_true: Vec
    dropout: NDArray[np.bool_]
    damped: NDArray[np.bool_]
    limited: NDArray[np.bool_]

    @staticmethod
    def from_samples(samples: list[Sample]) -> Record:
        """Stack samples into arrays."""
        return Record(
            np.array([s.t for s in samples]),
            np.array([s.phase for s in samples], dtype=int),
            np.array([s.p_rs_d for s in samples]),
            np.array([s.p_rs_true for s in samples]),
            np.array([s.p_rs_meas for s in samples]),
            np.array([s.p_dp for s in samples]),
            np.array([s.p_dp_plan for s in samples]),
            np.array([s.p_p_true for s in samples]),
            np.array([s.theta_d for s in samples]),
            np.array([s.theta_true for s in samples]),
            np.array([s.dropout for s in samples], dtype=bool),
            np.array([s.damped for s in samples], dtype=bool),
            np.array([s.limited for s in samples], dtype=bool),
        )


class ClosedLoop:
    """One method's closed loop on one true cell."""

    def __init__(
        self,
        true_cell: Cell,
        nominal_cell: Cell,
        plan: RunPlan,
        config: LoopConfig,
        *,
        mandrel_mesh: trimesh.Trimesh | None = None,
        sensing: SensingConfig | None = None,
        plant_config: PlantConfig | None = None,
        course_samples: int | None = None,
    ) -> None:
        self.cfg = config
        self.nominal = nominal_cell
        self.plan = plan
        n = len(plan.p_rs_d)
        self.n_course = n if course_samples is None else max(2, min(n, course_samples))
        self.n_settle = int(round(config.settle_s / config.dt))
        self.n_hold = int(round(config.hold_s / config.dt))
        self.n_total = self.n_settle + self.n_course + self.n_hold
        self.plant = Plant(
            true_cell,
            mandrel_mesh,
            config=plant_config or PlantConfig(control_dt=config.dt),
            q_arm=plan.q_arm0,
            p_p=plan.p_dp[0],
            theta=float(plan.theta_d[0]),
        )
        self.sensing = Sensing(nominal_cell, sensing or SensingConfig(dt=config.dt))
        g = config.gains
        self.leader = LeaderPD(nominal_cell.leader, g)
        m = config.method
        self.pblf = (
            PBLFFollower(nominal_cell, g, feedforward_frame=(m == "pblf_ff"))
            if m in ("pblf", "pblf_ff")
            else None
        )
        self.nonc = NonCFollower(nominal_cell, g) if m in ("nonc", "sots") else None
        self.T_ref_se_d = np.array([T_from_pose(p) for p in plan.p_rs_d])
        self.k = 0
        self._last_limited = False

    def _index(self, k: int) -> tuple[int, int]:
        """Plan index at sample k, and the phase."""
        j = k - self.n_settle
        if j < 0:
            return 0, SETTLE
        if j < self.n_course:
            return j, COURSE
        return self.n_course - 1, HOLD

    @property
    def done(self) -> bool:
        """All settle, course and hold samples have run."""
        return self.k >= self.n_total

    def step(self) -> Sample:
        """One control sample."""
        k = self.k
        dt = self.cfg.dt
        j, phase = self._index(k)
        j_next, _ = self._index(k + 1)
        obs = self.sensing.sample(self.plant)
        plan = self.plan
        p_d, p_d_next = plan.p_rs_d[j], plan.p_rs_d[j_next]
        p_dp = plan.p_dp[j]
        theta_d = float(plan.theta_d[j])
        damped = False
        if self.nonc is not None:
            T_sb_se_d = nonc_setpoint(self.nominal, p_dp, theta_d, self.T_ref_se_d[j])
            if self.cfg.method == "sots":
                e_rel = pose_error(p_d, obs.p_rs) if obs.p_rs is not None else None
                off = sots_offsets(self.nominal, self.cfg.gains, T_sb_se_d, p_dp, theta_d, e_rel)
                T_sb_se_d, p_dp = off.T_sb_se_d, off.p_dp
            lead = self.leader.step(p_dp, theta_d, obs.p_p, obs.q_cranks, obs.theta)
            fol = self.nonc.step(obs.q_arm, T_sb_se_d)
        else:
            assert self.pblf is not None
            lead = self.leader.step(p_dp, theta_d, obs.p_p, obs.q_cranks, obs.theta)
            D = None
            if self.pblf.feedforward_frame and obs.p_p is not None:
                D = frame_increment(
                    self.nominal, obs.p_p, lead.q_measured, lead.u_cranks, obs.theta, lead.u_stage
                )
            fol = self.pblf.step(obs.q_arm, obs.T_ref_se, obs.p_rs, p_d, p_d_next, D)
        damped = fol.damped
        # Truth, for the record only.
        tr = self.plant.truth()
        p_true = pose_from_T(se3_inv(tr.T_pb_ref) @ tr.T_pb_se)
        sample = Sample(
            k,
            k * dt,
            phase,
            p_d.copy(),
            p_true,
            obs.p_rs.copy() if obs.p_rs is not None else np.full(6, math.nan),
            np.asarray(p_dp, float).copy(),
            plan.p_dp[j].copy(),
            pose_from_T(tr.T_pb_pe),
            theta_d,
            self.plant.stage_theta(),
            (obs.dropout["platform"], obs.dropout["head"]),
            damped,
            self._last_limited,
        )
        self.plant.command(fol.u / dt, lead.u_cranks / dt, lead.u_stage / dt)
        lim = self.plant.step()
        self._last_limited = bool(
            lim.arm_speed.any()
            or lim.arm_position.any()
            or lim.crank_speed.any()
            or lim.crank_position.any()
            or lim.stage
        )
        self.k += 1
        return sample

    def run(self) -> Record:
        """Run every remaining sample; returns the record."""
        samples = []
        while not self.done:
            samples.append(self.step())
        return Record.from_samples(samples)

    def close(self) -> None:
        """Release the plant."""
        self.plant.close()
