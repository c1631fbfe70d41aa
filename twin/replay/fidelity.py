"""The twin's fidelity to a log: its plant driven open-loop by the log's recorded commands, and
what its sensor would have seen compared with what the cell's did, sample by sample.

The plant starts where the log's first encoders say (the platform's pose from the cranks by the
6-RSS forward kinematics) and takes, at each joint sample, the velocity commands the cell's
controller sent then, through the drives' model of the scenario's timing. At every physics step
(10 ms) its true platform and head are kept; each recorded measurement is compared with the plant's
poses at its exposure instant, seen from the sensor (noise-free: the residual is the recorded
noise plus whatever the cell does that this twin does not). The residual's RMSE and max per axis,
for each object and for the encoders, say how faithful the twin is; ``parts_at_s`` says where the
head's position residual first passes ``part_mm``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.logs import OBJECTS, CellLog
from twin.model.pose_error import AXES
from twin.replay.log_course import LogCourse
from twin.replay.measured import transforms
from twin.replay.open_loop import OpenLoopPlant, nearest, pose_residual

__all__ = ["Fidelity", "fidelity", "PART_MM"]

Vec = NDArray[np.float64]

PART_MM = 1.0
"""The head's position residual [mm] beyond which the twin and the cell are said to part."""


class Fidelity(NamedTuple):
    """How far the open-loop twin's sensor readings are from the log's."""

    t: Vec
    """(N,) exposure times of the compared measurements [s]."""
    residual: dict[str, Vec]
    """Per object, (N, 6) recorded minus simulated pose in F_ps [mm, deg] (NaN: not measured)."""
    encoders: dict[str, Vec]
    """Per joint group (arm, cranks, stage), (M, n) recorded minus simulated encoders [deg]."""
    parts_at_s: float | None
    """When the head's position residual first passes ``part_mm`` [s] (None: never)."""
    part_mm: float
    """The threshold [mm]."""

    def document(self) -> dict[str, Any]:
        """summary.json's ``residual`` block: per object and axis its RMSE and max, with units."""
        out: dict[str, Any] = {}
        for o, r in self.residual.items():
            block = {}
            for j, a in enumerate(AXES):
                v = r[:, j]
                v = v[np.isfinite(v)]
                unit = a.rsplit("_", 1)[1]
                name = a.rsplit("_", 1)[0]
                block[name] = {
                    f"rmse_{unit}": float(np.sqrt(np.mean(v**2))) if len(v) else math.nan,
                    f"max_{unit}": float(np.max(np.abs(v))) if len(v) else math.nan,
                }
            out[o] = block
        out["encoders"] = {
            g: {
                "rmse_deg": float(np.sqrt(np.mean(e**2))),
                "max_deg": float(np.max(np.abs(e))),
            }
            for g, e in self.encoders.items()
        }
        out["parts_at_s"] = self.parts_at_s
        out["part_mm"] = self.part_mm
        out["compared"] = len(self.t)
        return out


def fidelity(log: CellLog, lc: LogCourse, part_mm: float = PART_MM) -> Fidelity:
    """Drive the plant of the scenario's cell by the log's commands and compare."""
    mandrel = lc.planned.mandrel
    run = OpenLoopPlant(
        lc.scenario,
        lc.nominal,
        mandrel.mesh if mandrel is not None else None,
        log.q_cranks[0],
        log.q_arm[0],
        float(log.theta[0]),
    )
    enc = {"arm": [], "cranks": [], "stage": []}  # type: ignore[var-annotated]
    n = log.n_joint_samples
    try:
        for k in range(n):
            arm, cranks, stage = run.take(
                float(log.t_s[k]), log.u_arm[k], log.u_cranks[k], float(log.u_stage[k]), k == n - 1
            )
            enc["arm"].append(arm)
            enc["cranks"].append(cranks)
            enc["stage"].append([stage])
    finally:
        run.close()
    T_ps_pb = lc.nominal.sensor.T_ps_pb
    times = np.asarray(run.t)
    sim = {
        "platform": T_ps_pb @ np.asarray(run.T_pb_pe),
        "head": T_ps_pb @ np.asarray(run.T_pb_se),
    }
    t = log.exposure_s
    at = nearest(times, t)
    residual = {}
    for o in OBJECTS:
        ok = log.measured(o)
        r = np.full((len(t), 6), np.nan)
        if ok.any():
            r[ok] = pose_residual(transforms(log.pose_ps[o][ok]), sim[o][at[ok]])
        residual[o] = r
    sims = {g: np.asarray(v, float)[:n] for g, v in enc.items()}
    recorded = {"arm": log.q_arm, "cranks": log.q_cranks, "stage": log.theta[:, None]}
    encoders = {g: np.degrees(recorded[g] - sims[g]) for g in recorded}
    head_mm = np.linalg.norm(residual["head"][:, :3], axis=1)
    beyond = np.flatnonzero(np.isfinite(head_mm) & (head_mm > part_mm))
    parts_at = float(t[beyond[0]]) if len(beyond) else None
    return Fidelity(t, residual, encoders, parts_at, part_mm)
