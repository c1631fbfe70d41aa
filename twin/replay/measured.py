"""The measured experiment table of a log: the paper's metrics from what the cell's sensor saw,
the desired relative pose against the measured one (Eq. 16-18 on each measurement, with the
stage encoder at the exposure's instant), per axis: MAE, RMSE, std and max over the course, and
the steady error over the hold's last second.

These are *measured* errors, not true ones: they hold the sensor's noise and know nothing of what
the sensor cannot see (a calibration error of the sensor itself). A second log given as the
baseline gives the reductions against it, as the paper's tables give them against Non-C.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.logs import CellLog
from twin.model.control_interval import CONTROL_DT
from twin.model.pose_error import AXES, pose_error_mm_deg
from twin.model.rotation_arrays import matrices_from_quats, zyx_from_matrices
from twin.replay.log_course import LogCourse, course_mask, desired_at
from twin.run.metrics import AxisStats, PhaseMasks, error_stats, reduction_pct

__all__ = ["MeasuredErrors", "measured_errors", "transforms", "reductions", "relative_pose"]

Vec = NDArray[np.float64]


class MeasuredErrors(NamedTuple):
    """The log's relative errors as its sensor measured them."""

    t: Vec
    """(N,) exposure times of the measurements with both objects [s]."""
    errors: Vec
    """(N, 6) desired minus measured relative pose [mm, deg]."""
    stats: AxisStats
    """The metrics over the course (and the hold's last second)."""
    used: int
    """Measurements with both objects measured."""
    skipped: int
    """Measurements left out (an object not measured)."""


def transforms(poses7: Vec) -> Vec:
    """(N, 4, 4) transforms of (N, 7) positions and xyzw quaternions."""
    p = np.asarray(poses7, float)
    T = np.zeros((len(p), 4, 4))
    T[:, :3, :3] = matrices_from_quats(np.column_stack([p[:, 6], p[:, 3:6]]))
    T[:, :3, 3] = p[:, :3]
    T[:, 3, 3] = 1.0
    return T


def relative_pose(T_pe: Vec, T_se: Vec, theta: Vec) -> Vec:
    """(N, 6) Eq. 16-18 per measurement: F_se in F_ref from the two poses in F_ps and the stage
    angle [m, rad]."""
    R_pe, p_pe = T_pe[:, :3, :3], T_pe[:, :3, 3]
    R_se, p_se = T_se[:, :3, :3], T_se[:, :3, 3]
    R_pe_se = np.einsum("nji,njk->nik", R_pe, R_se)
    p_pe_se = np.einsum("nji,nj->ni", R_pe, p_se - p_pe)
    c, s = np.cos(theta), np.sin(theta)
    # Eq. 17: inv(T_pe_ref(theta)) = Rz(theta), the stage's turn about F_pe's z.
    Rz = np.zeros((len(theta), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    R = np.einsum("nij,njk->nik", Rz, R_pe_se)
    p = np.einsum("nij,nj->ni", Rz, p_pe_se)
    return np.column_stack([p, zyx_from_matrices(R)])


def measured_errors(log: CellLog, lc: LogCourse) -> MeasuredErrors:
    """The measured relative errors of every measurement with both objects, and their metrics."""
    both = log.measured("platform") & log.measured("head")
    t = log.exposure_s[both]
    theta = np.interp(t, log.t_s, log.theta)
    rel = relative_pose(
        transforms(log.pose_ps["platform"][both]), transforms(log.pose_ps["head"][both]), theta
    )
    e = pose_error_mm_deg(desired_at(lc, t), rel)
    course = course_mask(lc, t)
    end = lc.course_start_s + (lc.n_course - 1) * CONTROL_DT
    steady = (t > end + 1e-9) & (t > t[-1] - 1.0 + 1e-9) if len(t) else np.zeros(0, bool)
    return MeasuredErrors(
        t, e, error_stats(e, PhaseMasks(course, steady)), int(both.sum()), int((~both).sum())
    )


def reductions(m: AxisStats, baseline: AxisStats) -> dict[str, float]:
    """The paper's reductions of a log's errors against a baseline's [%] (mean per axis)."""
    mp, mo = reduction_pct(m.mae, baseline.mae)
    rp, ro = reduction_pct(m.rmse, baseline.rmse)
    return {"mae_position": mp, "mae_orientation": mo, "rmse_position": rp, "rmse_orientation": ro}


def stats_document(s: AxisStats) -> dict[str, Any]:
    """summary.json's per-axis metrics of measured errors."""
    return {k: {a: float(v[a]) for a in AXES} for k, v in s.as_dict().items()}
