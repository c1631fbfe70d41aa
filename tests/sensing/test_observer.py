"""twin/sensing/observer.py: the observation the controllers get is right, and free of the calibration."""

from __future__ import annotations

import numpy as np

from planner.mandrels import builtin_mandrel
from twin.model.cell import Cell
from twin.model.frames import pose_from_T, se3_inv
from twin.model.injection import CalibrationError, true_cell
from twin.plant.plant import Plant
from twin.sensing.observer import EncoderConfig, Observation, Observer, SensingConfig
from twin.sensing.sensor import SensorConfig


def _run(plant: Plant, observer: Observer, n: int) -> np.ndarray:
    """Relative pose error (filtered minus true, in F_ref) [m, rad] over n samples, after 1 s."""
    errs = []
    plant.command(np.array([0.0, 0.01, -0.01, 0.0, 0.0, 0.0]), np.full(6, 0.01), 0.25)
    for k in range(n):
        obs = observer.sample(plant)
        tr = plant.truth()
        if k >= 33:
            assert obs.p_rs is not None
            e = obs.p_rs - pose_from_T(se3_inv(tr.T_pb_ref) @ tr.T_pb_se)
            e[3:] = (e[3:] + np.pi) % (2 * np.pi) - np.pi
            errs.append(e)
        plant.step()
    return np.array(errs)


def test_relative_pose_is_right_on_a_moving_cell_with_the_stage_turning(cell: Cell) -> None:
    """With the arm, the cranks and the stage moving, p_rs matches the true relative pose within noise."""
    mesh = builtin_mandrel("d_prism", cell).mesh
    with Plant(cell, mesh) as plant:
        errs = _run(plant, Observer(cell), 200)
        assert plant.stage_theta() > 1.0
    assert np.all(np.abs(errs.mean(axis=0))[:3] < 1e-4)  # < 0.1 mm mean
    assert np.all(errs.std(axis=0)[:3] < 3e-4)  # < 0.3 mm scatter
    assert np.all(np.abs(errs).max(axis=0)[3:] < np.radians(0.3))


def test_relative_pose_ignores_a_wrong_serial_base_calibration(cell: Cell) -> None:
    """With the true serial base 20 mm and 1 deg off its calibration, p_rs is still right."""
    true = true_cell(cell, CalibrationError.from_mm_deg(20, 20, 5, 0.5, 0.0, 1.0))
    mesh = builtin_mandrel("d_prism", cell).mesh
    with Plant(true, mesh) as plant:
        errs = _run(plant, Observer(cell), 150)
    assert np.all(np.abs(errs.mean(axis=0))[:3] < 1e-4)
    assert np.all(errs.std(axis=0)[:3] < 3e-4)


def test_leader_pose_is_eq_15(plant: Plant, cell: Cell) -> None:
    """p_p = pose of inv(T_ps_pb) T_ps_pe, and equals the true platform pose within noise."""
    observer = Observer(cell)
    for _ in range(40):
        obs = observer.sample(plant)
    assert obs.p_p is not None and obs.T_ps_pe is not None
    np.testing.assert_allclose(obs.p_p, pose_from_T(cell.sensor.T_pb_ps @ obs.T_ps_pe), atol=1e-12)
    err = obs.p_p - pose_from_T(plant.truth().T_pb_pe)
    assert np.all(np.abs(err[:3]) < 3e-4) and np.all(np.abs(err[3:]) < 3e-3)  # [m], [rad]


def test_observation_carries_no_truth() -> None:
    """The observation has exactly the documented fields: measurements, estimates and encoders."""
    assert Observation._fields == (
        "k",
        "T_ps_pe",
        "T_ps_se",
        "theta",
        "theta_rate",
        "p_p",
        "T_ref_se",
        "p_rs",
        "theta_measured",
        "measurement",
        "q_arm",
        "q_cranks",
        "stage_reading",
    )


def test_stage_encoder_quantises_and_adds_noise(cell: Cell) -> None:
    """Encoder readings sit within noise of the quantised angle."""
    s = Observer(cell)
    q = s.config.encoder.stage_resolution_rad
    r = np.array([s.read_stage_encoder(1.2345) for _ in range(500)])
    assert (
        abs(r.mean() - round(1.2345 / q) * q)
        < 3 * s.config.encoder.stage_noise_rad / np.sqrt(500) + 1e-12
    )
    assert 0.5e-6 < r.std() < 4e-6


def test_dropouts_leave_the_observation_finite(plant: Plant, cell: Cell) -> None:
    """A blocked sensor for 0.5 s gives dropout flags and finite, predicted estimates."""
    from twin.model.frames import se3

    observer = Observer(cell)
    for _ in range(30):
        observer.sample(plant)
    wall = plant.add_obstacle_box(
        [1.0, 1.0, 0.01], cell.sensor.T_pb_ps @ se3(np.eye(3), [0, 0, 0.5])
    )
    for _ in range(17):
        obs = observer.sample(plant)
        assert obs.dropout == {"platform": True, "head": True}
        assert obs.p_rs is not None and np.all(np.isfinite(obs.p_rs))
        assert obs.p_rs_measured is None
    plant.remove_body(wall)
    assert observer.sample(plant).dropout == {"platform": False, "head": False}


def _exact(cell: Cell, latency_ms: int) -> Observer:
    """An observer with a noise-free sensor and encoder, and the given latency."""
    return Observer(
        cell,
        SensingConfig(
            sensor=SensorConfig(pixel_noise_px=0.0),
            encoder=EncoderConfig(stage_resolution_rad=0.0, stage_noise_rad=0.0),
            latency_ms=latency_ms,
        ),
    )


def test_a_latency_of_whole_samples_delivers_the_exposure_that_many_samples_late(
    plant: Plant, cell: Cell
) -> None:
    """With 90 ms of latency the raw relative pose at sample k is the one exposed at k - 3."""
    fast, slow = _exact(cell, 0), _exact(cell, 90)
    assert slow.exposure_substep is None
    plant.command(np.full(6, 0.05), np.full(6, 0.01), 0.2)
    ref, late = [], []
    for _ in range(10):
        ref.append(fast.sample(plant).p_rs_measured)
        late.append(slow.sample(plant).p_rs_measured)
        plant.step()
    assert all(x is None for x in late[:3])
    for k in range(3, 10):
        np.testing.assert_allclose(late[k], ref[k - 3], atol=1e-12)


def test_a_latency_between_samples_exposes_between_them(plant: Plant, cell: Cell) -> None:
    """With 40 ms the pose delivered at sample k is the true one 40 ms before (exposed after the
    first of the interval's three physics steps), paired with the stage angle of that instant."""
    obs_40 = _exact(cell, 40)
    assert obs_40.exposure_substep == 1  # after physics step 1: 10 ms before the next sample
    plant.command(np.full(6, 0.05), np.full(6, 0.01), 0.2)
    true_rel: dict[int, np.ndarray] = {}  # [ms since start] -> true relative pose
    got: dict[int, np.ndarray | None] = {}

    def record(t_ms: int) -> None:
        tr = plant.truth()
        true_rel[t_ms] = pose_from_T(se3_inv(tr.T_pb_ref) @ tr.T_pb_se)

    for k in range(8):
        record(30 * k)
        got[30 * k] = obs_40.sample(plant).p_rs_measured

        def hook(j: int, k: int = k) -> None:
            if j == obs_40.exposure_substep:
                obs_40.expose(plant)
            record(30 * k + 10 * (j + 1))

        plant.step(hook)
    for t_ms, p in got.items():
        if t_ms >= 60:
            assert p is not None
            np.testing.assert_allclose(p, true_rel[t_ms - 40], atol=1e-9)
