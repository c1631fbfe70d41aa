"""The filters are filterpy's own KalmanFilter, loaded without scipy (start-up cost)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def test_sensing_loads_neither_scipy_nor_all_of_filterpy() -> None:
    code = (
        "import sys\n"
        "import twin.sensing.observer\n"
        "loaded = [m for m in ('scipy', 'filterpy.stats', 'filterpy.kalman') if m in sys.modules]\n"
        "print(','.join(loaded))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == ""


def test_the_class_is_filterpys_and_computes_as_filterpy() -> None:
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter
    from scipy.linalg import block_diag

    from twin.sensing import estimation
    from twin.sensing.estimation import EstimatorConfig, PoseFilter

    assert estimation.KalmanFilter is KalmanFilter
    f = PoseFilter(0.03, np.eye(6) * 1e-8, EstimatorConfig())
    assert isinstance(f._kf, KalmanFilter)
    q_lin = Q_discrete_white_noise(dim=2, dt=0.03, var=EstimatorConfig().accel_linear ** 2)
    q_ang = Q_discrete_white_noise(dim=2, dt=0.03, var=EstimatorConfig().accel_angular ** 2)
    assert np.array_equal(f._kf.Q, block_diag(q_lin, q_lin, q_lin, q_ang, q_ang, q_ang))
    assert np.array_equal(f._kf.F, block_diag(*([np.array([[1.0, 0.03], [0.0, 1.0]])] * 6)))
    # filterpy's optional likelihood (the one use of filterpy.stats) still works.
    f.step(np.eye(4))
    f.step(np.eye(4))
    assert np.isfinite(f._kf.log_likelihood)
