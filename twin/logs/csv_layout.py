"""The cell log as one wide CSV file, for labs that export their tracker's data as text.

The layout (schema 1): first the header as comment lines ``# key: value`` (the header topic's
fields: ``course``, ``mandrel``, ``cell``, ``control_period_s``, ``sensor_period_s``,
``course_start_s``, ``reflectors_platform``, ``reflectors_head``, ``method``, ``source``,
``log_schema``), then one row per instant, with the columns of ``COLUMNS``:

* the joint sample taken then (``time_s``, the cranks', stage's and arm's encoders [rad] and velocity
  commands [rad/s]), or those cells empty when no joint sample was taken at that instant;
* the measurement that arrived then (``seq``, ``exposure_time_s``, ``arrival_time_s``, and per
  object its position [m] and xyzw quaternion in F_ps, empty when it was not measured, and
  ``<object>_seen``, one digit per reflector: 1 seen, 0 not), or those cells empty.

Values are plain decimal numbers; nothing is filled in where a cell is empty.
"""

from __future__ import annotations

import csv
import io
import math
from typing import Any

import numpy as np

from twin.logs.cell_log import CellHeader, CellLog, CellLogError
from twin.logs.schema import LOG_SCHEMA, OBJECTS

__all__ = ["COLUMNS", "log_to_csv", "log_from_csv"]

_POSE = ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")
JOINT_COLUMNS = (
    "time_s",
    *(f"crank_command_{j}_rad_s" for j in range(1, 7)),
    *(f"crank_encoder_{j}_rad" for j in range(1, 7)),
    "stage_command_rad_s",
    "stage_encoder_rad",
    *(f"arm_command_{j}_rad_s" for j in range(1, 7)),
    *(f"arm_encoder_{j}_rad" for j in range(1, 7)),
)
MEASUREMENT_COLUMNS = (
    "seq",
    "exposure_time_s",
    "arrival_time_s",
    *(f"{o}_{c}" for o in OBJECTS for c in (*_POSE, "seen")),
)
COLUMNS = (*JOINT_COLUMNS, *MEASUREMENT_COLUMNS)
"""Every column, in the order a written file has them."""
_HEADER_KEYS = (
    "log_schema",
    "course",
    "mandrel",
    "cell",
    "control_period_s",
    "sensor_period_s",
    "course_start_s",
    "reflectors_platform",
    "reflectors_head",
    "method",
    "source",
    "course_speed_mm_s",
    "course_length_s",
)


def _cell(v: float) -> str:
    return repr(float(v)) if math.isfinite(v) else ""


def log_to_csv(log: CellLog) -> str:
    """The log in the wide layout (a measurement on the row of the joint sample it arrived
    at, or on a row of its own)."""
    h = log.header
    out = io.StringIO()
    out.write(f"# afp-twin cell log, the wide CSV layout of schema {LOG_SCHEMA}\n")
    for k, v in (
        ("log_schema", h.log_schema),
        ("course", h.course),
        ("mandrel", h.mandrel),
        ("cell", h.cell),
        ("control_period_s", repr(h.control_period_s)),
        ("sensor_period_s", repr(h.sensor_period_s)),
        ("course_start_s", repr(h.course_start_s)),
        ("reflectors_platform", h.reflectors["platform"]),
        ("reflectors_head", h.reflectors["head"]),
        ("method", h.method or ""),
        ("source", h.source),
        ("course_speed_mm_s", "" if h.course_speed_mm_s is None else repr(h.course_speed_mm_s)),
        ("course_length_s", "" if h.course_length_s is None else repr(h.course_length_s)),
    ):
        out.write(f"# {k}: {v}\n")
    w = csv.writer(out, lineterminator="\n")
    w.writerow(COLUMNS)
    rows: dict[float, dict[str, str]] = {}
    for i, t in enumerate(log.t_s):
        vals = [
            *log.u_cranks[i],
            *log.q_cranks[i],
            log.u_stage[i],
            log.theta[i],
            *log.u_arm[i],
            *log.q_arm[i],
        ]
        rows[float(t)] = dict(zip(JOINT_COLUMNS, [_cell(t), *map(_cell, vals)], strict=True))
    for i, a in enumerate(log.arrival_s):
        row = rows.setdefault(float(a), {})
        row["seq"] = str(int(log.seq[i]))
        row["exposure_time_s"] = _cell(log.exposure_s[i])
        row["arrival_time_s"] = _cell(a)
        for o in OBJECTS:
            for c, v in zip(_POSE, log.pose_ps[o][i], strict=True):
                row[f"{o}_{c}"] = _cell(v)
            row[f"{o}_seen"] = "".join("1" if s else "0" for s in log.seen[o][i])
    for t in sorted(rows):
        w.writerow([rows[t].get(c, "") for c in COLUMNS])
    return out.getvalue()


def _quoted(text: str) -> str:
    """A cell as a message quotes it: whole when short, its first 40 characters and its length
    when not (a cell of 5,000 digits is not repeated back)."""
    return repr(text) if len(text) <= 40 else f"{text[:40]!r}... ({len(text):,} characters)"


def _number(source: str, line: int, column: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise CellLogError(
            f"{source}, line {line}, column {column}: {_quoted(text)} is not a number"
        ) from None
    if not math.isfinite(v):
        raise CellLogError(f"{source}, line {line}, column {column}: {_quoted(text)} is not finite")
    return v


def log_from_csv(text: str, source: str) -> CellLog:
    """A log in the wide layout (not yet checked: ``check_log`` does that)."""
    lines = text.splitlines()
    meta: dict[str, str] = {}
    n = 0
    while n < len(lines) and lines[n].startswith("#"):
        body = lines[n][1:].strip()
        if ":" in body:
            k, v = body.split(":", 1)
            meta[k.strip()] = v.strip()
        n += 1
    optional = ("method", "course_speed_mm_s", "course_length_s")
    missing = [k for k in _HEADER_KEYS if k not in meta and k not in optional]
    if missing:
        raise CellLogError(
            f"{source}: the header lines lack {', '.join(missing)}; a CSV cell log starts with "
            "'# key: value' lines (see the user guide's file formats)"
        )

    def header_number(k: str) -> float:
        return _number(source, 1 + list(meta).index(k) + 1, f"# {k}", meta[k])

    try:
        refl = {o: int(meta[f"reflectors_{o}"]) for o in OBJECTS}
        schema = int(meta["log_schema"])
    except ValueError:
        raise CellLogError(
            f"{source}: # log_schema and # reflectors_<object> take whole numbers"
        ) from None
    header = CellHeader(
        course=meta["course"],
        mandrel=meta["mandrel"],
        cell=meta["cell"],
        control_period_s=header_number("control_period_s"),
        sensor_period_s=header_number("sensor_period_s"),
        course_start_s=header_number("course_start_s"),
        reflectors=refl,
        source=meta["source"],
        method=meta.get("method") or None,
        course_speed_mm_s=header_number("course_speed_mm_s")
        if meta.get("course_speed_mm_s")
        else None,
        course_length_s=header_number("course_length_s") if meta.get("course_length_s") else None,
        log_schema=schema,
    )
    reader = csv.reader(io.StringIO("\n".join(lines[n:])))
    try:
        columns = next(reader)
    except StopIteration:
        raise CellLogError(f"{source}: no column line after the header") from None
    absent = [c for c in COLUMNS if c not in columns]
    if absent:
        raise CellLogError(
            f"{source}, line {n + 1}: the columns lack {', '.join(absent[:6])}"
            + (f" and {len(absent) - 6} more" if len(absent) > 6 else "")
            + "; the wide layout's columns are listed in the user guide"
        )
    at = {c: columns.index(c) for c in COLUMNS}
    joints: dict[str, list[Any]] = {c: [] for c in JOINT_COLUMNS}
    meas: dict[str, list[Any]] = {c: [] for c in MEASUREMENT_COLUMNS}
    for r, row in enumerate(reader, start=n + 2):
        if len(row) != len(columns):
            raise CellLogError(
                f"{source}, line {r}: {len(row)} fields, the column line has {len(columns)}"
            )
        if row[at["time_s"]].strip():
            for c in JOINT_COLUMNS:
                joints[c].append(_number(source, r, c, row[at[c]]))
        if row[at["seq"]].strip():
            for c in MEASUREMENT_COLUMNS:
                v = row[at[c]].strip()
                if c.endswith("_seen"):
                    o = c[: -len("_seen")]
                    if len(v) != refl[o] or set(v) - {"0", "1"}:
                        raise CellLogError(
                            f"{source}, line {r}, column {c}: {_quoted(v)}; give one digit per "
                            f"reflector ({refl[o]}), 1 seen and 0 not"
                        )
                    meas[c].append([ch == "1" for ch in v])
                elif c == "seq":
                    # ASCII digits of at most 19, below 2^63: int() of 5,000 digits raises,
                    # and numpy's int64 overflows past 2^63.
                    if not (v.isascii() and v.isdigit()) or len(v) > 19 or int(v) >= 2**63:
                        raise CellLogError(
                            f"{source}, line {r}, column seq: {_quoted(v)} is not a whole "
                            "number in [0, 2^63)"
                        )
                    meas[c].append(int(v))
                elif v == "" and c.startswith(OBJECTS):
                    meas[c].append(math.nan)  # not measured
                else:
                    meas[c].append(_number(source, r, c, v))
    m = len(meas["seq"])

    def stack(prefix: str, what: str) -> np.ndarray:
        return np.array([joints[f"{prefix}_{j}_{what}"] for j in range(1, 7)], float).T.reshape(
            -1, 6
        )

    return CellLog(
        header=header,
        seq=np.asarray(meas["seq"], np.int64),
        exposure_s=np.asarray(meas["exposure_time_s"], float),
        arrival_s=np.asarray(meas["arrival_time_s"], float),
        pose_ps={
            o: np.array([meas[f"{o}_{c}"] for c in _POSE], float).T.reshape(m, 7) for o in OBJECTS
        },
        seen={o: np.asarray(meas[f"{o}_seen"], bool).reshape(m, refl[o]) for o in OBJECTS},
        t_s=np.asarray(joints["time_s"], float),
        q_cranks=stack("crank_encoder", "rad"),
        u_cranks=stack("crank_command", "rad_s"),
        theta=np.asarray(joints["stage_encoder_rad"], float),
        u_stage=np.asarray(joints["stage_command_rad_s"], float),
        q_arm=stack("arm_encoder", "rad"),
        u_arm=stack("arm_command", "rad_s"),
        source=source,
    )
