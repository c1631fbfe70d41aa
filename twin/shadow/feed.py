"""The shadow feed: a cell's stream taken off the network, checked, counted, and queued.

``Feed`` binds where the user says (``udp://HOST:PORT`` or ``tcp://HOST:PORT``; 127.0.0.1 unless
told otherwise), takes messages only from the senders allowed (loopback unless told otherwise),
and in its own thread parses each message (``twin.shadow.wire``) and queues the good ones for the
twin. It never blocks on a slow or silent sender (a socket timeout of 0.1 s), and keeps its memory
bounded against one that floods: at most ``MAX_RATE`` messages a second are parsed (the rest are
read and dropped), at most ``QUEUE`` wait for the twin (the oldest are dropped first), and each
TCP line is at most the wire's limit. Every bad message is counted by kind, with the first of its
kind kept as its example: reported once per kind, never raised.

``StreamHealth`` is what the page and the summary show of the stream: its rate, what was lost,
reordered, repeated or late (by the stream numbers), the latency from exposure to arrival that
the cell's own clocks say, and the counts of bad messages.
"""

from __future__ import annotations

import collections
import ipaddress
import re
import selectors
import socket
import statistics
import threading
import time
from collections.abc import Sequence
from typing import NamedTuple

from twin.logs.schema import HEADER, JOINTS, MEASUREMENT
from twin.model.errors import TwinError
from twin.shadow.wire import KINDS, MAX_MESSAGE_BYTES, Packet, WireError, parse

__all__ = [
    "Address",
    "parse_address",
    "parse_allow",
    "Feed",
    "StreamHealth",
    "DEFAULT_ADDRESS",
    "QUEUE",
    "MAX_RATE",
]

DEFAULT_ADDRESS = "udp://127.0.0.1:7400"
"""Where the feed listens unless told."""
QUEUE = 4096
"""Messages waiting for the twin at most (about a minute of a cell at its own rate)."""
MAX_RATE = 5000
"""Messages parsed a second at most (15 times a cell's rate); the rest are dropped unparsed."""
MAX_CONNECTIONS = 4
"""TCP senders at once."""
_RECENT = 4096
"""Stream numbers remembered to tell a repeat from a late arrival."""

Network = ipaddress.IPv4Network | ipaddress.IPv6Network
LOOPBACK: tuple[Network, ...] = (
    ipaddress.ip_network("127.0.0.0/8"),
    ipaddress.ip_network("::1/128"),
)


class Address(NamedTuple):
    """Where the feed listens."""

    protocol: str
    """'udp' or 'tcp'."""
    host: str
    """An IP address (a name is resolved when bound)."""
    port: int
    """0 to 65535 (0: any free port)."""

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.protocol}://{host}:{self.port}"


_ADDRESS = re.compile(r"^(?:(udp|tcp)://)?(\[[0-9a-fA-F:.]+\]|[^:/\[\]\s]+):(\d{1,5})$")


def parse_address(text: str) -> Address:
    """``udp://HOST:PORT``, ``tcp://HOST:PORT`` or ``HOST:PORT`` (UDP); IPv6 in brackets."""
    m = _ADDRESS.match(text.strip())
    if m is None or int(m.group(3)) > 65535:
        raise TwinError(
            f"--shadow {text[:80]!r}: not an address; give udp://HOST:PORT or tcp://HOST:PORT "
            f"(port 0 to 65535), e.g. {DEFAULT_ADDRESS}"
        )
    host = m.group(2).strip("[]")
    return Address(m.group(1) or "udp", host, int(m.group(3)))


def parse_allow(text: str | None) -> tuple[Network, ...]:
    """The senders allowed: loopback (None), or addresses and networks, comma-separated."""
    if not text:
        return LOOPBACK
    out: list[Network] = []
    for part in text.split(","):
        try:
            out.append(ipaddress.ip_network(part.strip(), strict=False))
        except ValueError:
            raise TwinError(
                f"--shadow-allow {part.strip()[:60]!r}: not an IP address or network; give e.g. "
                "192.168.1.20 or 192.168.1.0/24 (comma-separated)"
            ) from None
    return tuple(out)


class StreamHealth(NamedTuple):
    """The stream as the feed saw it."""

    received: int
    """Good messages."""
    rate_hz: float
    """Good messages in the last second [1/s]."""
    lost: int
    """Stream numbers never received (so far)."""
    reordered: int
    """Messages that came after a later one (late, but taken)."""
    duplicates: int
    """Messages that came twice (the repeat dropped)."""
    latency_ms: float | None
    """Median exposure-to-arrival latency of the last measurements, by the cell's clocks [ms]."""
    latency_last_ms: float | None
    """The last measurement's [ms]."""
    silent_s: float | None
    """Time since the last good message [s] (None: none yet)."""
    bad: dict[str, int]
    """Bad messages by kind (``KINDS``)."""
    examples: dict[str, str]
    """The first bad message of each kind, as its message."""
    queued: int
    """Messages waiting for the twin."""
    address: str
    """Where the feed listens."""
    cell_time_s: float | None = None
    """The latest time the cell's messages have told, received (queued or taken) [s]."""

    def lines(self) -> list[str]:
        """The health in words (the page's and the log's)."""
        lat = "-" if self.latency_ms is None else f"{self.latency_ms:.0f} ms"
        silent = "no message yet" if self.silent_s is None else f"last {self.silent_s:.1f} s ago"
        out = [
            f"{self.address}: {self.received:,} messages, {self.rate_hz:.0f}/s, {silent}",
            f"lost {self.lost:,}, reordered {self.reordered:,}, repeated {self.duplicates:,}; "
            f"latency exposure to arrival {lat}",
        ]
        for k, n in self.bad.items():
            out.append(f"{n:,} {KINDS[k]} (first: {self.examples[k][:160]})")
        return out

    def document(self) -> dict[str, object]:
        """summary.json's ``stream`` block."""
        return {
            "address": self.address,
            "received": self.received,
            "lost": self.lost,
            "reordered": self.reordered,
            "duplicates": self.duplicates,
            "latency_ms": self.latency_ms,
            "bad": dict(self.bad),
            "examples": dict(self.examples),
        }


class Feed:
    """A listener in its own thread; ``take`` hands the queued packets to the twin."""

    def __init__(self, address: Address, allow: Sequence[Network] = LOOPBACK) -> None:
        self.allow = tuple(allow)
        self._lock = threading.Lock()
        self._queue: collections.deque[tuple[float, Packet]] = collections.deque()
        self._bad: collections.Counter[str] = collections.Counter()
        self._examples: dict[str, str] = {}
        self._arrivals: collections.deque[float] = collections.deque()
        self._latency: collections.deque[float] = collections.deque(maxlen=100)
        self._recent: set[int] = set()
        self._recent_order: collections.deque[int] = collections.deque()
        self._highest: int | None = None
        self._received = self._lost = self._reordered = self._duplicates = 0
        self._last_good: float | None = None
        self._cell_time: float | None = None
        self._header_doc: object = None
        self._rate_window: collections.deque[float] = collections.deque()
        self.reflectors: dict[str, int] | None = None
        self._stop = threading.Event()
        self._sock = self._bind(address)
        host, port = self._sock.getsockname()[:2]
        self.address = Address(address.protocol, host, port)
        self._conns: dict[socket.socket, tuple[str, bytearray, bool]] = {}
        self._thread = threading.Thread(target=self._run, name="shadow feed", daemon=True)
        self._thread.start()

    @staticmethod
    def _bind(a: Address) -> socket.socket:
        try:
            infos = socket.getaddrinfo(
                a.host,
                a.port,
                type=socket.SOCK_DGRAM if a.protocol == "udp" else socket.SOCK_STREAM,
            )
        except socket.gaierror as e:
            raise TwinError(f"--shadow {a}: cannot resolve {a.host!r} ({e.strerror})") from None
        family, kind, _, _, sockaddr = infos[0]
        s = socket.socket(family, kind)
        try:
            if a.protocol == "tcp":
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            else:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            s.bind(sockaddr)
            if a.protocol == "tcp":
                s.listen(MAX_CONNECTIONS)
        except OSError as e:
            s.close()
            raise TwinError(
                f"--shadow {a}: cannot listen there ({e.strerror}); give a free port on an "
                "address of this machine"
            ) from None
        s.setblocking(False)
        return s

    # -- the thread ------------------------------------------------------------------------------

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._sock, selectors.EVENT_READ)
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(timeout=0.1):
                    s = key.fileobj
                    assert isinstance(s, socket.socket)
                    if s is self._sock and self.address.protocol == "udp":
                        self._datagrams()
                    elif s is self._sock:
                        self._accept(sel)
                    else:
                        self._read(sel, s)
        finally:
            sel.close()
            for c in list(self._conns):
                c.close()
            self._sock.close()

    def _allowed(self, host: str) -> bool:
        try:
            ip = ipaddress.ip_address(host.split("%")[0])
        except ValueError:
            return False
        if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
            ip = ip.ipv4_mapped
        return any(ip in net for net in self.allow)

    def _datagrams(self) -> None:
        for _ in range(256):  # then look at the stop flag again
            try:
                data, peer = self._sock.recvfrom(MAX_MESSAGE_BYTES + 1)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self._message(data, peer[0])

    def _accept(self, sel: selectors.BaseSelector) -> None:
        try:
            c, peer = self._sock.accept()
        except OSError:
            return
        if not self._allowed(peer[0]):
            self._count("sender", f"a TCP sender at {peer[0]} is not allowed (--shadow-allow)")
            c.close()
            return
        if len(self._conns) >= MAX_CONNECTIONS:
            self._count("sender", f"a TCP sender at {peer[0]} over {MAX_CONNECTIONS} at once")
            c.close()
            return
        c.setblocking(False)
        self._conns[c] = (peer[0], bytearray(), False)
        sel.register(c, selectors.EVENT_READ)

    def _read(self, sel: selectors.BaseSelector, c: socket.socket) -> None:
        host, buf, skipping = self._conns[c]
        try:
            data = c.recv(1 << 16)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            sel.unregister(c)
            c.close()
            del self._conns[c]
            return
        buf += data
        while True:
            i = buf.find(b"\n")
            if i < 0:
                break
            line = bytes(buf[:i])
            del buf[: i + 1]
            if skipping:  # the end of an oversized line
                skipping = False
                continue
            if line.strip():
                self._message(line, host)
        if len(buf) > MAX_MESSAGE_BYTES:
            self._count(
                "oversized",
                f"shadow stream from {host}: a line over {MAX_MESSAGE_BYTES:,} bytes without its "
                "newline",
            )
            buf.clear()
            skipping = True
        self._conns[c] = (host, buf, skipping)

    def _count(self, kind: str, example: str) -> None:
        with self._lock:
            self._bad[kind] += 1
            self._examples.setdefault(kind, example)

    def _message(self, data: bytes, host: str) -> None:
        now = time.monotonic()
        if not self._allowed(host):
            self._count("sender", f"a sender at {host} is not allowed (--shadow-allow)")
            return
        w = self._rate_window
        w.append(now)
        while w and w[0] < now - 1.0:
            w.popleft()
        if len(w) > MAX_RATE:
            self._count("flood", f"more than {MAX_RATE:,} messages a second from {host}")
            return
        try:
            p = parse(data, host, self.reflectors)
        except WireError as e:
            self._count(e.kind, str(e))
            return
        if p.topic == HEADER:
            self.reflectors = dict(p.payload.reflectors)  # type: ignore[union-attr]
        self._sequence(p, now)

    def _sequence(self, p: Packet, now: float) -> None:
        with self._lock:
            if p.n in self._recent:
                self._duplicates += 1
                return
            self._recent.add(p.n)
            self._recent_order.append(p.n)
            if len(self._recent_order) > _RECENT:
                self._recent.discard(self._recent_order.popleft())
            if self._highest is None:
                self._highest = p.n
            elif p.n > self._highest:
                self._lost += p.n - self._highest - 1
                self._highest = p.n
            else:  # a late one: counted lost when its gap showed
                self._reordered += 1
                self._lost = max(0, self._lost - 1)
            self._received += 1
            self._last_good = now
            self._arrivals.append(now)
            while self._arrivals and self._arrivals[0] < now - 1.0:
                self._arrivals.popleft()
            t_cell = None
            if p.topic == MEASUREMENT:
                m = p.payload
                self._latency.append((m.arrival_s - m.exposure_s) * 1e3)  # type: ignore[union-attr]
                t_cell = m.exposure_s  # type: ignore[union-attr]
            elif p.topic == JOINTS:
                t_cell = p.payload.t_s  # type: ignore[union-attr]
            elif self._header_doc != p.doc:  # another course: its clock starts again
                self._header_doc = p.doc
                self._cell_time = None
            if t_cell is not None:
                self._cell_time = (
                    t_cell if self._cell_time is None else max(self._cell_time, t_cell)
                )
            if len(self._queue) >= QUEUE:
                self._queue.popleft()
                self._bad["flood"] += 1
                self._examples.setdefault(
                    "flood", f"more than {QUEUE:,} messages waited for the twin: the oldest dropped"
                )
            self._queue.append((now, p))

    # -- the twin's side -------------------------------------------------------------------------

    def take(self, most: int = 1 << 30) -> list[tuple[float, Packet]]:
        """The queued packets (with when each arrived, on ``time.monotonic``), oldest first."""
        with self._lock:
            n = min(most, len(self._queue))
            return [self._queue.popleft() for _ in range(n)]

    def health(self) -> StreamHealth:
        now = time.monotonic()
        with self._lock:
            while self._arrivals and self._arrivals[0] < now - 1.0:
                self._arrivals.popleft()
            lat = list(self._latency)
            return StreamHealth(
                received=self._received,
                rate_hz=float(len(self._arrivals)),
                lost=self._lost,
                reordered=self._reordered,
                duplicates=self._duplicates,
                latency_ms=statistics.median(lat) if lat else None,
                latency_last_ms=lat[-1] if lat else None,
                silent_s=None if self._last_good is None else now - self._last_good,
                bad=dict(self._bad),
                examples=dict(self._examples),
                queued=len(self._queue),
                address=str(self.address),
                cell_time_s=self._cell_time,
            )

    def stop(self) -> None:
        """Stop listening (the thread ends within 0.1 s) and close the socket."""
        self._stop.set()
        self._thread.join(2.0)

    def __enter__(self) -> Feed:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
