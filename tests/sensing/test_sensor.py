"""twin/sensor.py: stereo measurement, visibility, occlusion, latency, dropouts, model error."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from twin.model.cell import Cell, Reflector, SensorBar
from twin.model.errors import CellConfigError, TwinError
from twin.model.frames import se3, se3_inv, transform_points
from twin.native import kernel
from twin.plant.plant import Plant
from twin.sensing.sensor import (
    Measurement,
    PhotogrammetrySensor,
    SensorConfig,
    kabsch,
)


def _pose_error(T_true: np.ndarray, T_meas: np.ndarray) -> np.ndarray:
    """[position error (3) in F_ps, rotation vector of R_true^T R_meas (3)]."""
    rv = Rotation.from_matrix(T_true[:3, :3].T @ T_meas[:3, :3]).as_rotvec()
    return np.concatenate([T_meas[:3, 3] - T_true[:3, 3], rv])


def _reference_scatter(
    cell: Cell, T_ps_obj: np.ndarray, model: np.ndarray, sigma: float, n: int
) -> np.ndarray:
    """Independent Monte Carlo: project, add pixel noise, DLT-triangulate, fit with scipy."""
    rng = np.random.default_rng(99)
    X = transform_points(T_ps_obj, model)
    Ps = []
    for cam in cell.sensor.cameras:
        T_cam_ps = np.linalg.inv(cam.T_ps_cam)
        Ps.append(cam.K @ T_cam_ps[:3, :])
    errs = []
    for _ in range(n):
        tri = []
        uv = []
        for P in Ps:
            h = (P @ np.hstack([X, np.ones((len(X), 1))]).T).T
            uv.append(h[:, :2] / h[:, 2:3] + rng.normal(0, sigma, (len(X), 2)))
        for i in range(len(X)):
            A = []
            for P, u in zip(Ps, uv, strict=True):
                A.append(u[i, 0] * P[2] - P[0])
                A.append(u[i, 1] * P[2] - P[1])
            _, _, Vt = np.linalg.svd(np.array(A))
            tri.append(Vt[-1, :3] / Vt[-1, 3])
        tri = np.array(tri)
        rot, _ = Rotation.align_vectors(tri - tri.mean(0), model - model.mean(0))
        t = tri.mean(0) - rot.apply(model.mean(0))
        errs.append(_pose_error(T_ps_obj, se3(rot.as_matrix(), t)))
    return np.array(errs)


@pytest.mark.parametrize("obj", ["platform", "head"])
def test_static_scatter_matches_an_independent_monte_carlo(
    plant: Plant, cell: Cell, obj: str
) -> None:
    """The measured pose's std per axis is within 20 % of a DLT + scipy Monte Carlo of the same noise."""
    sigma = 0.05
    sensor = PhotogrammetrySensor(cell, SensorConfig(pixel_noise_px=sigma, seed=3))
    tr = plant.truth()
    T_true = cell.sensor.T_ps_pb @ (tr.T_pb_pe if obj == "platform" else tr.T_pb_se)
    errs = []
    vis = None
    for _ in range(400):
        m = getattr(sensor.measure(plant), obj)
        assert m.T_ps_obj is not None
        vis = m.visible
        errs.append(_pose_error(T_true, m.T_ps_obj))
    ours = np.std(errs, axis=0)
    assert vis is not None and vis.sum() >= 4
    ref = np.std(
        _reference_scatter(cell, T_true, sensor.model_points(obj)[vis], sigma, 400), axis=0
    )
    np.testing.assert_allclose(ours, ref, rtol=0.2)
    assert np.all(np.abs(np.mean(errs, axis=0)) < 4 * ours / np.sqrt(400) + 1e-9)


def test_noise_free_measurement_is_exact(plant: Plant, cell: Cell) -> None:
    """With zero pixel noise both poses are measured to 1e-9 m / rad."""
    m = PhotogrammetrySensor(cell, SensorConfig(pixel_noise_px=0.0)).measure(plant)
    tr = plant.truth()
    assert m.platform.T_ps_obj is not None and m.head.T_ps_obj is not None
    np.testing.assert_allclose(m.platform.T_ps_obj, cell.sensor.T_ps_pb @ tr.T_pb_pe, atol=1e-9)
    np.testing.assert_allclose(m.head.T_ps_obj, cell.sensor.T_ps_pb @ tr.T_pb_se, atol=1e-9)


def _segment_hits_box(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Slab test: does the segment a-b cross the axis-aligned box [lo, hi]?"""
    d = b - a
    t0, t1 = 0.0, 1.0
    for k in range(3):
        if abs(d[k]) < 1e-15:
            if not lo[k] <= a[k] <= hi[k]:
                return False
            continue
        ta, tb = sorted(((lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]))
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return False
    return True


def test_an_obstacle_hides_exactly_the_reflectors_behind_it(plant: Plant, cell: Cell) -> None:
    """A plate between the cameras and the head hides exactly the reflectors whose sight lines cross it."""
    sensor = PhotogrammetrySensor(cell, SensorConfig(pixel_noise_px=0.0))
    before = sensor.measure(plant).head.visible
    tr = plant.truth()
    refl = transform_points(tr.T_pb_se, sensor.model_points("head"))
    mid = refl[before].mean(axis=0)
    to_eye = np.asarray(cell.sensor.eye_pb) - mid
    # A narrow plate 0.3 m along the sight line, shifted in x so it covers only part of the head.
    centre = mid + 0.3 * to_eye / np.linalg.norm(to_eye) + np.array([-0.05, 0.0, 0.0])
    half = np.array([0.05, 0.005, 0.15])
    plant.add_obstacle_box(half, se3(np.eye(3), centre))
    after = sensor.measure(plant).head.visible
    # Expected: visible before, and some camera's line of sight to it crosses the plate.
    cams = [(cell.sensor.T_pb_ps @ c.T_ps_cam)[:3, 3] for c in cell.sensor.cameras]
    crossing = np.array(
        [any(_segment_hits_box(c, r, centre - half, centre + half) for c in cams) for r in refl]
    )
    assert (before & crossing).any() and (before & ~crossing).any()
    np.testing.assert_array_equal(after, before & ~crossing)


def test_a_full_block_gives_a_reported_dropout(plant: Plant, cell: Cell) -> None:
    """A wall in front of the sensor bar hides everything: both objects drop out, with the reason."""
    sensor = PhotogrammetrySensor(cell)
    T = cell.sensor.T_pb_ps @ se3(np.eye(3), [0.0, 0.0, 0.5])
    plant.add_obstacle_box([1.0, 1.0, 0.01], T)
    m = sensor.measure(plant)
    for om in (m.platform, m.head):
        assert om.T_ps_obj is None
        assert not om.visible.any()
        assert om.reason == "0 reflectors visible (< 4)"


def test_random_dropouts_are_reported(plant: Plant, cell: Cell) -> None:
    """With dropout probability 0.5 about half the samples drop out, each marked 'random dropout'."""
    sensor = PhotogrammetrySensor(cell, SensorConfig(dropout_prob=0.5, seed=4))
    ms = [sensor.measure(plant).head for _ in range(200)]
    dropped = [m for m in ms if m.T_ps_obj is None]
    assert 70 < len(dropped) < 130
    assert {m.reason for m in dropped} == {"random dropout"}


def test_tool_offset_error_biases_the_measured_tip(plant: Plant, cell: Cell) -> None:
    """True reflectors displaced by d in F_se make the measured tip sit at +d in the true F_se."""
    d = (0.0004, -0.0002, 0.0003)
    sensor = PhotogrammetrySensor(cell, SensorConfig(pixel_noise_px=0.0, tool_offset_error_m=d))
    T_meas = sensor.measure(plant).head.T_ps_obj
    assert T_meas is not None
    T_true = cell.sensor.T_ps_pb @ plant.truth().T_pb_se
    np.testing.assert_allclose((se3_inv(T_true) @ T_meas)[:3, 3], np.array(d), atol=1e-9)


def test_too_few_reflectors_is_a_config_error(cell: Cell) -> None:
    """A head with 3 reflectors is refused at construction, with the count and the fix."""
    head = dataclasses.replace(cell.head, reflectors=cell.head.reflectors[:3])
    with pytest.raises(CellConfigError, match="head carries 3 reflectors; at least 4"):
        PhotogrammetrySensor(dataclasses.replace(cell, head=head))


def test_coplanar_reflectors_are_a_config_error(cell: Cell) -> None:
    """Reflectors all in one line cannot fix a pose: refused at construction."""
    line = tuple(Reflector((0.01 * i, 0.0, 0.0), (0.0, 0.0, 1.0)) for i in range(6))
    head = dataclasses.replace(cell.head, reflectors=line)
    with pytest.raises(CellConfigError, match="coplanar or collinear"):
        PhotogrammetrySensor(dataclasses.replace(cell, head=head))


def test_cameras_that_cannot_see_the_cell_are_a_config_error(cell: Cell) -> None:
    """A bar looking away from the cell is refused, naming the camera and what it misses."""
    bar = SensorBar(eye_pb=(0.625, -2.6, 1.5), target_pb=(0.625, -5.0, 1.5))
    with pytest.raises(CellConfigError, match="camera cannot see the platform centre"):
        PhotogrammetrySensor(dataclasses.replace(cell, sensor=bar))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pixel_noise_px": -0.1}, "pixel_noise_px must be finite and >= 0"),
        ({"noise_scale": float("nan")}, r"noise_scale must be in \[0, 100\], got nan"),
        ({"min_reflectors": 3}, "min_reflectors must be >= 4"),
        ({"dropout_prob": 1.5}, r"dropout_prob must be in \[0, 0.95\], got 1.5"),
    ],
)
def test_bad_sensor_config_is_refused(kwargs: dict[str, float], match: str) -> None:
    """Negative noise and other impossible settings raise a TwinError naming the field."""
    with pytest.raises(TwinError, match=match):
        SensorConfig(**kwargs)  # type: ignore[arg-type]


def _same_measurement(a: Measurement, b: Measurement) -> None:
    for oa, ob in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa.visible, ob.visible)
        assert oa.reason == ob.reason
        if oa.T_ps_obj is None:
            assert ob.T_ps_obj is None
            continue
        assert ob.T_ps_obj is not None
        np.testing.assert_allclose(oa.T_ps_obj, ob.T_ps_obj, rtol=0, atol=1e-12)
        assert oa.rms_residual_m == pytest.approx(ob.rms_residual_m, rel=1e-9, abs=1e-16)


@pytest.mark.skipif(kernel("sensor").compiled is None, reason="the compiled module was not built")
@pytest.mark.parametrize("noise_scale", [3.0, 0.0])
def test_the_compiled_measurement_is_the_numpy_reference(
    plant: Plant, cell: Cell, noise_scale: float
) -> None:
    """With noise (or none), dropouts and model error, over 40 poses of both robots (with
    reflectors hidden by the head and the mandrel) and behind a wall that hides both objects, the
    compiled arithmetic gives the numpy reference's poses to 1e-12 (m and rotation entries) and
    the same visibility and reasons."""
    cfg = SensorConfig(noise_scale=noise_scale, dropout_prob=0.2, reflector_error_m=2e-5, seed=4)
    fast, ref = PhotogrammetrySensor(cell, cfg), PhotogrammetrySensor(cell, cfg)

    def both() -> tuple[Measurement, Measurement]:
        """The compiled measurement, then the reference's (each sensor draws its own noise)."""
        a = fast.measure(plant)
        with kernel("sensor").reference():
            return a, ref.measure(plant)

    rng = np.random.default_rng(0)
    q0 = plant.arm_q()
    hidden = 0
    for _ in range(40):
        plant.reset(q0 + rng.normal(0.0, 0.08, 6), cell.leader.home_pose, rng.uniform(-3, 3))
        a, b = both()
        _same_measurement(a, b)
        hidden += int((~a.head.visible).sum())
    assert hidden > 0
    # A wall before the bar: both objects drop out, with the same reasons.
    plant.add_obstacle_box([1.0, 1.0, 0.01], cell.sensor.T_pb_ps @ se3(np.eye(3), [0.0, 0.0, 0.5]))
    a, b = both()
    _same_measurement(a, b)
    assert a.head.reason == "0 reflectors visible (< 4)"


@pytest.mark.skipif(kernel("sensor").compiled is None, reason="the compiled module was not built")
def test_the_compiled_rigid_fit_is_kabsch() -> None:
    """On 500 random point sets (4 to 30 points, some nearly planar, some so noisy that the SVD
    needs its reflection fix) the compiled fit (Horn's quaternion method) gives kabsch's pose to
    1e-12 and the RMS residual of that pose."""
    from twin.sensing import _measure

    rng = np.random.default_rng(9)
    reflected = 0
    for k in range(500):
        n = int(rng.integers(4, 31))
        model = rng.normal(0.0, 0.1, (n, 3))
        if k % 3 == 0:
            model[:, 2] *= 1e-3  # nearly planar
        R = Rotation.random(random_state=k).as_matrix()
        noise = 0.2 if k % 5 == 0 else 1e-5
        pts = model @ R.T + rng.normal(0.0, 1.0, 3) + rng.normal(0.0, noise * 0.1, (n, 3))
        ca, cb = model.mean(axis=0), pts.mean(axis=0)
        H = (model - ca).T @ (pts - cb)
        reflected += int(np.linalg.det(H) < 0)
        moments = np.zeros((2, 15))
        moments[1] = np.concatenate([ca, cb, H.ravel()])
        T = np.empty((4, 4))
        rms = _measure.fit(moments, 1, model, pts, 0, n, T)
        ref = kabsch(model, pts)
        np.testing.assert_allclose(T, ref, rtol=0.0, atol=1e-12)
        res = model @ ref[:3, :3].T + ref[:3, 3] - pts
        assert rms == pytest.approx(math.sqrt(np.mean(np.sum(res**2, axis=1))), rel=1e-9)
    assert reflected > 10
