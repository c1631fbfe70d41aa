"""Writing a cell log as MCAP: the cell's own topics, and for a run the twin made, the frames and
poses Foxglove and Rerun show (``foxglove.FrameTransforms``, ``foxglove.PoseInFrame``).

Messages are JSON, each channel's schema its JSON schema under its exact name
(``twin.logs.schema``). Samples come in blocks (``SampleBlock``: a few control samples as arrays)
so that rotations become quaternions in one numpy call per block and numbers are formatted in
one pass; numbers are written with ten significant digits (1e-10 of a metre at a metre: far below
any sensor). Each block is written as a zstd-compressed chunk of its own, so a run killed mid-way
leaves a file readable up to its last block (the reader says where it ends). ``close()`` writes
MCAP's summary and footer.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.logs.cell_log import CellHeader, CellLog
from twin.logs.mcap_file import McapFile
from twin.logs.schema import (
    HEADER,
    JOINTS,
    MEASUREMENT,
    METADATA_SCENARIO,
    OBJECTS,
    POSE_TOPICS,
    TF,
    TOPICS,
    TWIN_ERRORS,
)
from twin.model.rotation_arrays import quats_from_matrices

__all__ = ["CellLogWriter", "SampleBlock", "log_to_mcap", "poses_xyzw", "NUMBER"]

Vec = NDArray[np.float64]

NUMBER = "%.10g"
"""How every number is written."""


def poses_xyzw(T: Vec) -> Vec:
    """(..., 7) positions and xyzw quaternions of transforms (..., 4, 4)."""
    T = np.asarray(T, float)
    shape = T.shape[:-2]
    flat = T.reshape(-1, 4, 4)
    q = quats_from_matrices(flat[:, :3, :3])  # w, x, y, z
    out = np.concatenate([flat[:, :3, 3], q[:, 1:], q[:, :1]], axis=1)
    return out.reshape(*shape, 7)


class SampleBlock(NamedTuple):
    """A few control samples of one cell, as arrays (n samples)."""

    t: Vec
    """(n,) sample times [s]: encoders read and commands sent."""
    q_cranks: Vec
    """(n, 6) crank encoders [rad]."""
    u_cranks: Vec
    """(n, 6) crank velocity commands [rad/s]."""
    theta: Vec
    """(n,) stage encoder [rad]."""
    u_stage: Vec
    """(n,) stage velocity command [rad/s]."""
    q_arm: Vec
    """(n, 6) arm encoders [rad]."""
    u_arm: Vec
    """(n, 6) arm velocity commands [rad/s]."""
    has_measurement: NDArray[np.bool_]
    """(n,) a measurement arrived at the sample."""
    seq: NDArray[np.int64]
    """(n,) its sequence number."""
    exposure_s: Vec
    """(n,) its exposure time [s]."""
    pose_ps: dict[str, Vec]
    """Per object, (n, 7) its pose in F_ps (x, y, z, qx, qy, qz, qw); NaN: not measured."""
    seen: dict[str, NDArray[np.bool_]]
    """Per object, (n, reflectors) which reflectors were seen."""
    frames: tuple[tuple[str, str], ...] = ()
    """(parent, child) of each frame of ``frame_poses``."""
    frame_poses: Vec | None = None
    """(n, F, 7) each frame's pose in its parent (NaN rows: not there at that sample)."""


def _ns(t: float) -> int:
    """A time [s] on the log's clock as MCAP's nanoseconds."""
    return max(0, int(round(t * 1e9)))


def _stamp(t: float) -> str:
    ns = _ns(t)
    return f'{{"sec":{ns // 1_000_000_000},"nsec":{ns % 1_000_000_000}}}'


_POSE = (
    '{"position":{"x":' + NUMBER + ',"y":' + NUMBER + ',"z":' + NUMBER + "},"
    '"orientation":{"x":' + NUMBER + ',"y":' + NUMBER + ',"z":' + NUMBER + ',"w":' + NUMBER + "}}"
)
_TRANSFORM = (
    '"translation":{"x":' + NUMBER + ',"y":' + NUMBER + ',"z":' + NUMBER + "},"
    '"rotation":{"x":' + NUMBER + ',"y":' + NUMBER + ',"z":' + NUMBER + ',"w":' + NUMBER + "}}"
)
_SIX = ",".join([NUMBER] * 6)
_JOINTS = (
    '{"time_s":' + NUMBER + ',"leader":{"crank_command_rad_s":[' + _SIX + '],'
    '"crank_encoder_rad":[' + _SIX + '],"stage_command_rad_s":' + NUMBER + ','
    '"stage_encoder_rad":' + NUMBER + '},"follower":{"joint_command_rad_s":[' + _SIX + '],'
    '"joint_encoder_rad":[' + _SIX + "]}}"
)  # fmt: skip


class CellLogWriter:
    """One cell's log, written block by block (``twin_topics``: also the frames, poses and
    errors only a simulation knows)."""

    def __init__(
        self,
        out: Path | IO[bytes],
        header: CellHeader,
        *,
        twin_topics: bool = True,
        scenario_text: str | None = None,
        attachments: Sequence[tuple[str, str, bytes]] = (),
        compression: str = "zstd",
    ) -> None:
        """attachments: (file name, media type, bytes) of the course and mandrel files;
        compression: the chunks' (zstd, lz4 or '')."""
        self._file = open(out, "wb") if isinstance(out, Path) else out  # noqa: SIM115 - closed in close()
        self._owns = isinstance(out, Path)
        self._w = McapFile(self._file, compression)
        self._w.start(profile="", library="afp-twin")
        self._channels: dict[str, int] = {}
        topics = [HEADER, MEASUREMENT, JOINTS]
        if twin_topics:
            topics += [TF, *POSE_TOPICS.values(), TWIN_ERRORS]
        for topic in topics:
            schema = TOPICS[topic]
            sid = self._w.register_schema(
                schema["title"], "jsonschema", json.dumps(schema).encode()
            )
            self._channels[topic] = self._w.register_channel(topic, "json", sid)
        if scenario_text is not None:
            self._w.add_metadata(METADATA_SCENARIO, {"scenario.toml": scenario_text})
        for name, media, data in attachments:
            self._w.add_attachment(0, 0, name, media, data)
        self._put(HEADER, 0.0, json.dumps(header.document(), separators=(",", ":")))
        self.samples = 0
        """Control samples written."""
        self._closed = False

    def _put(self, topic: str, t: float, text: str) -> None:
        ns = _ns(t)
        self._w.add_message(self._channels[topic], ns, text.encode(), ns)

    def static_frames(self, t: float, frames: Sequence[tuple[str, str]], poses: Vec) -> None:
        """Frames that do not move (the sensor, the arm's base), once: (F, 7) their poses."""
        if TF in self._channels:
            self._put(TF, t, self._transforms(t, frames, np.asarray(poses, float)))

    def _transforms(self, t: float, frames: Sequence[tuple[str, str]], poses: Vec) -> str:
        return '{"transforms":[' + self._items(t, frames, poses) + "]}"

    @staticmethod
    def _items(t: float, frames: Sequence[tuple[str, str]], poses: Vec) -> str:
        stamp = _stamp(t)
        return ",".join(
            f'{{"timestamp":{stamp},"parent_frame_id":"{p}","child_frame_id":"{c}",'
            + _TRANSFORM % tuple(row)
            for (p, c), row in zip(frames, poses.tolist(), strict=True)
            if row[0] == row[0]  # not NaN: the frame is there
        )

    def block(self, b: SampleBlock) -> None:
        """A block of samples, written as one chunk."""
        t = b.t.tolist()
        joints = np.column_stack(
            [b.t, b.u_cranks, b.q_cranks, b.u_stage, b.theta, b.u_arm, b.q_arm]
        ).tolist()
        poses = {o: b.pose_ps[o].tolist() for o in OBJECTS}
        for i, ti in enumerate(t):
            if b.has_measurement[i]:
                self._measurement(i, ti, b, poses)
            self._put(JOINTS, ti, _JOINTS % tuple(joints[i]))
        if b.frame_poses is not None and TF in self._channels:
            # One message for the block: each transform carries its own sample's time stamp.
            items = [self._items(ti, b.frames, b.frame_poses[i]) for i, ti in enumerate(t)]
            self._put(TF, t[0], '{"transforms":[' + ",".join(x for x in items if x) + "]}")
        self.samples += len(t)
        self._w.flush()

    def _measurement(self, i: int, t: float, b: SampleBlock, poses: dict[str, list[Any]]) -> None:
        parts = []
        exposure = float(b.exposure_s[i])
        for o in OBJECTS:
            row = poses[o][i]
            pose = "null" if row[0] != row[0] else _POSE % tuple(row)
            flags = ",".join("true" if s else "false" for s in b.seen[o][i])
            parts.append(f'"{o}":{{"pose":{pose},"seen":[{flags}]}}')
            if pose != "null" and POSE_TOPICS[o] in self._channels:
                self._put(
                    POSE_TOPICS[o],
                    t,
                    f'{{"timestamp":{_stamp(exposure)},"frame_id":"sensor","pose":{pose}}}',
                )
        self._put(
            MEASUREMENT,
            t,
            f'{{"seq":{int(b.seq[i])},"exposure_time_s":{NUMBER % exposure},'
            f'"arrival_time_s":{NUMBER % t},"objects":{{{",".join(parts)}}}}}',
        )

    def errors(
        self,
        t: Vec,
        phases: Sequence[str],
        relative_mm_deg: Vec,
        placement: dict[int, dict[str, float]],
    ) -> None:
        """What only the simulation knows, per sample: the true relative error [mm, deg] and the
        tow's deviations (by sample index; none off the course or without a mandrel)."""
        rows = np.asarray(relative_mm_deg, float).tolist()
        for k, (ti, ph, e) in enumerate(zip(t.tolist(), phases, rows, strict=True)):
            d = placement.get(k)
            place = (
                "null"
                if d is None
                else "{" + ",".join(f'"{q}":{NUMBER % v}' for q, v in d.items()) + "}"
            )
            self._put(
                TWIN_ERRORS,
                ti,
                f'{{"time_s":{NUMBER % ti},"phase":"{ph}","relative_error_mm_deg":['
                + _SIX % tuple(e)
                + f'],"placement":{place}}}',
            )
        self._w.flush()

    def close(self) -> None:
        """Write the summary and footer (the file is complete) and close it (once)."""
        if self._closed:
            return
        self._closed = True
        self._w.finish()
        if self._owns:
            self._file.close()

    def __enter__(self) -> CellLogWriter:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def log_to_mcap(
    log: CellLog, out: Path | IO[bytes], block: int = 100, compression: str = "zstd"
) -> None:
    """A cell log (read from CSV, say) written as MCAP with the cell's topics only."""
    h = log.header
    by_arrival: dict[float, int] = {float(a): i for i, a in enumerate(log.arrival_s)}
    with CellLogWriter(out, h, twin_topics=False, compression=compression) as w:
        # Measurements that arrived between joint samples go with the next joint sample's block
        # but keep their own time stamps.
        n = log.n_joint_samples
        used: set[int] = set()
        for s in range(0, n, block):
            idx = np.arange(s, min(n, s + block))
            t = log.t_s[idx]
            m = np.array([by_arrival.get(float(x), -1) for x in t])
            has = m >= 0
            used.update(int(j) for j in m[has])
            mi = np.where(has, m, 0)
            w.block(
                SampleBlock(
                    t,
                    log.q_cranks[idx],
                    log.u_cranks[idx],
                    log.theta[idx],
                    log.u_stage[idx],
                    log.q_arm[idx],
                    log.u_arm[idx],
                    has,
                    log.seq[mi],
                    log.exposure_s[mi],
                    {o: log.pose_ps[o][mi] for o in OBJECTS},
                    {o: log.seen[o][mi] for o in OBJECTS},
                )
            )
        rest = [i for i in range(log.n_measurements) if i not in used]
        if rest:  # measurements that arrived at no joint sample's time: their own messages
            idx = np.asarray(rest)
            nan6 = np.full((len(idx), 6), np.nan)
            for i in idx:
                w._measurement(  # noqa: SLF001 - the writer's own helper, one sample at a time
                    0,
                    float(log.arrival_s[i]),
                    SampleBlock(
                        log.arrival_s[[i]],
                        nan6[:1],
                        nan6[:1],
                        nan6[0, :1],
                        nan6[0, :1],
                        nan6[:1],
                        nan6[:1],
                        np.ones(1, bool),
                        log.seq[[i]],
                        log.exposure_s[[i]],
                        {o: log.pose_ps[o][[i]] for o in OBJECTS},
                        {o: log.seen[o][[i]] for o in OBJECTS},
                    ),
                    {o: log.pose_ps[o][[i]].tolist() for o in OBJECTS},
                )
