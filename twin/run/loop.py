"""The closed loop: sense -> estimate -> control -> actuate -> physics, every control interval.

``ClosedLoop`` owns one plant (the true cell), one observer and one ``Method`` (design.md §10).
The method sees only the ``Observation`` (measurements, estimates, encoders) and the plan's
``SetPoint``; it was built from the *nominal* cell. The truth is read only to record what the
metrics need. The loop does not know which method it runs.

Timeline: ``settle`` at the first set-points (the follower closes its initial offset; not scored),
the ``course`` (the plan, sample by sample), and a ``hold`` at the last set-points whose final
second gives the steady error.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.control.method import Method, SetPoint
from twin.model.cell import Cell
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import CellConfigError
from twin.model.frames import T_from_pose, pose_from_T, se3_inv
from twin.model.ranges import NumberRange
from twin.model.triangles import Triangles
from twin.plant.plant import Plant, PlantConfig
from twin.run.phases import COURSE, HOLD, SETTLE
from twin.sensing.observer import Observation, Observer, SensingConfig

__all__ = ["RunPlan", "LoopConfig", "Sample", "Record", "ClosedLoop", "SETTLE_RANGE", "HOLD_RANGE"]

Vec = NDArray[np.float64]
SETTLE_RANGE = NumberRange(0.0, 60.0, "s")
"""Accepted settle phase."""
HOLD_RANGE = NumberRange(1.0, 60.0, "s")
"""Accepted hold phase: at least the one second the steady error is taken over."""


@dataclass(frozen=True)
class RunPlan:
    """The offline plan as data: what the loop follows (from planner.otp and the arm's start)."""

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
    """One run's timing."""

    settle_s: float = 3.0
    """Settle phase at the first set-points [s]."""
    hold_s: float = 3.0
    """Hold phase at the last set-points [s]."""
    dt: float = CONTROL_DT
    """Control interval [s]."""

    def __post_init__(self) -> None:
        SETTLE_RANGE.check("settle_s", self.settle_s)
        HOLD_RANGE.check("hold_s", self.hold_s)
        if not self.dt > 0:
            raise CellConfigError(f"loop: dt must be > 0 s, got {self.dt}")


class Sample(NamedTuple):
    """What one control sample records (desired, true and measured)."""

    k: int
    """Sample index."""
    t: float
    """Time [s]."""
    phase: int
    """0 settle, 1 course, 2 hold (``PHASES``)."""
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


class Record:
    """A whole run as arrays: for every ``Sample`` field, the (K, ...) stack of its values.

    ``record.t`` is (K,), ``record.p_rs_true`` (K, 6), ``record.dropout`` (K, 2) and so on: the
    field names and meanings are Sample's.
    """

    def __init__(self, arrays: dict[str, NDArray[Any]]) -> None:
        missing = set(Sample._fields) - set(arrays)
        if missing:
            raise ValueError(f"record: missing fields {sorted(missing)}")
        self._arrays = arrays

    @staticmethod
    def from_samples(samples: list[Sample]) -> Record:
        """Stack samples into arrays, one per Sample field."""
        return Record({f: np.array([s[i] for s in samples]) for i, f in enumerate(Sample._fields)})

    def __getattr__(self, name: str) -> NDArray[Any]:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._arrays[name]
        except KeyError:
            raise AttributeError(f"Record has no field {name!r}") from None

    def __len__(self) -> int:
        return len(self._arrays["t"])

    def __getstate__(self) -> dict[str, NDArray[Any]]:
        return self._arrays

    def __setstate__(self, state: dict[str, NDArray[Any]]) -> None:
        self._arrays = state


class ClosedLoop:
    """One method's closed loop on one true cell."""

    def __init__(
        self,
        true_cell: Cell,
        plan: RunPlan,
        method: Method,
        config: LoopConfig | None = None,
        *,
        observer_cell: Cell,
        mandrel_mesh: Triangles | None = None,
        sensing: SensingConfig | None = None,
        plant_config: PlantConfig | None = None,
        course_samples: int | None = None,
    ) -> None:
        """true_cell: what the plant simulates; observer_cell: the nominal cell sensing believes."""
        self.cfg = cfg = config or LoopConfig()
        self.plan = plan
        self.method = method
        n = len(plan.p_rs_d)
        self.n_course = n if course_samples is None else max(2, min(n, course_samples))
        self.n_settle = int(round(cfg.settle_s / cfg.dt))
        self.n_hold = int(round(cfg.hold_s / cfg.dt))
        self.n_total = self.n_settle + self.n_course + self.n_hold
        self.plant = Plant(
            true_cell,
            mandrel_mesh,
            config=plant_config or PlantConfig(control_dt=cfg.dt),
            q_arm=plan.q_arm0,
            p_p=plan.p_dp[0],
            theta=float(plan.theta_d[0]),
        )
        try:
            self.observer = Observer(observer_cell, sensing or SensingConfig(dt=cfg.dt))
        except Exception:
            self.plant.close()
            raise
        self.T_ref_se_d = np.array([T_from_pose(p) for p in plan.p_rs_d])
        # The plan's rows side by side, [p_rs_d (6) | p_dp (6) | theta_d], for the interpolation.
        self._plan_rows = np.hstack([plan.p_rs_d, plan.p_dp, np.asarray(plan.theta_d)[:, None]])
        j_exp = self.observer.exposure_substep
        # A latency that is not a whole number of samples: expose between the samples.
        self._expose = (
            None
            if j_exp is None
            else (lambda j: self.observer.expose(self.plant) if j == j_exp else None)
        )
        self.k = 0
        self._last_limited = False
        self.on_sample: Callable[[Observation, Vec, Vec, float, Sample], None] | None = None
        """Called at each sample with its observation, the velocity commands sent (arm, cranks
        [rad/s] and stage [rad/s]) and the sample (a recorder, ``twin.run.recording``)."""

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

    def setpoint(self, k: int) -> SetPoint:
        """The plan's set-point at sample k (held at the ends during settle and hold)."""
        j, _ = self._index(k)
        j_next, _ = self._index(k + 1)
        p = self.plan
        return SetPoint(
            p.p_rs_d[j],
            p.p_rs_d[j_next],
            self.T_ref_se_d[j],
            p.p_dp[j],
            float(p.theta_d[j]),
            lambda s: self._setpoint_at(k + s / self.cfg.dt),
        )

    def _setpoint_at(self, k: float) -> SetPoint:
        """The set-point at a fractional sample k: the plan interpolated linearly (its angles
        are continuous), held at its ends."""
        n = self.n_course

        def at(kk: float) -> tuple[Vec, Vec, float]:
            x = min(max(kk - self.n_settle, 0.0), n - 1.0)
            j0 = math.floor(x)
            j1 = min(j0 + 1, n - 1)
            f = x - j0
            rows = self._plan_rows
            row = (1 - f) * rows[j0] + f * rows[j1]  # each entry as on its own: the same numbers
            return row[:6], row[6:12], float(row[12])

        p_rs, p_dp, theta = at(k)
        p_rs_next, _, _ = at(k + 1)
        return SetPoint(p_rs, p_rs_next, T_from_pose(p_rs), p_dp, theta)

    def step(self) -> Sample:
        """One control sample."""
        k = self.k
        dt = self.cfg.dt
        j, phase = self._index(k)
        obs = self.observer.sample(self.plant)
        sp = self.setpoint(k)
        cmd = self.method.step(obs, sp)
        # Truth, for the record only.
        plant = self.plant
        T_pb_pe = plant.T_pb_pe()
        p_true = pose_from_T(se3_inv(plant.T_pb_ref()) @ plant.T_pb_se())
        drop = obs.dropout
        sample = Sample(
            k,
            k * dt,
            phase,
            sp.p_rs_d.copy(),
            p_true,
            obs.p_rs.copy() if obs.p_rs is not None else np.full(6, math.nan),
            np.asarray(cmd.p_dp, float).copy(),
            self.plan.p_dp[j].copy(),
            pose_from_T(T_pb_pe),
            sp.theta_d,
            self.plant.stage_theta(),
            (drop["platform"], drop["head"]),
            cmd.damped,
            self._last_limited,
        )
        if self.on_sample is not None:
            self.on_sample(obs, cmd.u_arm / dt, cmd.u_cranks / dt, cmd.u_stage / dt, sample)
        self.plant.command(cmd.u_arm / dt, cmd.u_cranks / dt, cmd.u_stage / dt)
        lim = self.plant.step(self._expose, only_after=self.observer.exposure_substep)
        self._last_limited = lim.clamped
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
