"""twin/plant/plant.py with dynamic drives: transport delay, first-order lag, acceleration caps."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import numpy as np
import pytest

from twin.model.cell import Cell
from twin.model.control_interval import CONTROL_DT, PHYSICS_DT
from twin.model.timing import TIMING_PROFILES, DriveResponse, TimingProfile
from twin.native import kernel
from twin.plant.plant import Plant, PlantConfig

TAU_S = 0.020
"""Lag of the test profile: two physics steps."""


def _plant(cell: Cell, timing: TimingProfile) -> Plant:
    return Plant(cell, config=PlantConfig(drives=timing))


@pytest.fixture
def lagging(cell: Cell) -> Iterator[Plant]:
    """A plant whose drives lag by TAU_S with 10 ms of transport and no acceleration caps."""
    t = TimingProfile(
        name="custom",
        transport_ms=10,
        arm=DriveResponse(TAU_S),
        cranks=DriveResponse(TAU_S),
        stage=DriveResponse(TAU_S),
    )
    p = _plant(cell, t)
    yield p
    p.close()


def test_a_velocity_step_answers_as_a_first_order_lag_after_the_transport_delay(
    lagging: Plant,
) -> None:
    """A 0.1 rad/s step moves nothing for 10 ms, then each joint's speed follows
    u (1 - exp(-t / tau)) and its angle the integral of that, to 1e-6 rad."""
    u = 0.1
    q0, c0, s0 = lagging.arm_q(), lagging.crank_q(), lagging.stage_theta()
    lagging.command(np.full(6, u), np.full(6, u), u)
    lagging.step()
    # Substep 0 waits for the command; substeps 1 and 2 follow it.
    a = 1.0 - math.exp(-PHYSICS_DT / TAU_S)
    v1 = u * a
    v2 = v1 + (u - v1) * a
    expected = (v1 + v2) * PHYSICS_DT
    np.testing.assert_allclose(lagging.arm_q() - q0, expected, atol=1e-6)
    np.testing.assert_allclose(lagging.crank_q() - c0, expected, atol=1e-6)
    assert lagging.stage_theta() - s0 == pytest.approx(expected, abs=1e-6)
    # One interval later the speed is at 1 - exp(-50 ms / tau) of the step (93 %).
    for _ in range(2):
        lagging.step()
    t_s = 3 * CONTROL_DT - 0.010
    np.testing.assert_allclose(lagging.arm_qd(), u * (1 - math.exp(-t_s / TAU_S)), rtol=1e-4)


def test_the_command_held_long_enough_is_followed_exactly(lagging: Plant) -> None:
    """After 10 tau of a constant command the joints move at the commanded speed (1e-6 rad/s)."""
    lagging.command(np.full(6, 0.05), np.zeros(6), 0.0)
    for _ in range(10):
        lagging.step()
    np.testing.assert_allclose(lagging.arm_qd(), 0.05, atol=1e-6)


def test_acceleration_caps_make_a_large_step_a_ramp(cell: Cell) -> None:
    """In the cell profile the arm's J1 reaches a 3 rad/s command no faster than its cap
    (975 deg/s^2): its speed after 90 ms is the cap times the 80 ms since the command arrived."""
    timing = TIMING_PROFILES["cell"]
    p = _plant(cell, timing)
    try:
        cmd = np.zeros(6)
        cmd[0] = 3.0
        p.command(cmd, np.zeros(6), 0.0)
        for _ in range(3):
            p.step()
        cap = timing.arm.accel_max[0]
        assert p.arm_qd()[0] == pytest.approx(cap * 0.080, rel=1e-3)
        assert p.arm_qd()[0] < 3.0
    finally:
        p.close()


def test_ideal_timing_keeps_the_drives_exact(cell: Cell) -> None:
    """With the ideal profile a step is followed within the same interval (1e-5 rad)."""
    p = _plant(cell, TIMING_PROFILES["ideal"])
    try:
        q0 = p.arm_q()
        p.command(np.full(6, 0.1), np.zeros(6), 0.0)
        p.step()
        np.testing.assert_allclose(p.arm_q() - q0, 0.1 * CONTROL_DT, atol=1e-5)
    finally:
        p.close()


@pytest.mark.skipif(kernel("drives").compiled is None, reason="the compiled step was not built")
def test_the_compiled_drive_step_is_the_numpy_reference(cell: Cell) -> None:
    """Under the cell's drives, with commands that hit the speed, acceleration and position
    limits, the compiled drive step and the numpy one move two plants identically: the same
    drive velocities, joint angles and clamping flags, bit for bit, over 80 intervals (2.4 s)."""
    plants = [_plant(cell, TIMING_PROFILES["cell"]) for _ in range(2)]
    try:
        rng = np.random.default_rng(7)
        clamped = np.zeros(4, bool)
        signs = rng.choice([-1.0, 1.0], 13)
        for k in range(80):
            # Far beyond every speed limit, one way, until the joints reach their ends; then random
            # commands within the limits, a new one every interval.
            v = 10.0 * signs if k < 30 else rng.normal(0.0, 0.3, 13)
            qd_arm, qd_cranks, thetad = v[:6], v[6:12], float(v[12])
            flags = []
            for chosen, p in zip(
                (contextlib.nullcontext(), kernel("drives").reference()), plants, strict=True
            ):
                with chosen:
                    p.command(qd_arm, qd_cranks, thetad)
                    flags.append(p.step())
            a, b = plants
            assert np.array_equal(a._v_drive, b._v_drive)
            assert np.array_equal(a.arm_q(), b.arm_q()) and np.array_equal(a.crank_q(), b.crank_q())
            assert a.stage_theta() == b.stage_theta()
            for fa, fb in zip(flags[0], flags[1], strict=True):
                assert np.array_equal(fa, fb)
            f = flags[0]
            clamped |= [f.arm_speed.any(), f.arm_position.any(), f.crank_speed.any(), f.stage]
        assert clamped.all()  # every kind of clamp was met
    finally:
        for p in plants:
            p.close()
