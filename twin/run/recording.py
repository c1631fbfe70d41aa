"""Recording a run as a cell log (``run --record FILE.mcap``): what the cell's sensor and drives
saw and were told, sample by sample, and the frames only the simulation knows (design.md §17).

``Recorder`` is handed to ``ClosedLoop.on_sample``: at each control sample it writes the
measurement that reached the controller (with its exposure time, the latency before it), the
encoders read and the velocity commands sent, and the frames of the cell (true, measured, desired
and commanded) for Foxglove's 3D panel. When the run ends it writes each sample's true relative
error and, on a mandrel, the tow's placement deviations, and closes the file.

A run of several methods records each method's cell in a log of its own: ``FILE.mcap`` names the
log of a run of one method, ``FILE_<method>.mcap`` each method's otherwise (and a ply's later
courses add ``_course<N>``, as their CSVs do).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from twin.logs import CellHeader, CellLogWriter
from twin.logs.schema import OBJECTS
from twin.logs.writer import SampleBlock, poses_xyzw
from twin.model.control_interval import CONTROL_DT
from twin.model.pose_error import pose_error_mm_deg
from twin.model.rotation_arrays import matrices_from_zyx, quats_from_matrices
from twin.run.build import Prepared
from twin.run.loop import ClosedLoop, Record, Sample
from twin.run.phases import PHASES
from twin.run.placement import Placement
from twin.sensing.observer import Observation

__all__ = ["Recorder", "record_paths", "log_header", "SOURCE"]

SOURCE = "afp-twin"
"""The header's source of a log the twin recorded (with its version)."""


def record_paths(path: Path, methods: tuple[str, ...], course: int = 1) -> dict[str, Path]:
    """Each method's log of a run: ``path`` itself for one method, ``<stem>_<method>`` beside it
    for several; a ply's course N > 1 adds ``_course<N>``."""
    stem, suffix = path.stem, path.suffix or ".mcap"
    tail = f"_course{course}" if course > 1 else ""
    if len(methods) == 1:
        return {methods[0]: path.with_name(f"{stem}{tail}{suffix}")}
    return {m: path.with_name(f"{stem}_{m}{tail}{suffix}") for m in methods}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("afp-twin")
    except PackageNotFoundError:
        return "source"


def log_header(prep: Prepared, method: str, reflectors: dict[str, int]) -> CellHeader:
    """The header of a run's log: the course and mandrel as the scenario names them."""
    sc = prep.scenario
    return CellHeader(
        course=sc.trajectory,
        mandrel=sc.mandrel,
        cell="afp-twin nominal",
        control_period_s=CONTROL_DT,
        sensor_period_s=CONTROL_DT,
        course_start_s=float(round(sc.settle_s / CONTROL_DT) * CONTROL_DT),
        reflectors=reflectors,
        source=f"{SOURCE} {_version()}",
        method=method,
        course_speed_mm_s=sc.speed_mm_s,
        course_length_s=sc.duration_s,
    )


BLOCK = 10
"""Samples per block (one MCAP chunk each): a run killed mid-way loses at most these."""
_FRAMES = (
    ("cell", "platform"),
    ("platform", "stage"),
    ("stage", "head"),
    ("stage", "head_desired"),
    ("cell", "platform_commanded"),
    ("sensor", "platform_measured"),
    ("sensor", "head_measured"),
)
"""The frames that move, each (parent, child): true platform, stage and head, the desired head,
the leader's set-point, and the measured platform and head."""


class Recorder:
    """One method's run written as its cell log (``ClosedLoop.on_sample``)."""

    def __init__(self, path: Path, prep: Prepared, method: str, loop: ClosedLoop) -> None:
        from twin.run.scenario_file import scenario_toml

        self.prep, self.loop = prep, loop
        sensor = loop.observer.sensor
        reflectors = {o: len(sensor.model_points(o)) for o in OBJECTS}
        self._latency_s = loop.observer.config.latency_ms * 1e-3
        path.parent.mkdir(parents=True, exist_ok=True)
        self.writer_path = path
        """Where the log is written."""
        self.writer = CellLogWriter(
            path,
            log_header(prep, method, reflectors),
            scenario_text=scenario_toml(prep.scenario, note=f"the run of {method} in this log"),
            attachments=_attachments(prep),
        )
        self.writer.static_frames(
            0.0,
            (("cell", "sensor"), ("cell", "arm_base"), ("cell", "arm_base_nominal")),
            poses_xyzw(
                np.stack([prep.nominal.sensor.T_pb_ps, prep.true.T_pb_sb, prep.nominal.T_pb_sb])
            ),
        )
        self._rows: list[tuple[Any, ...]] = []
        self._seq = 0
        loop.on_sample = self.sample

    def sample(self, obs: Observation, u_arm: np.ndarray, u_cranks: np.ndarray, u_stage: float,
               s: Sample) -> None:  # fmt: skip
        """One control sample, kept for its block."""
        meas = obs.measurement
        exposure = s.t - self._latency_s
        arrived = exposure >= -1e-12
        self._rows.append(
            (s, obs.q_cranks, u_cranks, obs.stage_reading, u_stage, obs.q_arm, u_arm, arrived,
             self._seq, max(exposure, 0.0), meas.platform.T_ps_obj, meas.head.T_ps_obj,
             meas.platform.visible, meas.head.visible)
        )  # fmt: skip
        if arrived:
            self._seq += 1
        if len(self._rows) >= BLOCK:
            self._flush()

    def _flush(self) -> None:
        rows, self._rows = self._rows, []
        if not rows:
            return
        n = len(rows)
        cols = list(zip(*rows, strict=True))
        samples: list[Sample] = list(cols[0])
        nan44 = np.full((4, 4), np.nan)
        T_meas = [np.stack([T if T is not None else nan44 for T in cols[c]]) for c in (10, 11)]
        stage = np.zeros((n, 6))
        stage[:, 3] = -np.array([x.theta_true for x in samples])
        # Every rotation of the block in one call each: the poses' five frames, then the two
        # measured objects (NaN rotations where not measured, turned to identity and back).
        vectors = np.concatenate(
            [
                np.array([x.p_p_true for x in samples]),
                stage,
                np.array([x.p_rs_true for x in samples]),
                np.array([x.p_rs_d for x in samples]),
                np.array([x.p_dp for x in samples]),
            ]
        )
        R = np.concatenate(
            [
                matrices_from_zyx(vectors[:, 3:]),
                *(np.where(np.isnan(T[:, :3, :3]), np.eye(3), T[:, :3, :3]) for T in T_meas),
            ]
        )
        q = quats_from_matrices(R)  # w, x, y, z
        xyzw = np.concatenate([q[:, 1:], q[:, :1]], axis=1)
        positions = np.concatenate([vectors[:, :3], *(T[:, :3, 3] for T in T_meas)])
        poses7 = np.concatenate([positions, xyzw], axis=1).reshape(7, n, 7)
        measured = {"platform": poses7[5].copy(), "head": poses7[6].copy()}
        for o, T in zip(OBJECTS, T_meas, strict=True):
            measured[o][np.isnan(T[:, 0, 0])] = np.nan
        moving = np.concatenate([poses7[:5], measured["platform"][None], measured["head"][None]])
        moving = np.swapaxes(moving, 0, 1)  # (n, 7 frames, 7)
        self.writer.block(
            SampleBlock(
                np.array([x.t for x in samples]),
                np.array(cols[1], float),
                np.array(cols[2], float),
                np.array(cols[3], float),
                np.array(cols[4], float),
                np.array(cols[5], float),
                np.array(cols[6], float),
                np.array(cols[7], bool),
                np.array(cols[8], np.int64),
                np.array(cols[9], float),
                measured,
                {"platform": np.array(cols[12], bool), "head": np.array(cols[13], bool)},
                _FRAMES,
                moving,
            )
        )

    def finish(self, record: Record) -> Placement | None:
        """The last block, the run's true relative errors and the tow's deviations, then close
        the file; the tow as laid (None without a mandrel), for the report to take."""
        from planner.surface import surface_of
        from twin.run.placement import placement

        self._flush()
        e = pose_error_mm_deg(record.p_rs_d, record.p_rs_true)
        devs: dict[int, dict[str, float]] = {}
        laid = None
        mandrel = self.prep.planned.mandrel
        if mandrel is not None:
            laid = placement(
                record.p_rs_d,
                record.p_rs_true,
                record.phase,
                surface_of(mandrel.mesh),
                self.prep.scenario.tow,
                CONTROL_DT,
            )
            for j, k in enumerate(laid.k):
                devs[int(k)] = {q: float(v[j]) for q, v in laid.values.items()}
        self.writer.errors(record.t, [PHASES[int(p)] for p in record.phase], e, devs)
        self.writer.close()
        return laid

    def abort(self) -> None:
        """The run failed or was stopped: what was recorded stays readable."""
        self._flush()
        self.writer.close()


def _attachments(prep: Prepared) -> list[tuple[str, str, bytes]]:
    """The course (as the twin's CSV of it) and the mandrel's mesh (STL) of a run."""
    import tempfile

    from planner.trajectory_io import save_csv

    out = []
    traj = prep.planned.trajectory
    with tempfile.TemporaryDirectory(prefix="afp_record_") as tmp:
        course = Path(tmp) / "course.csv"
        save_csv(traj, course)
        out.append((f"{traj.name}.csv", "text/csv", course.read_bytes()))
    mandrel = prep.planned.mandrel
    if mandrel is not None:
        out.append((f"{mandrel.name}.stl", "model/stl", _stl(mandrel.mesh)))
    return out


def _stl(mesh: object) -> bytes:
    """A mesh's triangles as binary STL (80-byte header, count, then per triangle its normal,
    three vertices and a zero attribute) [m]."""
    v: np.ndarray = np.asarray(mesh.vertices, dtype=np.float64)  # type: ignore[attr-defined]
    f: np.ndarray = np.asarray(mesh.faces, dtype=np.int64)  # type: ignore[attr-defined]
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    rec = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"], rec["v"] = n, tri
    head = b"afp-twin mandrel, metres".ljust(80, b" ")
    return head + np.uint32(len(f)).tobytes() + rec.tobytes()
