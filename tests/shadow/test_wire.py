"""Every message a cell sends survives the wire unchanged, and every kind of bad message is
refused as its kind with a message that says where and what to fix."""

from __future__ import annotations

import json

import pytest

from twin.logs import CellLog
from twin.logs.messages import joints_at, joints_document, measurement_at, measurement_document
from twin.logs.schema import HEADER, JOINTS, MEASUREMENT
from twin.shadow.fake_cell import FakeCellOptions, messages
from twin.shadow.wire import MAX_MESSAGE_BYTES, WireError, encode, parse


def test_a_logs_messages_round_trip(hidden_log: CellLog) -> None:
    """Header, joint samples and measurements parse back to what the log holds."""
    refl = hidden_log.header.reflectors
    h = parse(encode(0, HEADER, hidden_log.header.document()), "x", None)
    assert h.payload == hidden_log.header
    j = parse(encode(1, JOINTS, joints_document(joints_at(hidden_log, 5))), "x", refl)
    assert j.payload == joints_at(hidden_log, 5)
    m = measurement_at(hidden_log, 7)
    got = parse(encode(2, MEASUREMENT, measurement_document(m)), "x", refl).payload
    assert got.seq == m.seq and got.seen == m.seen
    assert json.dumps(got.pose_ps) == json.dumps(m.pose_ps)


def test_the_fake_cell_sends_the_header_first_and_every_second(hidden_log: CellLog) -> None:
    """Stream numbers count up from 0; headers start the stream and recur each second."""
    sent = list(messages(hidden_log, FakeCellOptions()))
    docs = [json.loads(d) for _, d in sent]
    assert [d["n"] for d in docs] == list(range(len(docs)))
    assert docs[0]["topic"] == HEADER
    heads = [t for (t, _), d in zip(sent, docs, strict=True) if d["topic"] == HEADER]
    span = hidden_log.t_s[-1] - hidden_log.t_s[0]
    assert len(heads) >= int(span)
    assert all(b - a == pytest.approx(1.0) for a, b in zip(heads, heads[1:], strict=False))


def _kind(data: bytes, refl: dict[str, int] | None = None) -> tuple[str, str]:
    with pytest.raises(WireError) as e:
        parse(data, "10.1.2.3", refl)
    return e.value.kind, str(e.value)


def test_each_kind_of_bad_message_is_named(hidden_log: CellLog) -> None:
    """Oversized, not JSON, other version, other topic, bad field, out of range, too early."""
    refl = hidden_log.header.reflectors
    ok = joints_document(joints_at(hidden_log, 0))
    assert _kind(b"x" * (MAX_MESSAGE_BYTES + 1))[0] == "oversized"
    assert _kind(b"{not json")[0] == "malformed"
    assert _kind(b"[" * 5000 + b"]" * 5000)[0] == "malformed"
    assert _kind(b"\xff\xfe")[0] == "malformed"
    kind, text = _kind(json.dumps({"wire": 2, "n": 0, "topic": JOINTS, "msg": ok}).encode())
    assert kind == "version" and "version 1" in text and "10.1.2.3" in text
    assert _kind(encode(0, "/cell/other", ok))[0] == "topic"
    assert (
        _kind(json.dumps({"wire": 1, "n": -1, "topic": JOINTS, "msg": ok}).encode())[0] == "field"
    )
    bad = json.loads(json.dumps(ok))
    bad["follower"]["joint_encoder_rad"] = [0.0] * 5
    kind, text = _kind(encode(4, JOINTS, bad))
    assert kind == "field" and "follower" in text and "joint_encoder_rad" in text
    bad = json.loads(json.dumps(ok))
    bad["leader"]["crank_encoder_rad"][2] = 1000.0  # degrees, not radians
    kind, text = _kind(encode(5, JOINTS, bad))
    assert kind == "field" and "radians" in text
    m = measurement_document(measurement_at(hidden_log, 0))
    assert _kind(encode(6, MEASUREMENT, m), None)[0] == "before header"
    m["objects"]["head"]["pose"]["position"]["x"] = 1500.0  # millimetres
    kind, text = _kind(encode(7, MEASUREMENT, m), refl)
    assert kind == "field" and "metres" in text
