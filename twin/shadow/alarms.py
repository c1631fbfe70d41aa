"""When the twin and the cell it shadows part, and when the cell's stream goes wrong: alarms.

Four conditions, each with a limit the user sets (``AlarmLimits``; every limit has its range):

* ``residual``: the head's position residual (recorded minus the twin's, in F_ps) beyond
  ``residual_mm``, checked on every measurement (the default: six times the identified noise when
  the twin is given an identification, else 1.5 mm, about six times the twin's own noise);
* ``hidden``: a reflector seen before and not seen since for longer than ``hidden_s`` (reflectors
  turn away from the bar as the head turns: on the twin's default course some are hidden for up
  to 8 s, hence the default of 10 s; one never seen faces away and raises nothing);
* ``silent``: no message from the cell for longer than ``silent_s``;
* ``latency``: a measurement's latency from exposure to arrival above the running method's
  latency margin (the delay stability check's), or above ``latency_ms`` when one is given.

An alarm is raised when its condition starts and cleared when it ends (an event each, with the
cell's time where there is one, the value and its unit); ``Alarms`` keeps the events (the last
``KEEP``) and which alarms stand now.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

from twin.model.errors import ScenarioError
from twin.model.ranges import NumberRange

__all__ = ["AlarmLimits", "Alarm", "Alarms", "limit_range", "KINDS", "DEFAULT_RESIDUAL_MM"]

DEFAULT_RESIDUAL_MM = 1.5
"""The residual limit without an identification [mm]."""
NOISE_FACTOR = 6.0
"""The residual limit from an identification: this many times its head position residual (RMS)."""
KEEP = 500
"""Alarm events kept."""
KINDS = {
    "residual": "the twin and the cell part",
    "hidden": "a reflector hidden",
    "silent": "the cell is silent",
    "latency": "measurement latency above the margin",
}


def _r(default: float | None, lo: float, hi: float, unit: str, text: str) -> Any:
    return field(default=default, metadata={"range": NumberRange(lo, hi, unit), "text": text})


@dataclass(frozen=True)
class AlarmLimits:
    """What raises an alarm."""

    residual_mm: float = _r(
        DEFAULT_RESIDUAL_MM, 0.01, 1000.0, "mm", "Alarm when the head's residual passes"
    )
    """The head's position residual beyond which the twin and the cell part [mm]."""
    hidden_s: float = _r(10.0, 0.03, 3600.0, "s", "Alarm when a reflector is hidden for")
    """A reflector hidden longer than this [s]."""
    silent_s: float = _r(1.0, 0.1, 60.0, "s", "Alarm when the cell is silent for")
    """No message for longer than this [s]."""
    latency_ms: float | None = _r(None, 1.0, 10000.0, "ms", "Alarm when latency passes")
    """Exposure-to-arrival latency beyond this [ms] (None: the running method's margin)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None:
                limit_range(f.name).check(f.name, v)

    @staticmethod
    def from_noise(head_position_mm: float, **given: Any) -> AlarmLimits:
        """Limits whose residual limit is ``NOISE_FACTOR`` times an identified noise [mm]."""
        if not math.isfinite(head_position_mm) or head_position_mm <= 0:
            raise ScenarioError("residual_mm", "the identified noise is not a positive number")
        limit = max(0.1, math.ceil(NOISE_FACTOR * head_position_mm * 10) / 10)
        return AlarmLimits(**{"residual_mm": limit, **given})


def limit_range(name: str) -> NumberRange:
    """The range of a limit of ``AlarmLimits``."""
    for f in fields(AlarmLimits):
        if f.name == name:
            r = f.metadata["range"]
            assert isinstance(r, NumberRange)
            return r
    raise KeyError(name)


class Alarm(NamedTuple):
    """An alarm raised or cleared."""

    kind: str
    """A key of ``KINDS``."""
    raised: bool
    """Raised (True) or cleared (False)."""
    cell_time_s: float | None
    """On the cell's clock [s] (None: the stream's silence has no cell time)."""
    value: float
    """What passed the limit, in ``unit`` (the largest while it stood, when cleared)."""
    limit: float
    """The limit, in ``unit``."""
    unit: str
    """'mm', 's' or 'ms'."""
    what: str
    """Which reflector, for ``hidden`` ('' otherwise)."""

    def text(self) -> str:
        t = "" if self.cell_time_s is None else f" at t = {self.cell_time_s:.2f} s"
        who = f" ({self.what})" if self.what else ""
        if self.raised:
            return (
                f"ALARM {KINDS[self.kind]}{who}{t}: {self.value:.3g} {self.unit} "
                f"(limit {self.limit:.3g} {self.unit})"
            )
        return f"cleared: {KINDS[self.kind]}{who}{t} (at most {self.value:.3g} {self.unit})"

    def document(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "raised": self.raised,
            "cell_time_s": self.cell_time_s,
            "value": self.value,
            "limit": self.limit,
            "unit": self.unit,
            "what": self.what,
        }


class Alarms:
    """Which alarms stand, and the events so far."""

    def __init__(self, limits: AlarmLimits, latency_margin_ms: float | None) -> None:
        self.limits = limits
        self.latency_margin_ms = latency_margin_ms
        self.events: list[Alarm] = []
        self.raised_total = 0
        self._standing: dict[tuple[str, str], tuple[float, float]] = {}  # -> (limit, worst)
        self.new: list[Alarm] = []
        """Events since the owner last took them (``take_new``)."""

    @property
    def latency_limit_ms(self) -> float | None:
        if self.limits.latency_ms is not None:
            return self.limits.latency_ms
        return self.latency_margin_ms

    def standing(self) -> list[tuple[str, str]]:
        return list(self._standing)

    def _set(
        self, kind: str, what: str, on: bool, value: float, limit: float, unit: str, t: float | None
    ) -> None:
        key = (kind, what)
        if on:
            if key in self._standing:
                lim, worst = self._standing[key]
                self._standing[key] = (lim, max(worst, value))
                return
            self._standing[key] = (limit, value)
            self.raised_total += 1
            self._event(Alarm(kind, True, t, value, limit, unit, what))
        elif key in self._standing:
            lim, worst = self._standing.pop(key)
            self._event(Alarm(kind, False, t, worst, lim, unit, what))

    def _event(self, a: Alarm) -> None:
        self.events.append(a)
        del self.events[:-KEEP]
        self.new.append(a)

    def take_new(self) -> list[Alarm]:
        out, self.new = self.new, []
        return out

    def residual(self, t: float, head_mm: float) -> None:
        lim = self.limits.residual_mm
        self._set("residual", "", head_mm > lim, head_mm, lim, "mm", t)

    def hidden(self, t: float, name: str, hidden_for_s: float) -> None:
        lim = self.limits.hidden_s
        self._set("hidden", name, hidden_for_s > lim, hidden_for_s, lim, "s", t)

    def silent(self, silent_for_s: float | None, t_last: float | None) -> None:
        lim = self.limits.silent_s
        on = silent_for_s is not None and silent_for_s > lim
        self._set("silent", "", on, silent_for_s or 0.0, lim, "s", t_last)

    def latency(self, t: float, latency_ms: float) -> None:
        lim = self.latency_limit_ms
        if lim is None:
            return
        self._set("latency", "", latency_ms > lim, latency_ms, lim, "ms", t)

    def with_limits(self, limits: AlarmLimits) -> None:
        """New limits: standing alarms are judged again at the next value."""
        self.limits = limits
