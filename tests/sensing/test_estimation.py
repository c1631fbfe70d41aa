"""twin/estimation.py: the pose and stage filters smooth without bias, coast and wrap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.model.errors import CellConfigError
from twin.model.frames import T_from_pose, pose_from_T, rot_x, wrap_angle
from twin.sensing.estimation import EstimatorConfig, OrientationChart, PoseFilter, StageFilter

DT = 0.03
SIGMA = np.array([1e-4, 1e-4, 2e-4, 5e-4, 5e-4, 5e-4])  # [m, m, m, rad, rad, rad]


def _truth(k: int) -> np.ndarray:
    """Constant-velocity motion: 20 mm/s along x, 0.05 rad/s in gamma."""
    t = k * DT
    return np.array([0.1 + 0.02 * t, -0.05, 0.5, 0.2 + 0.05 * t, 0.1, -0.3])


def _noisy(rng: np.random.Generator, x: np.ndarray) -> np.ndarray:
    return T_from_pose(x + rng.normal(0.0, SIGMA))


def _err(f: PoseFilter, x: np.ndarray) -> np.ndarray:
    e = pose_from_T(f.T) - x
    e[3:] = wrap_angle(e[3:])
    return e


def test_filter_reduces_scatter_without_bias() -> None:
    """On constant-velocity motion (and a motion model of 0.01 m/s^2, 0.02 rad/s^2) the filter cuts
    the scatter by at least 40 %, with its mean near 0."""
    rng = np.random.default_rng(10)
    f = PoseFilter(DT, np.diag(SIGMA**2), EstimatorConfig(accel_linear=0.01, accel_angular=0.02))
    raw, filt = [], []
    for k in range(1000):
        x = _truth(k)
        T = _noisy(rng, x)
        f.step(T)
        if k >= 100:  # converged
            e_raw = pose_from_T(T) - x
            raw.append(e_raw)
            filt.append(_err(f, x))
    raw_std = np.std(raw, axis=0)
    filt = np.array(filt)
    assert np.all(np.std(filt, axis=0) < 0.6 * raw_std)
    # Bias: the mean error is below 3 standard errors of the raw noise over 900 samples.
    assert np.all(np.abs(filt.mean(axis=0)) < 3 * raw_std / math.sqrt(900))


def test_filter_rides_through_a_half_second_dropout() -> None:
    """Through 0.5 s without measurements the coasting error stays inside 4 sigma of the filter's
    own growing covariance (and under 1 mm); after it the filter reconverges."""
    rng = np.random.default_rng(11)
    f = PoseFilter(DT, np.diag(SIGMA**2), EstimatorConfig())
    for k in range(300):
        f.step(_noisy(rng, _truth(k)))
    n_drop = round(0.5 / DT)
    for k in range(300, 300 + n_drop):
        f.step(None)
        assert np.all(np.isfinite(f.T))
        e = _err(f, _truth(k))
        assert np.all(np.abs(e) < 4.0 * np.sqrt(np.diag(f.P_pose)))
        assert np.linalg.norm(e[:3]) < 1e-3
    for k in range(300 + n_drop, 400 + n_drop):
        f.step(_noisy(rng, _truth(k)))
    assert np.linalg.norm(_err(f, _truth(400 + n_drop - 1))[:3]) < 2e-4


def test_angle_wrap_at_pi_is_continuous() -> None:
    """Through gamma = +-pi the filtered rotation follows the truth and the chart angle keeps going."""
    rng = np.random.default_rng(12)
    f = PoseFilter(DT, np.diag(SIGMA**2), EstimatorConfig())
    worst = 0.0
    prev = None
    for k in range(400):
        x = np.array(
            [0.0, 0.0, 0.5, math.pi - 1.0 + 0.2 * k * DT, 0.05, 0.0]
        )  # crosses pi at k ~ 167
        f.step(_noisy(rng, x))
        if k > 50:
            worst = max(worst, abs(_err(f, x)[3]))
            g = f.chart_state[3]
            if prev is not None:
                assert abs(g - prev) < 0.05  # no 2 pi jump in the state
            prev = g
    assert worst < 5e-3
    assert f.chart_state[3] > math.pi  # unwrapped past pi


def test_chart_round_trip() -> None:
    """from_chart inverts to_chart for a turned chart, including near the plain ZYX lock."""
    chart = OrientationChart(rot_x(0.3).T, rot_x(-math.pi / 2))
    T = T_from_pose([0.1, 0.2, 0.3, 0.4, math.pi / 2 - 1e-3, -0.2])
    np.testing.assert_allclose(chart.from_chart(chart.to_chart(T)), T, atol=1e-9)


def test_stage_filter_smooths_the_encoder() -> None:
    """With a 0.01 rad/s^2 motion model the stage filter cuts the encoder noise by 40 % on a steady turn."""
    rng = np.random.default_rng(13)
    noise = 1e-4
    f = StageFilter(DT, noise**2, EstimatorConfig(accel_stage=0.01))
    errs = []
    for k in range(600):
        th = 0.3 * k * DT
        f.step(th + rng.normal(0, noise))
        if k > 100:
            errs.append(f.theta - th)
    assert np.std(errs) < 0.6 * noise
    assert abs(np.mean(errs)) < 3 * noise / math.sqrt(500)
    assert f.rate == pytest.approx(0.3, abs=0.01)


def test_bad_estimator_config_is_refused() -> None:
    """A non-positive acceleration model raises CellConfigError naming the field."""
    with pytest.raises(CellConfigError, match="accel_linear"):
        EstimatorConfig(accel_linear=0.0)


def test_steady_state_recursion_agrees_with_the_full_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """Once its gain has settled a filter runs filterpy's steady-state recursion, leaves it at a
    dropout and returns after; its states stay within rounding of the full recursion's."""
    import twin.sensing.estimation as estimation

    def run(steady_tolerance: float) -> tuple[np.ndarray, list[bool], np.ndarray]:
        monkeypatch.setattr(estimation, "STEADY_TOLERANCE", steady_tolerance)
        rng = np.random.default_rng(12)
        f = PoseFilter(DT, np.diag(SIGMA**2), EstimatorConfig())
        s = StageFilter(DT, 1e-8, EstimatorConfig())
        states, steady = [], []
        for k in range(400):
            dropout = 150 <= k < 160
            f.step(None if dropout else _noisy(rng, _truth(k)))
            s.step(0.01 * k + rng.normal(0.0, 1e-4))
            states.append(np.concatenate([f.chart_state, f.chart_rates, [s.theta, s.rate]]))
            steady.append(f._recursion.steady)
        return np.array(states), steady, f.P_pose

    tolerance = estimation.STEADY_TOLERANCE
    full, never, P_full = run(-1.0)  # a negative tolerance: the gain never counts as settled
    fast, steady, P_fast = run(tolerance)
    assert not any(never)
    # Settled within 60 samples; out of it through the dropout; settled again 60 samples later.
    assert all(steady[60:150]) and not any(steady[150:161]) and all(steady[220:])
    np.testing.assert_allclose(fast, full, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(P_fast, P_full, rtol=1e-12)
