"""twin/metrics.py against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.run.metrics import error_stats, phase_masks, reduction_pct


def test_stats_by_hand() -> None:
    """MAE, RMSE, std, max over the course and the steady mean over the hold's last second."""
    t = np.arange(10) * 0.5
    phase = np.array([0, 1, 1, 1, 1, 2, 2, 2, 2, 2])
    e = np.zeros((10, 6))
    e[1:5, 0] = [1.0, -3.0, 2.0, -2.0]  # course errors on x [mm]
    e[:, 3] = 0.5  # constant angle error [deg]
    e[8:, 1] = [4.0, 6.0]  # last second of the hold (t = 4.0, 4.5) on y
    s = error_stats(e, phase_masks(t, phase))
    assert s.mae["x_mm"] == pytest.approx(2.0)
    assert s.rmse["x_mm"] == pytest.approx(math.sqrt((1 + 9 + 4 + 4) / 4))
    assert s.std["x_mm"] == pytest.approx(np.std([1.0, -3.0, 2.0, -2.0]))
    assert s.max_abs["x_mm"] == 3.0
    assert s.steady["y_mm"] == pytest.approx(5.0)
    assert s.steady["gamma_deg"] == pytest.approx(0.5)
    assert all(s.rmse[k] >= s.mae[k] for k in s.mae)


def test_reduction_the_papers_way() -> None:
    """The mean of per-axis reductions 1 - m/m_NonC, in percent."""
    m = {"x_mm": 1.0, "y_mm": 1.0, "z_mm": 3.0, "gamma_deg": 0.1, "beta_deg": 0.2, "alpha_deg": 0.3}
    n = {"x_mm": 2.0, "y_mm": 4.0, "z_mm": 3.0, "gamma_deg": 0.2, "beta_deg": 0.2, "alpha_deg": 0.6}
    pos, ori = reduction_pct(m, n)
    assert pos == pytest.approx(100 * (0.5 + 0.75 + 0.0) / 3)
    assert ori == pytest.approx(100 * (0.5 + 0.0 + 0.5) / 3)
