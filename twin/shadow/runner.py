"""A shadow session: the feed and the twin that follows it, in one thread that owns the plant.

``ShadowSession`` starts the ``Feed`` on its address and a thread that, every few milliseconds,
hands the feed's packets to the ``ShadowTwin``, judges the stream's silence, and publishes a
``ShadowSnapshot`` (at most ``PUBLISH_HZ`` a second) to whoever shows it. The page and the
command line talk to it only by ``post`` (new alarm limits, a recording started or stopped),
never by touching the twin: the thread applies what is posted between packets.
"""

from __future__ import annotations

import contextlib
import io
import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin.logs.reader import MAX_LOG_BYTES
from twin.run.bug_log import log_bug
from twin.shadow.alarms import Alarm, AlarmLimits
from twin.shadow.feed import Address, Feed, Network
from twin.shadow.recording import ShadowRecording
from twin.shadow.tracker import ShadowSnapshot, ShadowTwin

__all__ = ["ShadowSession", "ShadowConfig", "PUBLISH_HZ"]

PUBLISH_HZ = 20.0
"""Snapshots published a second at most."""
_BATCH = 64
"""Packets taken between two looks at the clock."""


@dataclass(frozen=True)
class ShadowConfig:
    """What a shadow session listens to and compares with."""

    address: Address
    """Where the feed listens."""
    allow: tuple[Network, ...]
    """The senders allowed."""
    values: Mapping[str, Any]
    """The scenario file's values of the cell to compare with ({}: the nominal cell)."""
    limits: AlarmLimits
    """The alarms' limits."""
    source: str = "the nominal cell"
    """What the cell compared with is (for the page and the log)."""


class ShadowSession:
    """A running shadow session (``stop`` ends it)."""

    def __init__(
        self,
        config: ShadowConfig,
        on_snapshot: Callable[[ShadowSnapshot], None] = lambda s: None,
        on_alarm: Callable[[Alarm], None] = lambda a: None,
        record: Path | None = None,
    ) -> None:
        self.config = config
        self.feed = Feed(config.address, config.allow)
        self._on_snapshot = on_snapshot
        self._on_alarm = on_alarm
        self._posts: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._stop = threading.Event()
        self._recording: ShadowRecording | None = None
        self._buffer: io.BytesIO | None = None
        self.recorded: bytes | None = None
        """The last recording made on the page, once stopped (for its download)."""
        self.latest: ShadowSnapshot | None = None
        self.twin = ShadowTwin(config.values, config.limits, on_alarm=self._alarm)
        if record is not None:
            self._recording = ShadowRecording(record)
            self.twin.recorder = self._recording
        self._done = threading.Event()
        self._bugs: set[str] = set()
        self.error: str | None = None
        self._thread = threading.Thread(target=self._loop, name="shadow twin", daemon=True)
        self._thread.start()

    def _alarm(self, a: Alarm) -> None:
        try:
            self._on_alarm(a)
        except Exception as e:  # a display's failure must not stop the twin: said once
            self._display_bug("alarm display", e)

    def _display_bug(self, what: str, e: Exception) -> None:
        key = f"{what}: {type(e).__name__}"
        if key not in self._bugs:
            self._bugs.add(key)
            log_bug(f"shadow {what}", e)

    def post(self, what: str, arg: Any = None) -> None:
        """'limits' (AlarmLimits), 'record' (start a recording kept in memory), 'stop recording'."""
        self._posts.put((what, arg))

    def _apply(self) -> None:
        while True:
            try:
                what, arg = self._posts.get_nowait()
            except queue.Empty:
                return
            if what == "limits":
                self.twin.set_limits(arg)
            elif what == "record" and self._recording is None:
                self._buffer = io.BytesIO()
                self._recording = ShadowRecording(self._buffer)
                self.twin.recorder = self._recording
                if self.twin.header is not None and self.twin.header_doc is not None:
                    self._recording.header(self.twin.header, self.twin.header_doc)
            elif what == "stop recording":
                self._end_recording()

    def _end_recording(self) -> None:
        rec = self._recording
        if rec is None:
            return
        self.twin.recorder = None
        self._recording = None
        rec.close()
        if self._buffer is not None:
            data = self._buffer.getvalue()
            self.recorded = data if len(data) <= MAX_LOG_BYTES else None
            self._buffer = None

    @property
    def recording(self) -> bool:
        return self._recording is not None

    def _loop(self) -> None:
        last_pub = 0.0
        try:
            while not self._stop.is_set():
                self._apply()
                packets = self.feed.take(_BATCH)
                if packets:
                    self.twin.take(packets)
                now = time.monotonic()
                if now - last_pub >= 1.0 / PUBLISH_HZ:
                    health = self.feed.health()
                    self.twin.tick(health)
                    self.latest = snap = self.twin.snapshot(health)
                    try:
                        self._on_snapshot(snap)
                    except Exception as e:  # nor here
                        self._display_bug("snapshot display", e)
                    last_pub = now
                if not packets:
                    time.sleep(0.005)
        except Exception as e:  # a bug of ours: say so and keep the server up
            self.error = f"{type(e).__name__}: {e}"
            log_bug("shadow twin", e)
            with contextlib.suppress(Exception):  # the page learns that the twin stopped
                snap = self.twin.snapshot(self.feed.health())
                self.latest = snap = snap._replace(
                    status=f"the shadow twin stopped (a bug, in the server's log): {self.error}"
                )
                self._on_snapshot(snap)
        finally:
            self._end_recording()
            self.twin.close()
            self._done.set()

    def summary(self) -> dict[str, Any]:
        """summary.json of the session (call after ``stop``)."""
        out = self.twin.summary(self.feed.health())
        out["compared_with"] = self.config.source
        if self.error is not None:
            out["error"] = self.error
        return out

    def stop(self) -> None:
        """End the session: the twin's thread and the feed stop, a recording is completed."""
        self._stop.set()
        self._done.wait(10.0)
        self.feed.stop()
