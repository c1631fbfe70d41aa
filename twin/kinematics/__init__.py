"""Kinematics: the serial arm (FK, Jacobian, IK) and the 6-RSS (leg IK, Newton FK).

Layer 2 of the twin (design.md §13): pure functions of the cell, no simulator.
"""

from twin.kinematics.rss import crank_tips, leg_points, rss_fk, rss_ik
from twin.kinematics.serial import (
    arm_fk,
    arm_fk_and_jacobian,
    arm_ik,
    arm_jacobian,
    check_joint_limits,
    manipulability,
)

__all__ = [
    "crank_tips",
    "leg_points",
    "rss_fk",
    "rss_ik",
    "arm_fk",
    "arm_fk_and_jacobian",
    "arm_ik",
    "arm_jacobian",
    "check_joint_limits",
    "manipulability",
]
