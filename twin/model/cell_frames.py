"""The chain of frames the methods and the plant share (Eq. 16-18 and Eq. 52), written once.

* Eq. 17: F_ref turns with the stage about F_pe's z axis by -theta: T_pe_ref = [[Rz(theta)^T, 0],
  [0, 1]] (design.md §2 and §11 on the sign).
* Eq. 16-18: the head tip relative to F_ref from the two measured poses and the stage angle,
  T_ref_se = inv(T_pe_ref(theta)) inv(T_ps_pe) T_ps_se. The serial base never appears.
* Eq. 52's offline chain: the head's set-point in the arm's base frame through the *nominal*
  calibration, T_sb_se = inv(T_pb_sb) T_pb_pe(p_d,p) T_pe_ref(theta_d) T_ref_se,d.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twin.model.cell import Cell
from twin.model.frames import T_from_pose, se3_inv

__all__ = ["T_pe_ref", "relative_pose", "follower_setpoint"]

Vec = NDArray[np.float64]
_I4 = np.eye(4)
_I4.flags.writeable = False
"""The 4 x 4 identity, made once (``T_pe_ref`` runs several times a sample)."""


def T_pe_ref(theta: float) -> Vec:
    """Eq. 17: pose (4, 4) of F_ref in F_pe at stage angle theta [rad]."""
    c, s = math.cos(theta), math.sin(theta)
    T = _I4.copy()
    # Rz(theta)^T = Rz(-theta)
    T[0, 0], T[0, 1], T[1, 0], T[1, 1] = c, s, -s, c
    return T


def relative_pose(T_ps_pe: ArrayLike, T_ps_se: ArrayLike, theta: float) -> Vec:
    """Eq. 16-18: T_ref_se (4, 4) from the platform and head poses in F_ps and theta [rad]
    (inv(T_pe_ref(theta)) is T_pe_ref(-theta): a rotation about z, its inverse its transpose)."""
    return T_pe_ref(-theta) @ se3_inv(T_ps_pe) @ np.asarray(T_ps_se, dtype=float)


def follower_setpoint(cell: Cell, p_dp: ArrayLike, theta_d: float, T_ref_se_d: ArrayLike) -> Vec:
    """T_sb_se,d (4, 4): the head's set-point seen from the arm base of ``cell`` (Eq. 52's chain).

    p_dp: leader pose (6,) [m, rad] in F_pb; theta_d: stage angle [rad]; T_ref_se_d: (4, 4) head
    tip in F_ref. With the nominal cell this is what an uncoordinated follower is told to do.
    """
    return (
        se3_inv(cell.T_pb_sb)
        @ T_from_pose(p_dp)
        @ T_pe_ref(theta_d)
        @ np.asarray(T_ref_se_d, float)
    )
