"""The cell log's messages taken apart one by one: the header, a measurement, a joint sample.

The MCAP reader takes each message of a file through these, and so does the shadow feed
(``twin.shadow.wire``) for each datagram or line of a cell's live stream: a message is untrusted
JSON, and what is wrong with it is one ``CellLogError`` naming where (``Fields.where``: the file,
topic and message, or the sender and datagram) and the field, with what it needs.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from twin.logs.cell_log import CellHeader, CellLog, CellLogError
from twin.logs.schema import OBJECTS

__all__ = [
    "Fields",
    "Measurement",
    "JointSample",
    "header_from",
    "measurement_from",
    "joints_from",
    "MAX_REFLECTORS",
    "measurement_document",
    "joints_document",
    "measurement_at",
    "joints_at",
]

MAX_REFLECTORS = 1024
"""The most reflectors a tracked object may carry (the twin's carry a handful)."""


class Measurement(NamedTuple):
    """One photogrammetry sample (``/cell/measurement``)."""

    seq: int
    """Its sequence number."""
    exposure_s: float
    """When the cameras exposed [s], on the cell's clock."""
    arrival_s: float
    """When the poses reached the controller [s]."""
    pose_ps: dict[str, list[float]]
    """Per object its pose in F_ps: x, y, z [m], qx, qy, qz, qw; all NaN: not measured."""
    seen: dict[str, list[bool]]
    """Per object which of its reflectors both cameras saw."""


class JointSample(NamedTuple):
    """Both robots' encoders and commands at one control sample (``/cell/joints``)."""

    t_s: float
    """When the encoders were read and the commands sent [s]."""
    q_cranks: list[float]
    """(6) crank encoders [rad]."""
    u_cranks: list[float]
    """(6) crank velocity commands [rad/s]."""
    theta: float
    """Stage encoder [rad]."""
    u_stage: float
    """Stage velocity command [rad/s]."""
    q_arm: list[float]
    """(6) arm joint encoders [rad]."""
    u_arm: list[float]
    """(6) arm joint velocity commands [rad/s]."""


class Fields:
    """Taking one JSON message apart, with messages that say where."""

    def __init__(self, source: str, topic: str, i: int | str, doc: Any) -> None:
        self.where = f"{source}, topic {topic}, message {i}"
        if not isinstance(doc, dict):
            raise CellLogError(f"{self.where}: not a JSON object")
        self.doc = doc

    def fail(self, name: str, what: str) -> CellLogError:
        return CellLogError(f"{self.where}, field {name}: {what}")

    def get(self, name: str, doc: dict[str, Any] | None = None) -> Any:
        d = self.doc if doc is None else doc
        if name not in d:
            raise self.fail(name, "missing; every message of this topic has it")
        return d[name]

    def number(self, name: str, doc: dict[str, Any] | None = None) -> float:
        v = self.get(name, doc)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(name, f"{str(v)[:40]!r} is not a finite number")
        return float(v)

    def optional_number(self, name: str) -> float | None:
        return None if self.doc.get(name) is None else self.number(name)

    def numbers(self, name: str, n: int) -> list[float]:
        v = self.get(name)
        if not isinstance(v, list) or len(v) != n:
            got = len(v) if isinstance(v, list) else "not a list"
            raise self.fail(name, f"holds {got} values; it needs {n} (one per joint)")
        out = []
        for j, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise self.fail(f"{name}[{j}]", f"{str(x)[:40]!r} is not a finite number")
            out.append(float(x))
        return out

    def inner(self, name: str) -> Fields:
        """The fields of an object inside this message (``leader``, ``follower``)."""
        f = Fields.__new__(Fields)
        f.where = f"{self.where}, {name}"
        doc = self.get(name)
        if not isinstance(doc, dict):
            raise self.fail(name, "an object of its commands and encoders")
        f.doc = doc
        return f


def header_from(f: Fields) -> CellHeader:
    """A ``/cell/header`` message."""
    refl = f.get("reflectors")
    if not isinstance(refl, dict) or not all(
        isinstance(refl.get(o), int)
        and not isinstance(refl.get(o), bool)
        and 0 < refl[o] <= MAX_REFLECTORS
        for o in OBJECTS
    ):
        raise f.fail(
            "reflectors",
            f"give the reflectors of each object, 1 to {MAX_REFLECTORS}: {{platform: N, head: N}}",
        )
    schema = f.get("log_schema")
    return CellHeader(
        course=str(f.get("course")),
        mandrel=str(f.get("mandrel")),
        cell=str(f.get("cell")),
        control_period_s=f.number("control_period_s"),
        sensor_period_s=f.number("sensor_period_s"),
        course_start_s=f.number("course_start_s"),
        reflectors={o: int(refl[o]) for o in OBJECTS},
        source=str(f.get("source")),
        method=None if f.doc.get("method") is None else str(f.doc["method"]),
        course_speed_mm_s=f.optional_number("course_speed_mm_s"),
        course_length_s=f.optional_number("course_length_s"),
        log_schema=schema if isinstance(schema, int) and not isinstance(schema, bool) else -1,
    )


def _pose(f: Fields, obj: str, doc: Any) -> list[float]:
    if doc is None:
        return [math.nan] * 7
    if not isinstance(doc, dict):
        raise f.fail(f"objects.{obj}.pose", "a pose object or null")
    pos, ori = doc.get("position"), doc.get("orientation")
    if not isinstance(pos, dict) or not isinstance(ori, dict):
        raise f.fail(f"objects.{obj}.pose", "needs position {x, y, z} and orientation {x, y, z, w}")
    return [f.number(a, pos) for a in "xyz"] + [f.number(a, ori) for a in "xyzw"]


def measurement_from(f: Fields, reflectors: dict[str, int]) -> Measurement:
    """A ``/cell/measurement`` message of a cell whose objects carry ``reflectors``."""
    s = f.get("seq")
    if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**63:
        raise f.fail("seq", "a whole number in [0, 2^63)")
    exposure = f.number("exposure_time_s")
    arrival = f.number("arrival_time_s")
    objs = f.get("objects")
    if not isinstance(objs, dict):
        raise f.fail("objects", "an object of platform and head")
    poses, seen = {}, {}
    for o in OBJECTS:
        od = objs.get(o)
        if not isinstance(od, dict) or "pose" not in od or "seen" not in od:
            raise f.fail(f"objects.{o}", "needs pose (or null) and seen")
        poses[o] = _pose(f, o, od["pose"])
        flags = od["seen"]
        if not isinstance(flags, list) or len(flags) != reflectors[o]:
            raise f.fail(f"objects.{o}.seen", f"needs {reflectors[o]} true/false")
        if not all(isinstance(x, bool) for x in flags):
            raise f.fail(f"objects.{o}.seen", "holds true/false only")
        seen[o] = flags
    return Measurement(s, exposure, arrival, poses, seen)


def joints_from(f: Fields) -> JointSample:
    """A ``/cell/joints`` message."""
    t = f.number("time_s")
    lead, fol = f.inner("leader"), f.inner("follower")
    return JointSample(
        t_s=t,
        q_cranks=lead.numbers("crank_encoder_rad", 6),
        u_cranks=lead.numbers("crank_command_rad_s", 6),
        theta=lead.number("stage_encoder_rad"),
        u_stage=lead.number("stage_command_rad_s"),
        q_arm=fol.numbers("joint_encoder_rad", 6),
        u_arm=fol.numbers("joint_command_rad_s", 6),
    )


def _pose_document(p: list[float]) -> dict[str, Any] | None:
    if p[0] != p[0]:  # NaN: not measured
        return None
    return {
        "position": {"x": p[0], "y": p[1], "z": p[2]},
        "orientation": {"x": p[3], "y": p[4], "z": p[5], "w": p[6]},
    }


def measurement_document(m: Measurement) -> dict[str, Any]:
    """A measurement as its ``/cell/measurement`` message."""
    return {
        "seq": m.seq,
        "exposure_time_s": m.exposure_s,
        "arrival_time_s": m.arrival_s,
        "objects": {
            o: {"pose": _pose_document(m.pose_ps[o]), "seen": list(m.seen[o])} for o in OBJECTS
        },
    }


def joints_document(j: JointSample) -> dict[str, Any]:
    """A joint sample as its ``/cell/joints`` message."""
    return {
        "time_s": j.t_s,
        "leader": {
            "crank_command_rad_s": list(j.u_cranks),
            "crank_encoder_rad": list(j.q_cranks),
            "stage_command_rad_s": j.u_stage,
            "stage_encoder_rad": j.theta,
        },
        "follower": {"joint_command_rad_s": list(j.u_arm), "joint_encoder_rad": list(j.q_arm)},
    }


def measurement_at(log: CellLog, i: int) -> Measurement:
    """Measurement i of a log."""
    return Measurement(
        int(log.seq[i]),
        float(log.exposure_s[i]),
        float(log.arrival_s[i]),
        {o: log.pose_ps[o][i].tolist() for o in OBJECTS},
        {o: log.seen[o][i].tolist() for o in OBJECTS},
    )


def joints_at(log: CellLog, k: int) -> JointSample:
    """Joint sample k of a log."""
    return JointSample(
        float(log.t_s[k]),
        log.q_cranks[k].tolist(),
        log.u_cranks[k].tolist(),
        float(log.theta[k]),
        float(log.u_stage[k]),
        log.q_arm[k].tolist(),
        log.u_arm[k].tolist(),
    )
