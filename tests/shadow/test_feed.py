"""The feed takes a cell's stream over UDP and TCP on 127.0.0.1, counts what was lost,
reordered and repeated, refuses senders not allowed and bad messages by kind, and stays bounded
against a flood."""

from __future__ import annotations

import ipaddress
import socket
import time
from collections.abc import Callable

import pytest

from twin.logs import CellLog
from twin.logs.messages import joints_at, joints_document
from twin.logs.schema import HEADER, JOINTS
from twin.model.errors import TwinError
from twin.shadow.feed import QUEUE, Address, Feed, parse_address, parse_allow
from twin.shadow.wire import MAX_MESSAGE_BYTES, encode


def _until(cond: Callable[[], bool], limit_s: float = 5.0) -> bool:
    end = time.monotonic() + limit_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def _udp(feed: Feed, datagrams: list[bytes]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for d in datagrams:
            s.sendto(d, (feed.address.host, feed.address.port))


def test_addresses_are_read_as_users_write_them() -> None:
    """udp:// and tcp://, a bare HOST:PORT as UDP, IPv6 in brackets; anything else refused."""
    assert parse_address("tcp://127.0.0.1:7400") == Address("tcp", "127.0.0.1", 7400)
    assert parse_address("127.0.0.1:9") == Address("udp", "127.0.0.1", 9)
    assert str(parse_address("udp://[::1]:7400")) == "udp://[::1]:7400"
    for bad in ("7400", "udp://127.0.0.1:70000", "http://x:1", "udp://a b:1"):
        with pytest.raises(TwinError, match="udp://HOST:PORT"):
            parse_address(bad)
    assert parse_allow("10.0.0.0/24, 192.168.1.2")[0] == ipaddress.ip_network("10.0.0.0/24")
    with pytest.raises(TwinError, match="--shadow-allow"):
        parse_allow("nowhere")


def test_udp_stream_health_counts_loss_reordering_and_repeats(hidden_log: CellLog) -> None:
    """Numbers 0..9 sent as 0 1 3 2 2 5..9 (4 lost, 2 late, 2 twice): lost 1, reordered 1,
    repeated 1; the queue holds the nine distinct ones in arrival order."""
    doc = joints_document(joints_at(hidden_log, 0))
    order = [0, 1, 3, 2, 2, 5, 6, 7, 8, 9]
    with Feed(parse_address("udp://127.0.0.1:0")) as feed:
        _udp(feed, [encode(n, JOINTS, doc) for n in order])
        assert _until(lambda: feed.health().received == 9)
        h = feed.health()
        assert (h.lost, h.reordered, h.duplicates) == (1, 1, 1)
        assert [p.n for _, p in feed.take()] == [0, 1, 3, 2, 5, 6, 7, 8, 9]
        assert h.silent_s is not None and h.silent_s < 5


def test_bad_messages_are_counted_by_kind_once_each_and_the_feed_goes_on(
    hidden_log: CellLog,
) -> None:
    """Garbage, an oversized datagram and a foreign version are counted with their first
    example; good messages after them are still taken."""
    doc = joints_document(joints_at(hidden_log, 0))
    with Feed(parse_address("udp://127.0.0.1:0")) as feed:
        bad = [b"\x00garbage"] * 3 + [b"{" * (MAX_MESSAGE_BYTES + 100)]
        bad += [b'{"wire": 9, "n": 1}']
        _udp(feed, [*bad, encode(0, HEADER, hidden_log.header.document()), encode(1, JOINTS, doc)])
        assert _until(lambda: feed.health().received == 2)
        h = feed.health()
        assert h.bad == {"malformed": 3, "oversized": 1, "version": 1}
        assert "not UTF-8 JSON" in h.examples["malformed"]
        assert any("3 messages that are not JSON" in line for line in h.lines())
        assert feed.reflectors == hidden_log.header.reflectors


def test_a_sender_not_allowed_is_refused_and_counted(hidden_log: CellLog) -> None:
    """With only 10.9.9.9 allowed, 127.0.0.1's messages are refused as 'sender'."""
    doc = joints_document(joints_at(hidden_log, 0))
    with Feed(parse_address("udp://127.0.0.1:0"), parse_allow("10.9.9.9")) as feed:
        _udp(feed, [encode(0, JOINTS, doc)] * 3)
        assert _until(lambda: feed.health().bad.get("sender", 0) == 3)
        assert feed.health().received == 0 and feed.take() == []


def test_tcp_lines_are_messages_and_an_endless_line_is_cut(hidden_log: CellLog) -> None:
    """Over TCP each line is a message; a line past the size limit is counted and skipped to
    its newline, and the lines after it are taken."""
    doc = joints_document(joints_at(hidden_log, 0))
    with Feed(parse_address("tcp://127.0.0.1:0")) as feed:
        with socket.create_connection((feed.address.host, feed.address.port)) as s:
            s.sendall(encode(0, JOINTS, doc) + b"\n")
            s.sendall(b"x" * (3 * MAX_MESSAGE_BYTES) + b"\n")
            s.sendall(encode(1, JOINTS, doc) + b"\n" + encode(2, JOINTS, doc)[:40])
            s.sendall(encode(2, JOINTS, doc)[40:] + b"\n")
            assert _until(lambda: feed.health().received == 3)
        assert feed.health().bad == {"oversized": 1}


def test_a_flood_keeps_the_queue_bounded(hidden_log: CellLog) -> None:
    """More messages than the queue holds, with no one taking them: the oldest are dropped
    and counted as a flood; the queue never grows past its bound."""
    doc = joints_document(joints_at(hidden_log, 0))
    data = [encode(n, JOINTS, doc) for n in range(QUEUE + 500)]
    with Feed(parse_address("udp://127.0.0.1:0")) as feed:
        for i in range(0, len(data), 100):
            _udp(feed, data[i : i + 100])
            # The kernel's buffer is not what this test measures: 500 at a time overflowed it
            # on a loaded machine (fewer than QUEUE + 400 arrived).
            time.sleep(0.01)
        assert _until(
            lambda: feed.health().received + sum(feed.health().bad.values()) >= QUEUE + 400
        )
        h = feed.health()
        assert h.queued <= QUEUE
        assert h.bad.get("flood", 0) >= 1
