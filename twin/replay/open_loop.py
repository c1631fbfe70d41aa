"""The twin's plant driven open-loop by a cell's recorded commands, one joint sample at a time.

Replay (``twin.replay.fidelity``) drives it through a whole log; shadow mode (``twin.shadow``)
through a live stream, sample by sample as they arrive. Both take the same steps, so that a log
fed live and the same log replayed give the same residuals:

* the plant starts where the first sample's encoders say (the platform's pose from the cranks by
  the 6-RSS forward kinematics, the arm's joints, the stage's angle);
* at each joint sample k (time t_k) its encoders are read (to compare with the recorded ones), its
  true platform and head are kept at t_k, the sample's velocity commands are sent and the plant
  steps one control interval, keeping its poses at every physics step (10 ms);
* a measurement exposed at t is compared with the kept poses nearest to t (``nearest``), seen
  from the sensor, noise-free: recorded minus simulated (``pose_residual``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from twin.kinematics.rss import rss_fk_pose
from twin.model.cell import Cell
from twin.model.control_interval import CONTROL_DT, PHYSICS_DT
from twin.model.injection import CalibrationError, random_arm_error, true_cell
from twin.model.rotation_arrays import zyx_from_matrices
from twin.model.triangles import Triangles
from twin.plant.plant import Plant, PlantConfig
from twin.run.scenario import Scenario

__all__ = ["OpenLoopPlant", "scenario_cell", "nearest", "pose_residual"]

Vec = NDArray[np.float64]


def scenario_cell(sc: Scenario, nominal: Cell) -> Cell:
    """The true cell a scenario describes (the nominal one with its errors)."""
    cal = CalibrationError.from_mm_deg(*sc.calib_error_mm_deg)
    arm = random_arm_error(sc.arm_error_mm / 1e3, sc.seed) if sc.arm_error_mm > 0 else None
    return true_cell(nominal, cal, arm)


class OpenLoopPlant:
    """A plant of the scenario's cell, stepped by the commands of the joint samples it takes."""

    def __init__(
        self,
        sc: Scenario,
        nominal: Cell,
        mandrel: Triangles | None,
        q_cranks: Sequence[float],
        q_arm: Sequence[float],
        theta: float,
        keep: int | None = None,
    ) -> None:
        """Start at the first sample's encoders; keep: how many kept poses to hold (the oldest
        go first; None: all of them, for a whole log)."""
        cell = scenario_cell(sc, nominal)
        self.plant = Plant(
            cell,
            mandrel,
            config=PlantConfig(drives=sc.timing, joint_motion=sc.joint_motion),
            q_arm=np.asarray(q_arm, float),
            p_p=rss_fk_pose(cell.leader, np.asarray(q_cranks, float)),
            theta=float(theta),
        )
        self.keep = keep
        self.t: list[float] = []
        """Times of the kept poses [s] (nearly in order: see ``nearest``)."""
        self.T_pb_pe: list[Vec] = []
        """The true platform in F_pb at each kept time."""
        self.T_pb_se: list[Vec] = []
        """The true head in F_pb at each kept time."""
        self.now_s: float | None = None
        """The plant's time on the cell's clock [s] (None before the first sample)."""
        self._u: tuple[Vec, Vec, float] | None = None

    def _kept(self, t: float) -> None:
        self.t.append(t)
        self.T_pb_pe.append(self.plant.T_pb_pe())
        self.T_pb_se.append(self.plant.T_pb_se())

    def take(
        self,
        t_s: float,
        u_arm: Sequence[float],
        u_cranks: Sequence[float],
        u_stage: float,
        last: bool = False,
    ) -> tuple[Vec, Vec, float]:
        """One joint sample at t_s: the plant's encoders there (arm, cranks [rad], stage [rad]),
        then its commands sent and one control interval stepped (none after the ``last``)."""
        enc = (self.plant.arm_q(), self.plant.crank_q(), float(self.plant.stage_theta()))
        self._kept(t_s)
        self.now_s = t_s
        if not last:
            self._u = (np.asarray(u_arm, float), np.asarray(u_cranks, float), float(u_stage))
            self.plant.command(*self._u)
            self._step(t_s)
        self._trim()
        return enc

    def _step(self, t_s: float) -> None:
        h = PHYSICS_DT

        def kept(j: int) -> None:
            self._kept(t_s + (j + 1) * h)

        self.plant.step(kept)
        self.now_s = t_s + CONTROL_DT

    def fill_until(
        self, t_s: float, u_arm: Sequence[float], u_cranks: Sequence[float], u_stage: float
    ) -> int:
        """Step on until the plant's time reaches t_s, the time of a sample whose commands are
        these, across samples that never came: each missing interval with the commands
        interpolated between the last sample's and these. How many intervals it stepped."""
        if self._u is None or self.now_s is None:
            return 0
        t0 = self.now_s - CONTROL_DT  # the last sample's time
        u0 = self._u
        u1 = (np.asarray(u_arm, float), np.asarray(u_cranks, float), float(u_stage))
        span = t_s - t0
        n = 0
        while self.now_s < t_s - 0.5 * CONTROL_DT:
            f = (self.now_s - t0) / span
            self.plant.command(
                (1.0 - f) * u0[0] + f * u1[0],
                (1.0 - f) * u0[1] + f * u1[1],
                (1.0 - f) * u0[2] + f * u1[2],
            )
            self._step(self.now_s)
            n += 1
        self._trim()
        return n

    def _trim(self) -> None:
        if self.keep is not None and len(self.t) > 2 * self.keep:
            cut = len(self.t) - self.keep
            del self.t[:cut], self.T_pb_pe[:cut], self.T_pb_se[:cut]

    def close(self) -> None:
        self.plant.close()


def nearest(times: Vec, t: Vec) -> NDArray[np.intp]:
    """For each instant of t, the index into ``times`` of the kept pose nearest to it (times in
    any order: they are sorted here, stably). Returns indices into the unsorted ``times``."""
    order = np.argsort(times, kind="stable")
    s = times[order]
    at = np.clip(np.searchsorted(s, t - 1e-9), 0, len(s) - 1)
    nearer = np.abs(s[np.maximum(at - 1, 0)] - t) < np.abs(s[at] - t)
    at = np.where(nearer, np.maximum(at - 1, 0), at)
    return order[at]


def pose_residual(T_rec: Vec, T_sim: Vec) -> Vec:
    """(N, 6) recorded minus simulated poses (N, 4, 4): positions [mm], and the rotation between
    them as ZYX angles [deg]."""
    dp = (T_rec[:, :3, 3] - T_sim[:, :3, 3]) * 1e3
    dR = np.einsum("nji,njk->nik", T_sim[:, :3, :3], T_rec[:, :3, :3])
    return np.column_stack([dp, np.degrees(zyx_from_matrices(dR))])
