"""Kalman filtering of the measured poses and of the stage angle (Sec. 3.2, Eq. 6-14).

Each measured object gets a 12-state constant-velocity filter (``filterpy.kalman.KalmanFilter``)

    m = [x, xdot, y, ydot, z, zdot, gamma, gammadot, beta, betadot, alpha, alphadot]

    Eq. 6-7:   m(k+1) = A m(k) + w,  z(k) = C m(k) + v,   A = blockdiag([[1, dt], [0, 1]] x 6)
    Eq. 8-14:  the standard predict / update recursion (filterpy's).

observing the 6-DOF measured pose. Angle innovations are wrapped to [-pi, pi) (the state's angles
stay continuous through +-pi). A dropout runs the prediction only.

**Steady state.** The model is time-invariant, so the gain K converges: after some 50 to 90
samples a pose filter's changes by no more than the last bits of its largest entry (the stage
filter's, with its small encoder noise, after some 300). Once an update leaves it unchanged to
``STEADY_TOLERANCE`` (relative), the filter goes on with filterpy's steady-state recursion
(``predict_steadystate`` / ``update_steadystate``: the state only, with that gain), which costs a
third as much; a dropout leaves it (its prediction grows P again) and the full recursion runs until
the gain has settled anew. The states agree with the full recursion's to rounding (test).

**Orientation chart.** ZYX angles lock at beta = +-pi/2, and a head seen from the sensor can sit
near that (its course tangent along F_ps's z axis gives beta of about -68 deg at home). Each filter
therefore works in a chart of its own: its angles are the ZYX angles of R_pre R R_post, with R_pre
and R_post constant (``OrientationChart``). The sensing layer anchors the chart at the object's
home orientation and turns it so that the head's roll about its binormal y_se (how it turns when
it follows a curved surface) is the chart's gamma, which never locks; beta there is the spin about
the tool axis, which the courses keep small. Positions are not affected.

Noise covariances come from the configuration, not from tuning:

* R (measurement): the sensor's own pixel noise propagated through triangulation and the rigid fit
  at the object's home pose (``PhotogrammetrySensor.pose_covariance``).
* Q (process): a white-noise acceleration model whose standard deviations are the largest
  accelerations the objects are expected to have (``EstimatorConfig``), per axis.

The stage angle gets a 2-state filter [theta, thetadot] whose R is the encoder's noise variance
plus its quantisation variance (resolution^2 / 12).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twin.model.errors import CellConfigError
from twin.model.frames import T_from_pose, wrap_angle, zyx_from_rot
from twin.model.lapack import inv
from twin.sensing.kalman_import import kalman_filter_class

__all__ = ["EstimatorConfig", "OrientationChart", "PoseFilter", "StageFilter"]

Vec = NDArray[np.float64]
_POS = np.arange(0, 12, 2)
"""Indices of the pose components in the state (the velocities sit at odd indices)."""
KalmanFilter = kalman_filter_class()
"""filterpy's ``filterpy.kalman.KalmanFilter``, loaded without the rest of filterpy and the scipy
modules it drags in (``twin.sensing.kalman_import``)."""
STEADY_TOLERANCE = 1e-14
"""Largest change of the gain, relative to its largest entry, over one update at which a filter
counts as settled and switches to the steady-state recursion (the gain's rounding wobble is
about 2e-16)."""


class _Recursion:
    """Which recursion a filterpy filter runs: the full one until its gain settles, then the
    steady-state one (module docstring); one per filter."""

    def __init__(self, kf: Any) -> None:
        self._kf = kf
        self.steady = False

    def predict(self) -> None:
        """The prediction of one sample that has a measurement."""
        if self.steady:
            self._kf.predict_steadystate()
        else:
            self._kf.predict()

    def predict_only(self) -> None:
        """The prediction of a sample without a measurement: P grows, so the gain must settle
        again."""
        self._kf.predict()
        self.steady = False

    def update(self, z: Vec) -> None:
        """The update with measurement z (as filterpy takes it, already of its shape)."""
        kf = self._kf
        if self.steady:
            kf.update_steadystate(z)
            return
        K_before = kf.K
        kf.update(z, H=kf.H)  # H given: z taken as it is
        K = kf.K
        scale = float(np.max(np.abs(K)))
        self.steady = float(np.max(np.abs(K - K_before))) <= STEADY_TOLERANCE * scale


def _white_noise_q(dt: float, var: float) -> Vec:
    """Process noise (2, 2) of a white-noise acceleration of variance var over dt [s]: the
    matrix of filterpy's ``Q_discrete_white_noise(dim=2, dt, var)``, the same numbers."""
    return np.array([[0.25 * dt**4, 0.5 * dt**3], [0.5 * dt**3, dt**2]]) * var


def _block_diag(*blocks: Vec) -> Vec:
    """Block-diagonal matrix of square blocks (as scipy.linalg.block_diag)."""
    n = sum(len(b) for b in blocks)
    out = np.zeros((n, n))
    i = 0
    for b in blocks:
        out[i : i + len(b), i : i + len(b)] = b
        i += len(b)
    return out


@dataclass(frozen=True)
class EstimatorConfig:
    """Process-noise model of the filters: the accelerations the motion is expected to reach."""

    accel_linear: float = 0.05
    """Std of the objects' linear acceleration [m/s^2]. Courses run at <= 0.02 m/s; the built-in
    plans ask up to 0.03-0.16 m/s^2 of the head in the world (99th percentile 0.03-0.04)."""
    accel_angular: float = 0.3
    """Std of the objects' angular acceleration [rad/s^2]. The head turns at up to 0.9 rad/s at
    the semicircle's fillets, reached within a few samples; with 0.02 rad/s^2 the filter lagged
    there by up to 10 mm (measured), with 0.3 the lag vanishes and the noise is still cut."""
    accel_stage: float = 0.5
    """Std of the stage's angular acceleration [rad/s^2]."""
    initial_velocity_std: float = 0.05
    """Std of the velocity at initialisation [m/s or rad/s]: the cell may already be moving."""

    def __post_init__(self) -> None:
        for name in ("accel_linear", "accel_angular", "accel_stage", "initial_velocity_std"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise CellConfigError(f"estimator: {name} must be finite and > 0, got {v}")


@dataclass(frozen=True)
class OrientationChart:
    """Filter coordinates of a pose: position unchanged, angles = ZYX of R_pre @ R @ R_post."""

    R_pre: Vec
    """(3, 3) constant rotation applied on the left."""
    R_post: Vec
    """(3, 3) constant rotation applied on the right."""

    @staticmethod
    def identity() -> OrientationChart:
        """The plain ZYX angles of R."""
        return OrientationChart(np.eye(3), np.eye(3))

    def to_chart(self, T: Vec) -> Vec:
        """(4, 4) pose -> chart coordinates (6,) [m, rad]."""
        g, b, a = zyx_from_rot(self.R_pre @ T[:3, :3] @ self.R_post)
        x, y, z = T[:3, 3].tolist()
        return np.array([x, y, z, g, b, a])

    def from_chart(self, x: Vec) -> Vec:
        """Chart coordinates (6,) -> (4, 4) pose."""
        M = T_from_pose(x)
        M[:3, :3] = self.R_pre.T @ M[:3, :3] @ self.R_post.T
        return M


class PoseFilter:
    """12-state constant-velocity Kalman filter of one object's pose (Eq. 6-14)."""

    def __init__(
        self, dt: float, R_pose: Vec, config: EstimatorConfig, chart: OrientationChart | None = None
    ) -> None:
        """dt: sample interval [s]; R_pose: (6, 6) covariance of the measured chart coordinates."""
        self.dt = dt
        self.chart = chart or OrientationChart.identity()
        kf = KalmanFilter(dim_x=12, dim_z=6)
        kf.inv = inv  # filterpy's hook for the innovation covariance's inverse
        kf.F = _block_diag(*([np.array([[1.0, dt], [0.0, 1.0]])] * 6))
        H = np.zeros((6, 12))
        H[np.arange(6), _POS] = 1.0
        kf.H = H
        kf.R = np.asarray(R_pose, dtype=float).copy()
        q_lin = _white_noise_q(dt, config.accel_linear**2)
        q_ang = _white_noise_q(dt, config.accel_angular**2)
        kf.Q = _block_diag(q_lin, q_lin, q_lin, q_ang, q_ang, q_ang)
        self._kf = kf
        self._recursion = _Recursion(kf)
        self._v0 = config.initial_velocity_std
        self.initialized = False

    @property
    def R(self) -> Vec:
        """(6, 6) measurement covariance of the filter's coordinates."""
        return np.asarray(self._kf.R, dtype=float).copy()

    def step(self, T_meas: Vec | None) -> None:
        """One sample: predict, then update with the measured pose (4, 4), or predict only (None)."""
        kf = self._kf
        if not self.initialized:
            if T_meas is None:
                return
            x = np.zeros(12)
            x[_POS] = self.chart.to_chart(T_meas)
            kf.x = x
            P = np.zeros((12, 12))
            P[np.ix_(_POS, _POS)] = kf.R
            P[_POS + 1, _POS + 1] = self._v0**2
            kf.P = P
            self.initialized = True
            return
        if T_meas is None:
            self._recursion.predict_only()
            return
        self._recursion.predict()
        z = self.chart.to_chart(T_meas)
        pred = kf.x[_POS]  # H x
        # Wrapped angle innovation: hand filterpy a measurement that lies within pi of the
        # prediction, so its z - Hx is the wrapped innovation and the state stays continuous.
        z[3:] = pred[3:] + wrap_angle(z[3:] - pred[3:])
        self._recursion.update(z)

    @property
    def T(self) -> Vec:
        """Filtered pose as (4, 4)."""
        return self.chart.from_chart(self._kf.x[_POS])

    @property
    def chart_state(self) -> Vec:
        """Filtered chart coordinates (6,) [m, rad] (angles continuous, not wrapped)."""
        return self._kf.x[_POS].copy()

    @property
    def chart_rates(self) -> Vec:
        """Filtered chart rates (6,) [m/s, rad/s]."""
        return self._kf.x[_POS + 1].copy()

    @property
    def P_pose(self) -> Vec:
        """Covariance (6, 6) of the chart coordinates' estimate."""
        return self._kf.P[np.ix_(_POS, _POS)].copy()


class StageFilter:
    """2-state constant-velocity filter of the stage angle theta (theta_f of Eq. 17)."""

    def __init__(self, dt: float, var_meas: float, config: EstimatorConfig) -> None:
        """dt [s]; var_meas: encoder noise + quantisation variance [rad^2]."""
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.inv = inv
        kf.F = np.array([[1.0, dt], [0.0, 1.0]])
        kf.H = np.array([[1.0, 0.0]])
        kf.R = np.array([[max(var_meas, 1e-18)]])
        kf.Q = _white_noise_q(dt, config.accel_stage**2)
        self._kf = kf
        self._recursion = _Recursion(kf)
        self._v0 = config.initial_velocity_std
        self.initialized = False

    def step(self, theta_meas: float) -> None:
        """One sample with the encoder reading [rad] (unwrapped)."""
        kf = self._kf
        if not self.initialized:
            kf.x = np.array([theta_meas, 0.0])
            kf.P = np.diag([kf.R[0, 0], self._v0**2])
            self.initialized = True
            return
        self._recursion.predict()
        self._recursion.update(np.array([theta_meas]))

    @property
    def theta(self) -> float:
        """Filtered stage angle [rad] (unwrapped)."""
        return float(self._kf.x[0])

    @property
    def rate(self) -> float:
        """Filtered stage speed [rad/s]."""
        return float(self._kf.x[1])
