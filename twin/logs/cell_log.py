"""A cell log in memory: its header and its streams as arrays, checked once when read.

``CellLog`` is what both readers (MCAP and CSV) return and what replay and identification take:
the photogrammetry samples (sequence numbers, exposure and arrival times, each object's pose in
F_ps, NaN where it was not measured, and which reflectors were seen) and the joint samples (time,
the cranks', stage's and arm's encoders and velocity commands). ``check_log`` refuses what no
analysis can go on with (time going backwards, a sequence number repeated, a NaN where a number
must be, a length that does not match) with one message naming the file, the topic or column,
the sample and the fix, and returns warnings, with counts, for what it can go on with (samples
not measured, gaps in time, a recording that ends mid-way).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from twin.logs.schema import JOINTS, LOG_SCHEMA, MEASUREMENT, OBJECTS
from twin.model.errors import TwinError

__all__ = ["CellLogError", "CellHeader", "CellLog", "check_log", "DROPOUT_WARN_SHARE"]

Vec = NDArray[np.float64]

DROPOUT_WARN_SHARE = 0.10
"""Above this share of samples without a pose of an object, a log is read with a warning."""
_GAP_PERIODS = 1.5
"""Two samples further apart than this many periods are a gap."""
_MAX_POSITION_M = 20.0
"""A tracked pose further than this from the sensor is not in metres (millimetres, likely)."""
_MAX_ANGLE_RAD = 200.0
"""An encoder beyond this is not in radians (degrees, likely)."""


class CellLogError(TwinError, ValueError):
    """A cell log that cannot be read or analysed: the message names the file, the topic or
    column, the sample and the fix."""


@dataclass(frozen=True)
class CellHeader:
    """What a log is of (the ``/cell/header`` message)."""

    course: str
    """A built-in course's name or the course file's name."""
    mandrel: str
    """A built-in mandrel's name, a mesh file's name, or 'none'."""
    cell: str
    """The nominal cell it was made on ('afp-twin nominal' for the twin's)."""
    control_period_s: float
    """Interval of the joint samples [s]."""
    sensor_period_s: float
    """Interval of the photogrammetry samples [s]."""
    course_start_s: float
    """When the course starts on the log's clock [s] (the settle phase before it)."""
    reflectors: dict[str, int]
    """Reflectors per tracked object."""
    source: str
    """What wrote the log."""
    method: str | None = None
    """The coordination method that ran (None: not said)."""
    course_speed_mm_s: float | None = None
    """The speed a built-in course ran at [mm/s] (None: the course's own)."""
    course_length_s: float | None = None
    """How much of the course ran [s] (None: all of it)."""
    log_schema: int = LOG_SCHEMA
    """The format's version."""

    def document(self) -> dict[str, object]:
        """The header as its message's JSON document."""
        return {
            "log_schema": self.log_schema,
            "course": self.course,
            "mandrel": self.mandrel,
            "cell": self.cell,
            "control_period_s": self.control_period_s,
            "sensor_period_s": self.sensor_period_s,
            "course_start_s": self.course_start_s,
            "reflectors": dict(self.reflectors),
            "method": self.method,
            "course_speed_mm_s": self.course_speed_mm_s,
            "course_length_s": self.course_length_s,
            "source": self.source,
        }


@dataclass(frozen=True)
class CellLog:
    """A log's header and streams (N photogrammetry samples, M joint samples)."""

    header: CellHeader
    seq: NDArray[np.int64]
    """(N,) measurement sequence numbers."""
    exposure_s: Vec
    """(N,) exposure times [s]."""
    arrival_s: Vec
    """(N,) arrival times at the controller [s]."""
    pose_ps: dict[str, Vec]
    """Per object, (N, 7) its pose in F_ps: x, y, z [m], qx, qy, qz, qw; NaN rows: not measured."""
    seen: dict[str, NDArray[np.bool_]]
    """Per object, (N, reflectors) which reflectors both cameras saw."""
    t_s: Vec
    """(M,) joint sample times [s]."""
    q_cranks: Vec
    """(M, 6) crank encoders [rad]."""
    u_cranks: Vec
    """(M, 6) crank velocity commands [rad/s]."""
    theta: Vec
    """(M,) stage encoder [rad]."""
    u_stage: Vec
    """(M,) stage velocity command [rad/s]."""
    q_arm: Vec
    """(M, 6) arm joint encoders [rad]."""
    u_arm: Vec
    """(M, 6) arm joint velocity commands [rad/s]."""
    source: str = ""
    """Where it was read from (for messages)."""
    scenario_text: str | None = None
    """The scenario file of a run the twin recorded (None for a real cell's log)."""
    warnings: tuple[str, ...] = field(default=())
    """What was read with a warning (dropouts, gaps, an end mid-way), with counts."""

    @property
    def n_measurements(self) -> int:
        """Photogrammetry samples."""
        return len(self.seq)

    @property
    def n_joint_samples(self) -> int:
        """Joint samples."""
        return len(self.t_s)

    def measured(self, obj: str) -> NDArray[np.bool_]:
        """(N,) the samples where the object's pose was measured."""
        return np.all(np.isfinite(self.pose_ps[obj]), axis=1)


def _first_bad(mask: NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask)[0])


def check_log(log: CellLog) -> CellLog:
    """The log, with its warnings, once every check passed (``CellLogError`` otherwise)."""
    where = log.source or "the log"
    warnings = list(log.warnings)
    h = log.header
    if h.log_schema != LOG_SCHEMA:
        raise CellLogError(
            f"{where}: a cell log of schema {h.log_schema}; this twin reads schema {LOG_SCHEMA}"
        )
    for name in ("control_period_s", "sensor_period_s"):
        v = getattr(h, name)
        if not (math.isfinite(v) and 1e-4 <= v <= 10.0):
            raise CellLogError(f"{where}, header, {name}: {v!r} s is not a period in [1e-4, 10] s")
    if not math.isfinite(h.course_start_s) or h.course_start_s < 0:
        raise CellLogError(
            f"{where}, header, course_start_s: {h.course_start_s!r} s; give when the course "
            "starts on the log's clock (0 or later)"
        )
    if log.n_measurements == 0:
        raise CellLogError(f"{where}, topic {MEASUREMENT}: no measurement; a log needs some")
    if log.n_joint_samples < 2:
        raise CellLogError(f"{where}, topic {JOINTS}: fewer than 2 joint samples")
    _check_times(where, MEASUREMENT, "exposure_time_s", log.exposure_s)
    _check_times(where, JOINTS, "time_s", log.t_s)
    late = log.arrival_s < log.exposure_s
    if late.any():
        i = _first_bad(late)
        raise CellLogError(
            f"{where}, topic {MEASUREMENT}, sample {i}: arrival_time_s {log.arrival_s[i]:.6g} s "
            f"comes before its exposure_time_s {log.exposure_s[i]:.6g} s; the two stamps are of "
            "one clock, and a pose arrives after it is exposed"
        )
    dup = np.diff(log.seq) <= 0
    if dup.any():
        i = _first_bad(dup) + 1
        raise CellLogError(
            f"{where}, topic {MEASUREMENT}, sample {i}: seq {int(log.seq[i])} does not follow "
            f"{int(log.seq[i - 1])} (repeated or going back); each measurement has its own, "
            "increasing sequence number"
        )
    for name in ("q_cranks", "u_cranks", "theta", "u_stage", "q_arm", "u_arm"):
        a = np.asarray(getattr(log, name), float)
        bad = ~np.isfinite(a.reshape(len(a), -1)).all(axis=1)
        if bad.any():
            i = _first_bad(bad)
            raise CellLogError(
                f"{where}, topic {JOINTS}, sample {i}: {name} is not a number there (NaN or "
                "infinite); a joint sample holds every reading and command"
            )
        if name.startswith(("q_", "theta")) and np.abs(a).max() > _MAX_ANGLE_RAD:
            raise CellLogError(
                f"{where}, {name}: readings up to {np.abs(a).max():.4g}, not radians (degrees?); "
                "write encoders in rad"
            )
    for obj in OBJECTS:
        p = log.pose_ps[obj]
        partial = np.asarray(np.isnan(p).any(axis=1) & ~np.isnan(p).all(axis=1))
        if partial.any():
            i = _first_bad(partial)
            raise CellLogError(
                f"{where}, topic {MEASUREMENT}, sample {i}, {obj}: a pose with some numbers "
                "missing; give all seven (x, y, z, qx, qy, qz, qw) or none (not measured)"
            )
        ok = log.measured(obj)
        if ok.any() and np.abs(p[ok, :3]).max() > _MAX_POSITION_M:
            raise CellLogError(
                f"{where}, topic {MEASUREMENT}, {obj}: positions up to {np.abs(p[ok, :3]).max():.4g} "
                "from the sensor, not metres (millimetres?); write poses in m"
            )
        norms = np.linalg.norm(p[ok, 3:], axis=1)
        if len(norms) and np.abs(norms - 1.0).max() > 1e-3:
            i = int(np.flatnonzero(ok)[np.argmax(np.abs(norms - 1.0))])
            raise CellLogError(
                f"{where}, topic {MEASUREMENT}, sample {i}, {obj}: the quaternion's norm is "
                f"{np.linalg.norm(p[i, 3:]):.6g}, not 1; write unit quaternions (x, y, z, w)"
            )
        lost = int((~ok).sum())
        if lost > DROPOUT_WARN_SHARE * log.n_measurements:
            warnings.append(
                f"{where}: {obj} not measured in {lost} of {log.n_measurements} samples "
                f"({100 * lost / log.n_measurements:.0f} %); they are left out, never filled in"
            )
        if log.seen[obj].shape != (log.n_measurements, h.reflectors[obj]):
            raise CellLogError(
                f"{where}, topic {MEASUREMENT}, {obj}: seen lists {log.seen[obj].shape[1]} "
                f"reflectors, the header {h.reflectors[obj]}"
            )
    for name, t, period in (
        ("joint samples", log.t_s, h.control_period_s),
        ("measurements", log.exposure_s, h.sensor_period_s),
    ):
        gaps = int((np.diff(t) > _GAP_PERIODS * period).sum())
        if gaps:
            warnings.append(
                f"{where}: {gaps} gap(s) in the {name} longer than {_GAP_PERIODS:g} periods; "
                "read across them, never filled in"
            )
    return CellLog(**{**log.__dict__, "warnings": tuple(warnings)})


def _check_times(where: str, topic: str, name: str, t: Vec) -> None:
    bad = ~np.isfinite(t)
    if bad.any():
        i = _first_bad(bad)
        raise CellLogError(f"{where}, topic {topic}, sample {i}: {name} is not a number")
    back = np.diff(t) <= 0
    if back.any():
        i = _first_bad(back) + 1
        raise CellLogError(
            f"{where}, topic {topic}, sample {i}: {name} {t[i]:.6g} s does not come after the "
            f"previous {t[i - 1]:.6g} s (time going backwards, or a sample repeated); sort the "
            "log by time and drop repeats"
        )
