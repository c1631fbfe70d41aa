"""Helpers of the control-law tests: finite-difference Jacobians and a measured relative pose."""

from __future__ import annotations

import numpy as np

from twin.kinematics.serial import arm_fk
from twin.model.cell import Cell
from twin.model.frames import rot_z, se3
from twin.model.pose_error import pose_error


def fd_jacobian(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Central differences of a pose-vector function (angles wrapped) w.r.t. q."""
    cols = []
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = h
        cols.append(pose_error(f(q + dq), f(q - dq)) / (2 * h))
    return np.column_stack(cols)


def relative_setup(cell: Cell) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A measured relative pose at home and the fixed T_ref_sb it implies."""
    q = np.array(cell.arm.home_q)
    T_ref_sb = se3(rot_z(0.7), [-1.1, 0.3, -0.25])  # any fixed frame offset (the measurement's)
    T_ref_se = T_ref_sb @ arm_fk(cell.arm, cell.head, q)
    return q, T_ref_sb, T_ref_se
