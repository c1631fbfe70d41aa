"""Error injection: the true cell = the nominal cell + the errors of design.md §4.

Only the plant and the metrics may see the true cell; controllers and planners get the nominal one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from twin.model.cell import ArmJoint, Cell, SerialArm
from twin.model.errors import CellConfigError
from twin.model.frames import pose_from_T, rot_zyx, rotvec_to_R, se3, zyx_from_rot
from twin.model.ranges import NumberRange

__all__ = [
    "CALIB_SHIFT_MM",
    "CALIB_TURN_DEG",
    "ARM_ERROR_MM",
    "CalibrationError",
    "ArmKinematicError",
    "random_arm_error",
    "true_cell",
]

CALIB_SHIFT_MM = NumberRange(-500.0, 500.0, "mm")
"""Accepted serial-base translation error per axis: beyond half a metre it is not a calibration."""
CALIB_TURN_DEG = NumberRange(-30.0, 30.0, "deg")
"""Accepted serial-base rotation error per axis."""
ARM_ERROR_MM = NumberRange(0.0, 5.0, "mm")
"""Accepted scale of the arm's kinematic error: real arms are accurate to tenths of a mm."""


@dataclass(frozen=True)
class CalibrationError:
    """Serial base calibration error (design.md §4): true base = nominal moved, then turned.

    The true origin is the nominal one moved by (dx, dy, dz) along F_pb's axes; the true
    orientation is the nominal one turned by Rz(rz) Ry(ry) Rx(rx) about its own origin, with the
    rotation axes those of F_pb: R_true = R_err @ R_nominal.
    """

    dx: float = 0.0
    """Translation error along F_pb x [m]."""
    dy: float = 0.0
    """Translation error along F_pb y [m]."""
    dz: float = 0.0
    """Translation error along F_pb z [m]."""
    rx: float = 0.0
    """Rotation error about F_pb x [rad]."""
    ry: float = 0.0
    """Rotation error about F_pb y [rad]."""
    rz: float = 0.0
    """Rotation error about F_pb z [rad]."""

    def __post_init__(self) -> None:
        # Checked in the units of the ranges, rounded so that mm/deg -> SI -> mm/deg stays inside.
        for name in ("dx", "dy", "dz"):
            CALIB_SHIFT_MM.check(f"calibration error {name}", round(getattr(self, name) * 1e3, 9))
        for name in ("rx", "ry", "rz"):
            CALIB_TURN_DEG.check(
                f"calibration error {name}", round(math.degrees(getattr(self, name)), 9)
            )

    @classmethod
    def from_mm_deg(
        cls, dx: float, dy: float, dz: float, rx: float = 0.0, ry: float = 0.0, rz: float = 0.0
    ) -> CalibrationError:
        """Build from millimetres and degrees (the units of the CLI and the GUI)."""
        r = math.radians
        return cls(dx / 1e3, dy / 1e3, dz / 1e3, r(rx), r(ry), r(rz))

    def apply(self, T_pb_sb_nominal: np.ndarray) -> np.ndarray:
        """True T_pb_sb (4, 4) from the nominal one."""
        R_err = rot_zyx(self.rz, self.ry, self.rx)
        return se3(
            R_err @ T_pb_sb_nominal[:3, :3], T_pb_sb_nominal[:3, 3] + [self.dx, self.dy, self.dz]
        )


@dataclass(frozen=True)
class ArmKinematicError:
    """Serial arm kinematic error (design.md §4): joint origin offsets and joint zero offsets."""

    origin_offsets_m: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),) * 6
    """Offset of each joint origin in its parent link [m], (6 x 3): link length errors."""
    zero_offsets_rad: tuple[float, ...] = (0.0,) * 6
    """Joint zero offsets [rad] (6,): the true joint angle is the encoder reading plus this."""

    def __post_init__(self) -> None:
        if len(self.origin_offsets_m) != 6 or len(self.zero_offsets_rad) != 6:
            raise CellConfigError("arm kinematic error: needs 6 origin offsets and 6 zero offsets")
        vals = np.concatenate([np.ravel(self.origin_offsets_m), self.zero_offsets_rad])
        if not np.all(np.isfinite(vals)):
            raise CellConfigError("arm kinematic error: every offset must be finite")

    def apply(self, arm: SerialArm) -> SerialArm:
        """The true arm: each joint origin moved, and turned about its own axis by the zero offset."""
        joints = []
        for j, d, dq in zip(arm.joints, self.origin_offsets_m, self.zero_offsets_rad, strict=True):
            # Turning the origin frame about the joint axis commutes with the joint's own rotation,
            # so the true link sits at q_encoder + dq.
            R = j.T_parent_joint[:3, :3] @ rotvec_to_R(np.asarray(j.axis) * dq)
            yaw, pitch, roll = zyx_from_rot(R)
            x0, y0, z0 = j.origin_xyz
            xyz = (x0 + d[0], y0 + d[1], z0 + d[2])
            joints.append(replace(j, origin_xyz=xyz, origin_rpy=(roll, pitch, yaw)))
        typed: tuple[ArmJoint, ...] = tuple(joints)
        return replace(arm, joints=typed)


def random_arm_error(scale_m: float, seed: int) -> ArmKinematicError:
    """A seeded arm error: origin offsets N(0, scale/sqrt(3)) per axis, zero offsets of equal effect.

    scale_m [m] is the typical length error per joint (the arm's absolute accuracy is of that
    order at the tip); zero offsets are scaled so that each moves the tip by about scale_m
    (divided by a 1 m lever).
    """
    ARM_ERROR_MM.check("arm error scale", round(scale_m * 1e3, 9))
    rng = np.random.default_rng(seed)
    off = rng.normal(0.0, scale_m / math.sqrt(3.0), size=(6, 3))
    zero = rng.normal(0.0, scale_m / 1.0, size=6)
    return ArmKinematicError(
        tuple(tuple(float(v) for v in row) for row in off),  # type: ignore[misc]
        tuple(float(v) for v in zero),
    )


def true_cell(
    nominal: Cell,
    calib: CalibrationError | None = None,
    arm_error: ArmKinematicError | None = None,
) -> Cell:
    """The true cell: nominal with the serial base calibration error and the arm error applied."""
    cell = nominal
    if calib is not None:
        T = calib.apply(nominal.T_pb_sb)
        cell = replace(cell, pose_pb_sb=tuple(float(v) for v in pose_from_T(T)))  # type: ignore[arg-type]
    if arm_error is not None:
        cell = replace(cell, arm=arm_error.apply(cell.arm))
    return cell
