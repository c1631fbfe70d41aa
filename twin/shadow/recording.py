"""A shadow session recorded: the cell's stream as a cell log, with the twin's residuals and the
alarms beside it, so that a session can be replayed and identified later like any log.

The file is an MCAP cell log (twin.logs.schema): the stream's header, each joint sample the twin
took and each measurement it received, in order (a message that came after a later one is left
out, as the twin left it), plus two topics of its own: ``/shadow/residual`` (per compared
measurement: recorded minus twin pose of each object in F_ps, and the relative error as measured)
and ``/shadow/alarm`` (each alarm raised or cleared). Chunks are flushed every second, so a
session that is killed leaves its file readable to its last second.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from twin.logs import OBJECTS, CellHeader
from twin.logs.mcap_file import McapFile
from twin.logs.messages import Measurement
from twin.logs.schema import HEADER, JOINTS, MEASUREMENT, TOPICS

__all__ = ["ShadowRecording", "RESIDUAL", "ALARM", "SHADOW_TOPICS"]

RESIDUAL = "/shadow/residual"
ALARM = "/shadow/alarm"

_SIX = {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 6, "maxItems": 6}
SHADOW_TOPICS: dict[str, dict[str, Any]] = {
    RESIDUAL: {
        "title": "afp_twin.ShadowResidual",
        "description": "One measurement compared with the twin: recorded minus twin.",
        "type": "object",
        "properties": {
            "time_s": {"type": "number", "description": "the measurement's exposure [s]"},
            "platform_mm_deg": {**_SIX, "description": "x, y, z [mm], gamma, beta, alpha [deg]"},
            "head_mm_deg": {**_SIX, "description": "x, y, z [mm], gamma, beta, alpha [deg]"},
            "relative_error_mm_deg": {
                **_SIX,
                "description": "desired minus measured relative pose [mm, deg]",
            },
        },
        "required": ["time_s", "platform_mm_deg", "head_mm_deg", "relative_error_mm_deg"],
    },
    ALARM: {
        "title": "afp_twin.ShadowAlarm",
        "description": "An alarm raised or cleared.",
        "type": "object",
        "properties": {
            "kind": {"enum": ["residual", "hidden", "silent", "latency"]},
            "raised": {"type": "boolean"},
            "cell_time_s": {"type": ["number", "null"]},
            "value": {"type": "number"},
            "limit": {"type": "number"},
            "unit": {"type": "string"},
            "what": {"type": "string"},
        },
        "required": ["kind", "raised", "cell_time_s", "value", "limit", "unit", "what"],
    },
}


def _ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


def _values(v: NDArray[np.float64]) -> list[float | None]:
    return [float(x) if math.isfinite(x) else None for x in v]


class ShadowRecording:
    """The session's MCAP file, written as the twin takes the stream."""

    def __init__(self, out: Path | IO[bytes]) -> None:
        self._file = open(out, "wb") if isinstance(out, Path) else out  # noqa: SIM115 - closed in close()
        self._owns = isinstance(out, Path)
        self._w: McapFile | None = None
        self._channels: dict[str, int] = {}
        self._last_exposure = -math.inf
        self._last_flush = time.monotonic()
        self._t = 0.0
        self.ended: str | None = None
        """Why the recording stopped before the session (another header came), or None."""
        self.messages = 0

    def header(self, h: CellHeader, doc: dict[str, Any]) -> None:
        """The stream's header: the file starts (a second, different header ends it)."""
        if self._w is not None:
            if self.ended is None:
                self.ended = (
                    "the cell's stream changed its header (another course): the recording holds "
                    "the first course only"
                )
                self.close()
            return
        if self.ended is not None:
            return
        w = McapFile(self._file, "zstd")
        w.start(profile="", library="afp-twin shadow")
        for topic in (HEADER, MEASUREMENT, JOINTS):
            s = TOPICS[topic]
            sid = w.register_schema(s["title"], "jsonschema", json.dumps(s).encode())
            self._channels[topic] = w.register_channel(topic, "json", sid)
        for topic, s in SHADOW_TOPICS.items():
            sid = w.register_schema(s["title"], "jsonschema", json.dumps(s).encode())
            self._channels[topic] = w.register_channel(topic, "json", sid)
        self._w = w
        self._put(HEADER, 0.0, doc)
        _ = h

    def _put(self, topic: str, t: float, doc: dict[str, Any]) -> None:
        if self._w is None or self.ended is not None:
            return
        ns = _ns(t)
        self._w.add_message(
            self._channels[topic], ns, json.dumps(doc, separators=(",", ":")).encode(), ns
        )
        self.messages += 1
        now = time.monotonic()
        if now - self._last_flush > 1.0:
            self._w.flush()
            self._last_flush = now

    def joints(self, t: float, doc: dict[str, Any]) -> None:
        self._t = t
        self._put(JOINTS, t, doc)

    def measurement(self, m: Measurement, doc: dict[str, Any]) -> None:
        if m.exposure_s <= self._last_exposure:
            return  # after a later one: a log's measurements go forward in time
        self._last_exposure = m.exposure_s
        self._put(MEASUREMENT, m.arrival_s, doc)

    def residual(
        self, t: float, row: dict[str, NDArray[np.float64]], rel: NDArray[np.float64]
    ) -> None:
        self._put(
            RESIDUAL,
            t,
            {
                "time_s": t,
                **{f"{o}_mm_deg": _values(row[o]) for o in OBJECTS},
                "relative_error_mm_deg": _values(rel),
            },
        )

    def alarm(self, a: Any) -> None:
        self._put(ALARM, a.cell_time_s if a.cell_time_s is not None else self._t, a.document())

    def close(self) -> None:
        """Write the summary and footer (the file is complete) and close it (once)."""
        if self._w is not None:
            self._w.finish()
            self._w = None
        if self._owns and not self._file.closed:
            self._file.close()
