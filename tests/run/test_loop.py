"""twin/run/loop.py: the closed loop's behaviour, as design.md §9 and §10 predict it."""

from __future__ import annotations

import numpy as np
import pytest

from twin.control.gains import GAIN_PRESETS
from twin.control.registry import build_method
from twin.model.control_interval import CONTROL_DT
from twin.model.pose_error import pose_error_mm_deg
from twin.model.timing import TIMING_PROFILES
from twin.run.build import prepare_scenario
from twin.run.experiment import run_method
from twin.run.loop import ClosedLoop, LoopConfig, RunPlan
from twin.run.scenario import Scenario

SIM = GAIN_PRESETS["sim"]
IDEAL = TIMING_PROFILES["ideal"]


def _norm_mm(rec, mask=None):  # type: ignore[no-untyped-def]
    e = pose_error_mm_deg(rec.p_rs_d, rec.p_rs_true)
    n = np.linalg.norm(e[:, :3], axis=1)
    return n if mask is None else n[mask]


def test_pblf_converges_from_an_initial_offset_on_a_static_leader() -> None:
    """From ~20 mm off, PBLF closes the gap on a still leader; its mean error then stays under 0.2 mm."""
    prep = prepare_scenario(Scenario(trajectory="semicircle", duration_s=0.06, timing=IDEAL))
    rp = prep.run_plan
    static = RunPlan(
        rp.p_rs_d[:2].copy(), rp.theta_d[:2].copy(), rp.p_dp[:2].copy(), rp.q_arm0 + 0.015
    )
    assert prep.planned.mandrel is not None
    loop = ClosedLoop(
        prep.nominal,
        static,
        build_method("pblf", prep.nominal, SIM),
        LoopConfig(settle_s=4.0, hold_s=1.0),
        observer_cell=prep.nominal,
        mandrel_mesh=prep.planned.mandrel.mesh,
    )
    rec = loop.run()
    loop.close()
    n = _norm_mm(rec)
    assert n[0] > 10.0
    assert n[round(2.0 / CONTROL_DT)] < 0.05 * n[0]
    e_last = pose_error_mm_deg(rec.p_rs_d, rec.p_rs_true)[-33:, :3]
    assert np.linalg.norm(e_last.mean(axis=0)) < 0.2  # steady error [mm]
    assert np.max(n[-33:]) < 1.0  # measurement noise passes through, bounded


@pytest.fixture(scope="module")
def semicircle_runs():  # type: ignore[no-untyped-def]
    # The lag formula is the delay-free loop's: ideal timing.
    prep = prepare_scenario(Scenario(trajectory="semicircle", timing=IDEAL))
    return {m: run_method(prep, m).record for m in ("pblf", "pblf_ff")}


def test_pblf_lags_on_a_turning_stage_as_predicted_and_pblf_ff_does_not(semicircle_runs) -> None:  # type: ignore[no-untyped-def]
    """On the round side (head still in the world, stage turning) PBLF lags by v dt / (k_s1 lambda + k_s2)."""
    predicted = 0.02 * CONTROL_DT / (SIM.k_s1 * SIM.lam + SIM.k_s2) * 1e3  # [mm]: 8.2 mm
    for m, rec in semicircle_runs.items():
        window = (rec.t > 3.0 + 4.0) & (rec.t < 3.0 + 14.0)  # the big arc, at cruise speed
        med = float(np.median(_norm_mm(rec, window)))
        if m == "pblf":
            assert med == pytest.approx(predicted, rel=0.25)
        else:
            assert med < 0.3
    # Both settle to the same small steady error once the course stops.
    for rec in semicircle_runs.values():
        assert (
            np.max(np.abs(pose_error_mm_deg(rec.p_rs_d, rec.p_rs_true)[-33:, :3]).mean(axis=0))
            < 0.2
        )


def _steady_mm(calib_mm: float, method: str) -> float:
    # A short course (still in its speed ramp) and a long hold: the steady error of design.md §10.
    prep = prepare_scenario(
        Scenario(
            trajectory="semicircle",
            duration_s=0.6,
            hold_s=3.0,
            calib_error_mm_deg=(calib_mm, calib_mm, 0, 0, 0, 0),
            timing=IDEAL,
        )
    )
    rec = run_method(prep, method).record
    return float(
        np.linalg.norm(pose_error_mm_deg(rec.p_rs_d, rec.p_rs_true)[-33:, :3].mean(axis=0))
    )


def test_pblf_ignores_the_calibration_error_while_nonc_follows_it() -> None:
    """Over 1, 5 and 20 mm of base error, PBLF's steady error stays < 0.2 mm; Non-C's is the error."""
    for c in (1.0, 5.0, 20.0):
        assert _steady_mm(c, "pblf") < 0.2
        assert _steady_mm(c, "nonc") == pytest.approx(c * np.sqrt(2), rel=0.15)


def test_a_run_with_dropouts_completes_without_nan() -> None:
    """With 30 % of measurements lost, the run completes, records no NaN truth and still converges."""
    prep = prepare_scenario(Scenario(trajectory="semicircle", duration_s=1.5, dropout=0.3, seed=3))
    rec = run_method(prep, "pblf_ff").record
    assert rec.dropout.any()
    assert np.all(np.isfinite(rec.p_rs_true)) and np.all(np.isfinite(rec.p_p_true))
    assert np.linalg.norm(pose_error_mm_deg(rec.p_rs_d, rec.p_rs_true)[-33:, :3].mean(axis=0)) < 0.3


def test_runs_are_deterministic_for_a_seed() -> None:
    """Two runs of the same scenario and seed record identical trajectories."""
    prep = prepare_scenario(
        Scenario(trajectory="semicircle", duration_s=0.6, seed=7, hold_s=1.0, settle_s=0.5)
    )
    a = run_method(prep, "sots").record
    b = run_method(prep, "sots").record
    np.testing.assert_array_equal(a.p_rs_true, b.p_rs_true)
    np.testing.assert_array_equal(a.p_rs_meas, b.p_rs_meas)


def test_the_scenarios_joint_motion_reaches_the_plant_and_moves_a_run_only_in_its_last_digits() -> (
    None
):
    """A scenario's joint motion is its plant's; a short PBLF-FF run with pybullet's motors and
    solver gives the kinematic run's relative errors to 1 um at every sample (the measurement's
    noise is some 30 um) and its RMSE to 1e-3 of it; an unknown motion is refused, named."""
    from twin.model.errors import ScenarioError
    from twin.run.build import build_loop

    runs = {}
    for motion in ("kinematic", "pybullet"):
        sc = Scenario(methods=("pblf_ff",), duration_s=1.5, joint_motion=motion)
        prep = prepare_scenario(sc)
        loop = build_loop(prep, "pblf_ff")
        assert loop.plant.config.joint_motion == motion
        loop.close()
        runs[motion] = run_method(prep, "pblf_ff").record
    a, b = (pose_error_mm_deg(r.p_rs_d, r.p_rs_true) for r in runs.values())
    assert np.abs(a[:, :3] - b[:, :3]).max() < 1e-3
    rms_a, rms_b = (np.sqrt(np.mean(e[:, :3] ** 2, axis=0)) for e in (a, b))
    np.testing.assert_allclose(rms_a, rms_b, rtol=1e-3)
    with pytest.raises(ScenarioError, match="joint_motion must be kinematic or pybullet"):
        Scenario(joint_motion="euler")
