"""A cell to try shadow mode against: a cell log played over the network as the cell would send it.

``fake-cell LOG --to ADDRESS`` sends the log's messages (``twin.shadow.wire``) at the times the
cell sent them: each joint sample at its time, each measurement at its arrival time, the header
first and again every second, all on the log's clock scaled by ``speed``. ``loss`` drops that
share of the messages (never the first header), ``jitter_ms`` delays each by a uniform draw in
[0, jitter] (so that messages can arrive out of order), ``jump_mm`` adds a step to the head's
measured position from ``jump_at_s`` on (to see the residual alarm go off); all draws come from
``seed``. Over TCP the messages are lines on one connection.
"""

from __future__ import annotations

import heapq
import random
import socket
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from twin.logs import CellLog
from twin.logs.messages import joints_at, joints_document, measurement_at, measurement_document
from twin.logs.schema import HEADER, JOINTS, MEASUREMENT
from twin.model.errors import TwinError
from twin.model.ranges import NumberRange
from twin.shadow.feed import Address
from twin.shadow.wire import encode

__all__ = ["FakeCellOptions", "messages", "play", "RANGES"]

RANGES = {
    "speed": NumberRange(0.0, 100.0, "x", lo_open=True),
    "loss": NumberRange(0.0, 0.9),
    "jitter_ms": NumberRange(0.0, 1000.0, "ms"),
    "jump_mm": NumberRange(-1000.0, 1000.0, "mm"),
    "jump_at_s": NumberRange(0.0, 1e6, "s"),
    "seed": NumberRange(0, 2**31 - 1, integer=True),
}
"""Each option's range."""
HEADER_EVERY_S = 1.0
"""The header is sent again this often [s] of the log's clock."""


@dataclass(frozen=True)
class FakeCellOptions:
    """How the log is played."""

    speed: float = 1.0
    """Times real time."""
    loss: float = 0.0
    """Share of messages dropped."""
    jitter_ms: float = 0.0
    """Each message delayed by up to this [ms]."""
    jump_mm: float = 0.0
    """A step added to the head's measured x from ``jump_at_s`` on [mm]."""
    jump_at_s: float = 0.0
    """When the step starts, on the log's clock [s]."""
    seed: int = 0
    """Seed of the loss and jitter draws."""

    def __post_init__(self) -> None:
        for name, r in RANGES.items():
            r.check(f"--{name.replace('_', '-')}", getattr(self, name))


def messages(log: CellLog, o: FakeCellOptions) -> Iterator[tuple[float, bytes]]:
    """(when to send on the log's clock [s], the message) in sending order, before loss."""
    events: list[tuple[float, int, str, int]] = []
    for k in range(log.n_joint_samples):
        events.append((float(log.t_s[k]), 1, JOINTS, k))
    for i in range(len(log.seq)):
        events.append((float(log.arrival_s[i]), 2, MEASUREMENT, i))
    start = min(e[0] for e in events) if events else 0.0
    end = max(e[0] for e in events) if events else 0.0
    t = start
    while t <= end:
        events.append((t, 0, HEADER, 0))
        t += HEADER_EVERY_S
    events.sort()
    header = log.header.document()
    for n, (t, _, topic, i) in enumerate(events):
        if topic == HEADER:
            doc = header
        elif topic == JOINTS:
            doc = joints_document(joints_at(log, i))
        else:
            m = measurement_at(log, i)
            if (
                o.jump_mm
                and m.exposure_s >= o.jump_at_s
                and m.pose_ps["head"][0] == m.pose_ps["head"][0]
            ):
                m.pose_ps["head"][0] += o.jump_mm * 1e-3
            doc = measurement_document(m)
        yield t, encode(n, topic, doc)


def play(
    log: CellLog,
    to: Address,
    o: FakeCellOptions,
    stop: Callable[[], bool] = lambda: False,
    clock: Callable[[], float] = time.monotonic,
) -> dict[str, int]:
    """Send the log to ``to`` in real time (times ``speed``); returns what was sent and dropped."""
    rng = random.Random(o.seed)
    try:
        family = socket.getaddrinfo(to.host, to.port)[0][0]
        kind = socket.SOCK_DGRAM if to.protocol == "udp" else socket.SOCK_STREAM
        s = socket.socket(family, kind)
    except (OSError, socket.gaierror) as e:
        raise TwinError(f"--to {to}: cannot reach it ({e})") from None
    sent = dropped = 0
    first = True
    try:
        if to.protocol == "tcp":
            try:
                s.connect((to.host, to.port))
            except OSError as e:
                raise TwinError(
                    f"--to {to}: cannot connect ({e.strerror}); start the twin first "
                    "(app.py serve --shadow or app.py shadow)"
                ) from None
        t0_wall = clock()
        t0_log: float | None = None
        queue: list[tuple[float, int, bytes]] = []  # (wall time to send, n, message)

        def flush(until: float) -> None:
            nonlocal sent
            while queue and queue[0][0] <= until:
                _, _, data = heapq.heappop(queue)
                try:
                    if to.protocol == "udp":
                        s.sendto(data, (to.host, to.port))
                    else:
                        s.sendall(data + b"\n")
                except OSError as e:
                    if to.protocol == "tcp":
                        raise TwinError(
                            f"--to {to}: the twin closed the stream ({e.strerror})"
                        ) from None
                sent += 1

        for k, (t, data) in enumerate(messages(log, o)):
            if stop():
                break
            if t0_log is None:
                t0_log = t
            due = t0_wall + (t - t0_log) / o.speed
            # What is due before this message's own time goes first (a later message is never
            # due earlier than its own time: the jitter only delays).
            while queue and queue[0][0] <= due:
                wait = queue[0][0] - clock()
                if wait > 0:
                    time.sleep(wait)
                flush(clock())
            if not first and rng.random() < o.loss:
                dropped += 1
                continue
            first = False
            due += rng.uniform(0.0, o.jitter_ms * 1e-3) if o.jitter_ms else 0.0
            heapq.heappush(queue, (due, k, data))
        while queue and not stop():
            wait = queue[0][0] - clock()
            if wait > 0:
                time.sleep(wait)
            flush(clock())
    finally:
        s.close()
    return {"sent": sent, "dropped": dropped}
