"""The shadow stream's wire format (version ``WIRE``): a cell's log, message by message, live.

Each message is one UDP datagram, or one line of a TCP stream (ended by a newline), of UTF-8 JSON:

    {"wire": 1, "n": 1234, "topic": "/cell/joints", "msg": {...}}

``n`` numbers the stream's messages, all topics together, from any start, one more per message
sent (the feed counts from it what was lost, reordered or repeated); ``topic`` is one of the
cell log's topics (``/cell/header``, ``/cell/measurement``, ``/cell/joints``) and ``msg`` that
topic's message exactly as in a cell log (twin.logs.schema). A sender sends the header first and
again every second or so, so that a twin that joins late learns what the cell is laying. A
message is at most ``MAX_MESSAGE_BYTES``.

``parse`` takes one message apart; what is wrong is a ``WireError`` whose ``kind`` (one of
``KINDS``) is what the feed counts, and whose text says where and what to fix.
"""

from __future__ import annotations

import json
import math
from typing import Any, NamedTuple

from twin.logs.cell_log import CellHeader, CellLogError
from twin.logs.messages import (
    Fields,
    JointSample,
    Measurement,
    header_from,
    joints_from,
    measurement_from,
)
from twin.logs.schema import HEADER, JOINTS, LOG_SCHEMA, MEASUREMENT, OBJECTS
from twin.model.errors import TwinError

__all__ = ["WIRE", "KINDS", "MAX_MESSAGE_BYTES", "Packet", "WireError", "parse", "encode"]

WIRE = 1
"""Version of the wire format."""
MAX_MESSAGE_BYTES = 16 << 10
"""The largest message [bytes] (a measurement of two objects with 30 reflectors is under 2 kB)."""
MAX_N = 2**53
"""Stream numbers lie in [0, 2^53)."""
KINDS = {
    "oversized": "messages over the size limit",
    "malformed": "messages that are not JSON objects of the wire format",
    "version": "messages of a wire version this twin does not speak",
    "topic": "messages of a topic the stream does not carry",
    "field": "messages with a field missing, of the wrong kind or out of range",
    "before header": "measurements before the stream's first header",
    "sender": "messages from a sender not allowed",
    "flood": "messages dropped: the stream came faster than the twin takes it",
}
"""Kinds of bad messages the feed counts, and what each is."""

_MAX_POSITION_M = 20.0
_MAX_ANGLE_RAD = 200.0
_MAX_RATE_RAD_S = 100.0
_MAX_TIME_S = 1e7


class WireError(TwinError):
    """A message the twin cannot take (``kind``: a key of ``KINDS``)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


class Packet(NamedTuple):
    """One message taken apart."""

    n: int
    """Its stream number."""
    topic: str
    """Its topic."""
    payload: CellHeader | Measurement | JointSample
    """The message."""
    doc: dict[str, Any]
    """The message as it came (for the session's recording)."""


def encode(n: int, topic: str, doc: dict[str, Any]) -> bytes:
    """One message on the wire (without the TCP stream's newline)."""
    return json.dumps(
        {"wire": WIRE, "n": n, "topic": topic, "msg": doc}, separators=(",", ":")
    ).encode()


def parse(data: bytes, sender: str, reflectors: dict[str, int] | None) -> Packet:
    """One message from ``sender`` (for the messages), of a stream whose header gave
    ``reflectors`` (None: no header yet)."""
    where = f"shadow stream from {sender}"
    if len(data) > MAX_MESSAGE_BYTES:
        raise WireError(
            "oversized",
            f"{where}: a message of {len(data):,} bytes; the wire format allows "
            f"{MAX_MESSAGE_BYTES:,}",
        )
    try:
        doc = json.loads(data)
    except (ValueError, RecursionError):
        raise WireError("malformed", f"{where}: a message that is not UTF-8 JSON") from None
    if not isinstance(doc, dict):
        raise WireError("malformed", f"{where}: a message that is not a JSON object")
    wire = doc.get("wire")
    if wire != WIRE or isinstance(wire, bool):
        raise WireError(
            "version",
            f"{where}: wire version {str(wire)[:20]!r}; this twin speaks version {WIRE} "
            '(each message {"wire": 1, "n": ..., "topic": ..., "msg": {...}})',
        )
    n = doc.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n < MAX_N:
        raise WireError("field", f"{where}: field n {str(n)[:30]!r}: a whole number in [0, 2^53)")
    topic = doc.get("topic")
    if topic not in (HEADER, MEASUREMENT, JOINTS):
        raise WireError(
            "topic",
            f"{where}, message {n}: topic {str(topic)[:40]!r}; the stream carries {HEADER}, "
            f"{MEASUREMENT} and {JOINTS}",
        )
    msg = doc.get("msg")
    try:
        f = Fields(where, topic, n, msg)
        payload: CellHeader | Measurement | JointSample
        if topic == HEADER:
            header = header_from(f)
            if header.log_schema != LOG_SCHEMA:
                raise f.fail("log_schema", f"this twin reads cell log schema {LOG_SCHEMA}")
            payload = header
        elif topic == MEASUREMENT:
            if reflectors is None:
                raise WireError(
                    "before header",
                    f"{where}, message {n}: a measurement before the stream's header (the "
                    "sender sends /cell/header first and again every second)",
                )
            payload = measurement_from(f, reflectors)
            _check_measurement(f, payload)
        else:
            payload = joints_from(f)
            _check_joints(f, payload)
    except CellLogError as e:
        raise WireError("field", str(e)) from None
    return Packet(n, topic, payload, f.doc)


def _check_time(f: Fields, name: str, t: float) -> None:
    if not 0.0 <= t < _MAX_TIME_S:
        raise f.fail(name, f"{t:g} s lies outside [0, {_MAX_TIME_S:g}) s")


def _check_measurement(f: Fields, m: Measurement) -> None:
    _check_time(f, "exposure_time_s", m.exposure_s)
    _check_time(f, "arrival_time_s", m.arrival_s)
    for o in OBJECTS:
        p = m.pose_ps[o]
        if p[0] != p[0]:
            continue
        if max(abs(x) for x in p[:3]) > _MAX_POSITION_M:
            raise f.fail(
                f"objects.{o}.pose.position",
                f"more than {_MAX_POSITION_M:g} m from the sensor: give metres",
            )
        if abs(math.sqrt(sum(x * x for x in p[3:])) - 1.0) > 1e-3:
            raise f.fail(f"objects.{o}.pose.orientation", "not a unit quaternion (x, y, z, w)")


def _check_joints(f: Fields, j: JointSample) -> None:
    _check_time(f, "time_s", j.t_s)
    for name, values in (
        ("leader.crank_encoder_rad", j.q_cranks),
        ("leader.stage_encoder_rad", [j.theta]),
        ("follower.joint_encoder_rad", j.q_arm),
    ):
        if max(abs(x) for x in values) > _MAX_ANGLE_RAD:
            raise f.fail(name, f"beyond {_MAX_ANGLE_RAD:g} rad: give radians")
    for name, values in (
        ("leader.crank_command_rad_s", j.u_cranks),
        ("leader.stage_command_rad_s", [j.u_stage]),
        ("follower.joint_command_rad_s", j.u_arm),
    ):
        if max(abs(x) for x in values) > _MAX_RATE_RAD_S:
            raise f.fail(name, f"beyond {_MAX_RATE_RAD_S:g} rad/s: give radians per second")
