"""twin/injection.py: the true cell differs from the nominal exactly by the injected error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.kinematics.serial import arm_fk
from twin.model.cell import Cell
from twin.model.errors import RangeError
from twin.model.frames import rot_zyx
from twin.model.injection import ArmKinematicError, CalibrationError, random_arm_error, true_cell
from twin.plant.plant import Plant


def test_calibration_error_moves_then_turns_the_serial_base(cell: Cell) -> None:
    """True T_pb_sb = [R_err R_nom, p_nom + d] with R_err = Rz(rz) Ry(ry) Rx(rx) in F_pb axes."""
    err = CalibrationError.from_mm_deg(20, -10, 5, 0.5, -1.0, 2.0)
    true = true_cell(cell, err)
    R_err = rot_zyx(math.radians(2.0), math.radians(-1.0), math.radians(0.5))
    np.testing.assert_allclose(
        true.T_pb_sb[:3, 3] - cell.T_pb_sb[:3, 3], [0.02, -0.01, 0.005], atol=1e-12
    )
    np.testing.assert_allclose(true.T_pb_sb[:3, :3], R_err @ cell.T_pb_sb[:3, :3], atol=1e-12)
    assert true.arm == cell.arm and true.leader == cell.leader


def test_zero_offsets_shift_the_joint_angles(cell: Cell) -> None:
    """With only zero offsets, true FK(q) equals nominal FK(q + offsets)."""
    dq = (0.001, -0.002, 0.0015, 0.003, -0.001, 0.002)
    true = true_cell(cell, arm_error=ArmKinematicError(zero_offsets_rad=dq))
    q = np.array(cell.arm.home_q)
    np.testing.assert_allclose(
        arm_fk(true.arm, true.head, q), arm_fk(cell.arm, cell.head, q + np.array(dq)), atol=1e-12
    )


def test_origin_offsets_move_the_joints(cell: Cell) -> None:
    """An origin offset of J3 lengthens the upper arm by exactly that amount at q = 0."""
    off = [(0.0, 0.0, 0.0)] * 6
    off[2] = (0.0, 0.0, 0.0004)
    true = true_cell(cell, arm_error=ArmKinematicError(origin_offsets_m=tuple(off)))
    d = (
        arm_fk(true.arm, true.head, np.zeros(6))[:3, 3]
        - arm_fk(cell.arm, cell.head, np.zeros(6))[:3, 3]
    )
    np.testing.assert_allclose(d, [0, 0, 0.0004], atol=1e-12)


def test_plant_simulates_the_true_cell(cell: Cell) -> None:
    """The plant's head tip is the true cell's FK, off the nominal prediction by the error."""
    true = true_cell(
        cell, CalibrationError.from_mm_deg(20, 20, 0), random_arm_error(0.0003, seed=5)
    )
    with Plant(true) as plant:
        q = plant.arm_q()
        T_true = true.T_pb_sb @ arm_fk(true.arm, true.head, q)
        T_nom = cell.T_pb_sb @ arm_fk(cell.arm, cell.head, q)
        np.testing.assert_allclose(plant.tip_link_T(), T_true, atol=1e-6)
        assert np.linalg.norm(plant.T_pb_se()[:3, 3] - T_nom[:3, 3]) > 0.02


def test_random_arm_error_is_seeded_and_scaled() -> None:
    """The same seed gives the same error; its size follows the scale."""
    a, b = random_arm_error(0.0003, 7), random_arm_error(0.0003, 7)
    assert a == b
    assert 1e-5 < np.std(np.ravel(a.origin_offsets_m)) < 1e-3


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dx": float("nan")}, r"calibration error dx must be in \[-500, 500\] mm, got nan"),
        ({"dy": 0.6}, r"calibration error dy must be in \[-500, 500\] mm, got 600.0"),
        ({"rz": 1.0}, r"calibration error rz must be in \[-30, 30\] deg, got 57.29"),
    ],
)
def test_bad_calibration_error_is_refused(kwargs: dict[str, float], match: str) -> None:
    """Non-finite or absurd calibration errors raise RangeError naming the field and its range."""
    with pytest.raises(RangeError, match=match):
        CalibrationError(**kwargs)


def test_calibration_error_at_its_bounds_is_accepted() -> None:
    """500 mm and 30 deg, given in mm and deg, survive the conversion to SI and back."""
    e = CalibrationError.from_mm_deg(500.0, -500.0, 0.0, 30.0, -30.0, 30.0)
    assert e.dx == 0.5 and e.rz == pytest.approx(math.radians(30.0))


def test_arm_error_scale_outside_its_range_is_refused() -> None:
    """A negative or a 10 mm arm error scale raises RangeError."""
    for scale_m in (-1.0, 0.010):
        with pytest.raises(RangeError, match=r"arm error scale must be in \[0, 5\] mm"):
            random_arm_error(scale_m, 0)
