"""twin/stability.py: the paper's conditions and the real recursion's spectral radius."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.control.gains import GAIN_PRESETS, Gains
from twin.control.pblf import J_w
from twin.control.stability import stability_check
from twin.kinematics.serial import arm_fk
from twin.model.cell import Cell
from twin.model.frames import pose_from_T


def _jw(cell: Cell) -> np.ndarray:
    q = np.array(cell.arm.home_q)
    T = arm_fk(cell.arm, cell.head, q)
    return J_w(cell, q, T[:3, :3], pose_from_T(T))


def test_spectral_radius_by_hand(cell: Cell) -> None:
    """For the sim gains the roots of z^2 - a z - k_s1 (a = 1 - k_s1 (1 + lambda) - k_s2) give rho."""
    g = GAIN_PRESETS["sim"]
    a = 1 - 0.23 * 1.1 - 0.05
    rho = max(
        abs((a + math.sqrt(a * a + 4 * 0.23)) / 2), abs((a - math.sqrt(a * a + 4 * 0.23)) / 2)
    )
    r = stability_check(g, _jw(cell))
    assert r.spectral_radius == pytest.approx(rho, rel=1e-9)
    assert r.recursion_stable
    assert r.lag_per_speed_s == pytest.approx(0.03 / (0.23 * 0.10 + 0.05))


def test_both_presets_are_stable_and_too_much_gain_is_not(cell: Cell) -> None:
    """sim and exp gains give rho < 1; k_s1 = 1.5 gives rho > 1."""
    J = _jw(cell)
    for g in GAIN_PRESETS.values():
        assert stability_check(g, J).recursion_stable
    assert not stability_check(Gains(k_s1=1.5), J).recursion_stable


def test_paper_conditions_are_reported_with_margins(cell: Cell) -> None:
    """The Eq. 41/44 check returns a verdict consistent with its margins."""
    r = stability_check(GAIN_PRESETS["sim"], _jw(cell))
    assert r.paper_conditions_hold == (r.mu2_margin > 0 and r.mu4_margin > 0)
    assert np.isfinite(r.mu2_margin) and np.isfinite(r.mu4_margin)
