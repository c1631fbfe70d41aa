"""Everything the controllers may know at sample k, in one call: ``Observer.sample(plant)``.

Sense (photogrammetry + stage encoder + joint encoders) -> estimate (Kalman filters) -> derive:

* Eq. 15:     T_pb_pe = inv(T_ps_pb) T_ps_pe             (leader pose p_p, filtered)
* Eq. 16-18:  T_ref_se = inv(T_pe_ref(theta_f)) inv(T_ps_pe) T_ps_se,  T_pe_ref = [Rz(theta)^T]
              (relative pose p_r,s and R_ref_se, filtered; and the same from the raw measurement)

Nothing of the true cell leaks through ``Observation``: it carries measurements, estimates and
encoder readings only. The serial base calibration T_pb_sb is never used here, which is why the
relative pose stays right when that calibration is wrong.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.kinematics.serial import arm_fk
from twin.model.cell import Cell
from twin.model.cell_frames import relative_pose
from twin.model.control_interval import CONTROL_DT, PHYSICS_SUBSTEPS
from twin.model.errors import CellConfigError
from twin.model.frames import T_from_pose, pose_from_T, rot_x
from twin.model.timing import LATENCY_MS_RANGE, PHYSICS_STEP_MS
from twin.sensing.estimation import EstimatorConfig, OrientationChart, PoseFilter, StageFilter
from twin.sensing.plant_view import PlantView
from twin.sensing.sensor import Measurement, PhotogrammetrySensor, SensorConfig

__all__ = ["EncoderConfig", "SensingConfig", "Observation", "Observer"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class EncoderConfig:
    """The rotary stage's encoder."""

    stage_resolution_rad: float = 2.0 * math.pi / 2**20
    """Quantisation step [rad] (20 bits per turn: 6 urad)."""
    stage_noise_rad: float = 2e-6
    """Std of the reading noise [rad]."""
    seed: int = 0
    """Seed of the reading noise."""

    def __post_init__(self) -> None:
        for name in ("stage_resolution_rad", "stage_noise_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise CellConfigError(f"encoder: {name} must be finite and >= 0, got {v}")

    @property
    def variance(self) -> float:
        """Reading variance [rad^2]: noise plus uniform quantisation (step^2 / 12)."""
        return self.stage_noise_rad**2 + self.stage_resolution_rad**2 / 12.0


@dataclass(frozen=True)
class SensingConfig:
    """Sensor, estimator and encoder settings, and the sample interval."""

    sensor: SensorConfig = field(default_factory=SensorConfig)
    """Photogrammetry noise, visibility and injections."""
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    """Kalman process-noise model."""
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    """Stage encoder."""
    dt: float = CONTROL_DT
    """Sample interval [s]."""
    latency_ms: int = 0
    """Photogrammetry latency, exposure to controller [ms]: a multiple of the physics step,
    ``twin.model.timing.LATENCY_MS_RANGE`` (the encoders have none)."""

    def __post_init__(self) -> None:
        LATENCY_MS_RANGE.check("latency_ms", self.latency_ms)
        if self.latency_ms % PHYSICS_STEP_MS:
            raise CellConfigError(
                f"sensing: latency_ms must be a multiple of {PHYSICS_STEP_MS} ms, got {self.latency_ms}"
            )


class _Exposure(NamedTuple):
    """One photogrammetry exposure on its way to the controller."""

    measurement: Measurement
    """What the sensor will report."""
    theta_reading: float
    """The stage encoder's reading at the exposure [rad]."""
    theta_filtered: float
    """The stage filter's estimate at the exposure [rad]."""


class Observation(NamedTuple):
    """What the controllers may know at one sample. Filtered values are None until first measured."""

    k: int
    """Sample index."""
    T_ps_pe: Vec | None
    """(4, 4) filtered platform pose in F_ps."""
    T_ps_se: Vec | None
    """(4, 4) filtered head tip pose in F_ps."""
    theta: float
    """Filtered stage angle theta_f [rad] (unwrapped)."""
    theta_rate: float
    """Filtered stage speed [rad/s]."""
    p_p: Vec | None
    """(6,) filtered leader pose, F_pe in F_pb (Eq. 15) [m, rad]."""
    T_ref_se: Vec | None
    """(4, 4) filtered relative pose, F_se in F_ref (Eq. 16-18)."""
    p_rs: Vec | None
    """(6,) filtered relative pose vector [m, rad]."""
    theta_measured: float
    """Raw stage encoder reading [rad]."""
    measurement: Measurement
    """Raw photogrammetry result (poses, visible reflector sets, dropout reasons)."""
    q_arm: Vec
    """(6,) arm joint encoders [rad]."""
    q_cranks: Vec
    """(6,) crank encoders [rad]."""
    stage_reading: float = math.nan
    """The stage encoder's reading at this sample [rad] (``theta_measured`` is the one taken at
    the delivered measurement's exposure)."""

    @property
    def p_rs_measured(self) -> Vec | None:
        """(6,) relative pose from this sample's raw measurement and encoder (None on a dropout);
        made when asked (no controller uses it)."""
        T_pe, T_se = self.measurement.platform.T_ps_obj, self.measurement.head.T_ps_obj
        if T_pe is None or T_se is None:
            return None
        return pose_from_T(relative_pose(T_pe, T_se, self.theta_measured))

    @property
    def dropout(self) -> dict[str, bool]:
        """Per object: no pose measured this sample."""
        return {
            "platform": self.measurement.platform.T_ps_obj is None,
            "head": self.measurement.head.T_ps_obj is None,
        }

    @property
    def visible(self) -> dict[str, NDArray[np.bool_]]:
        """Per object: the reflectors seen by both cameras."""
        return {
            "platform": self.measurement.platform.visible,
            "head": self.measurement.head.visible,
        }


@functools.lru_cache(maxsize=8)
def _filter_noise(cell: Cell, sensor: SensorConfig) -> dict[str, tuple[OrientationChart, Vec]]:
    """Per object: its filter's chart and measurement covariance R (6, 6), the configured pixel
    noise propagated to the chart at the object's home pose (``pose_covariance``).

    Made once per (hashable, frozen) cell and sensor configuration: some hundred rigid fits, which
    every run of a study on the same nominal cell would otherwise redo. Read-only arrays.
    """
    measuring = PhotogrammetrySensor(cell, sensor)
    T_ps_pb = cell.sensor.T_ps_pb
    T_home = {
        "platform": T_ps_pb @ T_from_pose(cell.leader.home_pose),
        "head": T_ps_pb @ cell.T_pb_sb @ arm_fk(cell.arm, cell.head, cell.arm.home_q),
    }
    # Charts anchored at home; the head's is turned so its roll about y_se is the chart's gamma.
    P = {"platform": np.eye(3), "head": rot_x(-math.pi / 2)}
    out = {}
    for obj in ("platform", "head"):
        chart = OrientationChart(P[obj].T @ T_home[obj][:3, :3].T, P[obj])
        sigma_floor = 1e-12 * np.eye(6)  # keeps R positive definite when the noise is zero
        R = measuring.pose_covariance(obj, T_home[obj], chart.to_chart) + sigma_floor
        for a in (chart.R_pre, chart.R_post, R):
            a.flags.writeable = False
        out[obj] = (chart, R)
    return out


class Observer:
    """Sensor, encoders and filters of one cell; ``sample(plant)`` once per control interval.

    Built from the *nominal* cell (camera calibration, T_ps_pb, reflector model, nominal home
    poses for the noise propagation); the true cell is only reached through the plant's physics.

    **Latency** (``SensingConfig.latency_ms`` = m control intervals + r physics steps): each pose
    reaches the controller latency_ms after its exposure. With r = 0 the exposure is taken at a
    control sample and delivered m samples later; otherwise the loop calls ``expose(plant)`` after
    physics step ``exposure_substep`` of the interval, r steps before the next sample, and that
    exposure is delivered m samples after it. Each exposure carries the stage encoder's reading at
    its own instant, so the relative pose (Eq. 16-18) pairs the platform and head with the stage
    angle they were seen at. The filters therefore run latency_ms behind the cell, as a real
    controller's would; predicting over the latency is a method's business (PBLF-FF does).
    """

    def __init__(self, cell: Cell, config: SensingConfig | None = None) -> None:
        self.cell = cell
        self.config = cfg = config or SensingConfig()
        if not cfg.dt > 0:
            raise CellConfigError(f"sensing: dt must be > 0 s, got {cfg.dt}")
        self.sensor = PhotogrammetrySensor(cell, cfg.sensor)
        T_ps_pb = cell.sensor.T_ps_pb
        self.filters = {
            obj: PoseFilter(cfg.dt, R, cfg.estimator, chart)
            for obj, (chart, R) in _filter_noise(cell, cfg.sensor).items()
        }
        self.stage_filter = StageFilter(cfg.dt, cfg.encoder.variance, cfg.estimator)
        self._rng = np.random.default_rng([cfg.encoder.seed, 31])
        self._T_ps_pb = T_ps_pb
        self._T_pb_ps = cell.sensor.T_pb_ps
        self.k = 0
        self.last_measurement: Measurement | None = None
        step = round(cfg.dt * 1e3 / PHYSICS_SUBSTEPS)
        self._whole = cfg.latency_ms // round(cfg.dt * 1e3)
        r = (cfg.latency_ms % round(cfg.dt * 1e3)) // step
        self.exposure_substep: int | None = None if r == 0 else PHYSICS_SUBSTEPS - 1 - r
        """Physics step of each interval after which to call ``expose`` (None: at the samples)."""
        self._r_s = r * step * 1e-3
        self._pending: _Exposure | None = None
        self._pipe: deque[_Exposure] = deque()

    def filter_noise(self) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """Per object: (measurement noise std (6,), process acceleration std (6,)) of its
        filter's axes, in the filter's coordinates [m, rad; m/s^2, rad/s^2] (for the linear
        stability check of design.md §9)."""
        est = self.config.estimator
        acc = np.array([est.accel_linear] * 3 + [est.accel_angular] * 3)
        return {o: (np.sqrt(np.diag(f.R)), acc) for o, f in self.filters.items()}

    def read_stage_encoder(self, theta_true: float) -> float:
        """Encoder reading [rad]: quantised to the resolution, plus noise."""
        enc = self.config.encoder
        q = enc.stage_resolution_rad
        reading = round(theta_true / q) * q if q > 0 else theta_true
        if enc.stage_noise_rad > 0:
            reading += float(self._rng.normal(0.0, enc.stage_noise_rad))
        return reading

    def expose(self, plant: PlantView) -> None:
        """Take this interval's exposure now (between samples; see the class docstring)."""
        dt_ahead = self.config.dt - self._r_s  # time since the last sample [s]
        sf = self.stage_filter
        self._pending = _Exposure(
            self.sensor.measure(plant),
            self.read_stage_encoder(plant.stage_theta()),
            sf.theta + sf.rate * dt_ahead,
        )

    def _deliver(self, plant: PlantView, theta_meas: float) -> _Exposure:
        """The exposure that reaches the controller at this sample."""
        if self.exposure_substep is None:
            now = _Exposure(self.sensor.measure(plant), theta_meas, self.stage_filter.theta)
        else:
            now = self._pending or _Exposure(
                self.sensor.no_measurement("latency: no sample yet"),
                theta_meas,
                self.stage_filter.theta,
            )
            self._pending = None
        self._pipe.append(now)
        if len(self._pipe) > self._whole:
            return self._pipe.popleft()
        return _Exposure(
            self.sensor.no_measurement("latency: no sample yet"),
            theta_meas,
            self.stage_filter.theta,
        )

    def sample(self, plant: PlantView) -> Observation:
        """Sense, estimate and derive at the plant's current state (one control sample)."""
        theta_now = self.read_stage_encoder(plant.stage_theta())
        q_arm = plant.arm_q()
        q_cranks = plant.crank_q()
        self.stage_filter.step(theta_now)
        exposure = self._deliver(plant, theta_now)
        meas = exposure.measurement
        self.last_measurement = meas
        theta_meas = exposure.theta_reading
        fp, fh = self.filters["platform"], self.filters["head"]
        fp.step(meas.platform.T_ps_obj)
        fh.step(meas.head.T_ps_obj)
        theta = exposure.theta_filtered
        T_pe = fp.T if fp.initialized else None
        T_se = fh.T if fh.initialized else None
        # Eq. 15: T_pb_pe = inv(T_ps_pb) T_ps_pe.
        p_p = pose_from_T(self._T_pb_ps @ T_pe) if T_pe is not None else None
        T_rel = (
            relative_pose(T_pe, T_se, theta) if (T_pe is not None and T_se is not None) else None
        )
        obs = Observation(
            k=self.k,
            T_ps_pe=T_pe,
            T_ps_se=T_se,
            theta=self.stage_filter.theta,
            theta_rate=self.stage_filter.rate,
            p_p=p_p,
            T_ref_se=T_rel,
            p_rs=pose_from_T(T_rel) if T_rel is not None else None,
            theta_measured=theta_meas,
            measurement=meas,
            q_arm=q_arm,
            q_cranks=q_cranks,
            stage_reading=theta_now,
        )
        self.k += 1
        return obs
