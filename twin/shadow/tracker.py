"""The twin in step with a cell: its plant driven by the cell's commands as they arrive, its
sensor compared with the cell's on the same timeline, the cell's errors as measured, the alarms.

``ShadowTwin`` takes the feed's packets in order of arrival (``take``) in one thread, the one that
owns its plant (pybullet). For each header it plans the header's course on the nominal cell
against the scenario given (``twin.replay.log_course``: an identified cell, say); a repeated
header changes nothing, another one starts afresh. For each joint sample it steps the open-loop
plant exactly as replay does (``twin.replay.open_loop``): across samples that never came it
steps with the commands interpolated between the samples either side; one that comes after a
later one is dropped (counted). For each
measurement it compares the recorded poses with the plant's at the exposure instant (waiting, if
the plant is not there yet, for the joint sample that takes it there), works out the relative
error and the tow's placement deviations as the cell's sensor measured them, and feeds the alarms.

``snapshot`` is what the page shows (immutable); ``summary`` what summary.json keeps.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from planner.surface import surface_of
from twin.logs import OBJECTS, CellHeader, CellLogError
from twin.logs.messages import JointSample, Measurement
from twin.logs.schema import HEADER, JOINTS
from twin.model.cell import Cell, nominal_cell
from twin.model.control_interval import CONTROL_DT, PHYSICS_DT
from twin.model.errors import TwinError
from twin.model.pose_error import AXES, pose_error_mm_deg
from twin.replay.log_course import LogCourse, desired_at, header_course
from twin.replay.measured import relative_pose, transforms
from twin.replay.open_loop import OpenLoopPlant, nearest, pose_residual
from twin.run.loop_stability import method_stability
from twin.run.placement import QUANTITIES, CourseFrame
from twin.shadow.alarms import KINDS, Alarm, AlarmLimits, Alarms
from twin.shadow.feed import StreamHealth
from twin.shadow.wire import Packet

__all__ = ["ShadowTwin", "ShadowSnapshot", "BUFFER", "SHADOW_SCHEMA"]

Vec = NDArray[np.float64]

SHADOW_SCHEMA = 1
"""Version of a shadow session's summary.json."""
BUFFER = 600
"""Measurements the page's plots hold (18 s at 30 ms)."""
_KEEP_POSES = 600
"""Kept plant poses (2 s at 10 ms physics steps... and then some: 6 s)."""
_PENDING = 64
"""Measurements waiting for the plant to reach their exposure, at most."""


class ShadowSnapshot(NamedTuple):
    """What the page shows of a shadow session (immutable)."""

    status: str
    """One line: waiting, planning, following (with the cell's time), or what went wrong."""
    health: StreamHealth | None
    """The stream's health (None: no feed)."""
    lag_ms: float | None
    """How far the twin's plant is behind the cell's latest time [ms] (negative: ahead)."""
    t: Vec
    """(K,) exposure times of the last compared measurements [s], cell clock."""
    residual: dict[str, Vec]
    """Per object, (K, 6) recorded minus twin pose in F_ps [mm, deg] (NaN: not measured)."""
    relative_error: Vec
    """(K, 6) desired minus measured relative pose [mm, deg] (NaN: an object not measured)."""
    placement: dict[str, Vec]
    """``QUANTITIES`` -> (K,) the tow's deviations as measured (NaN off the course)."""
    cell_pb: dict[str, Vec] | None
    """The cell as measured last: platform and head in F_pb (4x4), through the nominal sensor."""
    twin_pb: dict[str, Vec] | None
    """The twin's platform and head in F_pb now (4x4)."""
    standing: tuple[str, ...]
    """The alarms standing now, in words."""
    events: tuple[str, ...]
    """The last alarm events, newest last, in words."""
    counts: dict[str, int]
    """Joint samples taken, filled in (lost), dropped late; measurements compared, too old, waiting."""
    limits: AlarmLimits | None = None
    """The alarms' limits in use."""
    latency_limit_ms: float | None = None
    """The latency alarm's limit in use [ms] (the method's margin unless one was set; None: none)."""


class _Stats:
    """Running RMSE and max of residuals per axis."""

    def __init__(self) -> None:
        self.sq = np.zeros(6)
        self.mx = np.zeros(6)
        self.n = 0

    def add(self, r: Vec) -> None:
        self.sq += r**2
        self.mx = np.maximum(self.mx, np.abs(r))
        self.n += 1

    def document(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for j, a in enumerate(AXES):
            name, unit = a.rsplit("_", 1)
            rmse = float(np.sqrt(self.sq[j] / self.n)) if self.n else math.nan
            out[name] = {
                f"rmse_{unit}": rmse,
                f"max_{unit}": float(self.mx[j]) if self.n else math.nan,
            }
        return out


class ShadowTwin:
    """A twin that follows a cell's stream (one thread calls every method)."""

    def __init__(
        self,
        values: Mapping[str, Any] | None = None,
        limits: AlarmLimits | None = None,
        cell: Cell | None = None,
        on_alarm: Callable[[Alarm], None] | None = None,
        recorder: Any = None,
    ) -> None:
        """values: a scenario file's (the cell to compare with: the nominal one without);
        on_alarm: called with each alarm event; recorder: a ``ShadowRecording`` or None."""
        self.values = dict(values or {})
        self.limits = limits or AlarmLimits()
        self.nominal = cell or nominal_cell()
        self.on_alarm = on_alarm
        self.recorder = recorder
        self.header: CellHeader | None = None
        self.header_doc: dict[str, Any] | None = None
        self.lc: LogCourse | None = None
        self.problem: str | None = None
        self.run: OpenLoopPlant | None = None
        self.frame: CourseFrame | None = None
        self.alarms = Alarms(self.limits, None)
        self._T_ps_pb = self.nominal.sensor.T_ps_pb
        self._T_pb_ps = np.linalg.inv(self._T_ps_pb)
        self._reset_course()

    def _reset_course(self) -> None:
        self._last_joint_t: float | None = None
        self._cell_t: float | None = None
        self._theta: collections.deque[tuple[float, float]] = collections.deque(maxlen=400)
        self._pending: list[Measurement] = []
        self._last_seen: dict[str, Vec] = {}
        self._t: collections.deque[float] = collections.deque(maxlen=BUFFER)
        self._res: dict[str, collections.deque[Vec]] = {
            o: collections.deque(maxlen=BUFFER) for o in OBJECTS
        }
        self._rel: collections.deque[Vec] = collections.deque(maxlen=BUFFER)
        self._place: collections.deque[Vec] = collections.deque(maxlen=BUFFER)
        self._stats = {o: _Stats() for o in OBJECTS}
        self._cell_pb: dict[str, Vec] | None = None
        self.counts = {
            "joints": 0,
            "filled": 0,
            "late_joints": 0,
            "compared": 0,
            "too_old": 0,
            "waiting": 0,
        }

    # -- packets ---------------------------------------------------------------------------------

    def take(self, packets: list[tuple[float, Packet]]) -> None:
        """The feed's packets, in the order they arrived."""
        for _, p in packets:
            if p.topic == HEADER:
                self._header(p)
            elif self.lc is None:
                continue  # no course to follow yet (its header comes every second)
            elif p.topic == JOINTS:
                self._joints(p.payload, p.doc)  # type: ignore[arg-type]
            else:
                self._measurement(p.payload, p.doc)  # type: ignore[arg-type]
        self._emit()

    def _header(self, p: Packet) -> None:
        if p.doc == self.header_doc:
            return
        self.close_plant()
        self._reset_course()
        self.header_doc = p.doc
        h = p.payload
        assert isinstance(h, CellHeader)
        self.header = h
        self.lc = None
        try:
            self.lc = header_course(h, "shadow stream", self.values)
        except (CellLogError, TwinError) as e:
            self.problem = f"cannot follow this cell: {e}"
            return
        self.problem = None
        mandrel = self.lc.planned.mandrel
        self.frame = None
        if mandrel is not None:
            desired = self.lc.planned.trajectory.poses[: self.lc.n_course]
            self.frame = CourseFrame(
                desired, surface_of(mandrel.mesh), self.lc.scenario.tow, CONTROL_DT
            )
        method = h.method if h.method is not None else self.lc.scenario.methods[0]
        margin: float | None = None
        try:
            sc = self.lc.scenario
            check = method_stability(
                method, sc.gains, sc.timing, sc.noise_scale, sc.assumed_latency_ms, self.nominal
            )
            margin = None if check.latency_margin_ms is None else float(check.latency_margin_ms)
        except TwinError:
            margin = None  # a method this twin does not know: no margin of its own
        self.alarms = Alarms(self.limits, margin)
        if self.recorder is not None:
            self.recorder.header(h, p.doc)

    def _joints(self, j: JointSample, doc: dict[str, Any]) -> None:
        assert self.lc is not None
        if self._last_joint_t is not None and j.t_s <= self._last_joint_t + 1e-9:
            self.counts["late_joints"] += 1
            return
        if self.run is None:
            mandrel = self.lc.planned.mandrel
            self.run = OpenLoopPlant(
                self.lc.scenario,
                self.nominal,
                mandrel.mesh if mandrel is not None else None,
                j.q_cranks,
                j.q_arm,
                j.theta,
                keep=_KEEP_POSES,
            )
        else:
            self.counts["filled"] += self.run.fill_until(j.t_s, j.u_arm, j.u_cranks, j.u_stage)
        self.run.take(j.t_s, j.u_arm, j.u_cranks, j.u_stage)
        self._last_joint_t = j.t_s
        self._cell_t = max(self._cell_t or j.t_s, j.t_s)
        self._theta.append((j.t_s, j.theta))
        self.counts["joints"] += 1
        if self.recorder is not None:
            self.recorder.joints(j.t_s, doc)
        self._compare_pending()

    def _measurement(self, m: Measurement, doc: dict[str, Any]) -> None:
        self._cell_t = max(self._cell_t or m.exposure_s, m.exposure_s)
        self.alarms.latency(m.exposure_s, (m.arrival_s - m.exposure_s) * 1e3)
        self._hidden(m)
        T = {o: transforms(np.asarray([m.pose_ps[o]]))[0] for o in OBJECTS}
        if all(np.isfinite(T[o]).all() for o in OBJECTS):
            self._cell_pb = {o: self._T_pb_ps @ T[o] for o in OBJECTS}
        if self.recorder is not None:
            self.recorder.measurement(m, doc)
        self._pending.append(m)
        if len(self._pending) > _PENDING:
            self._pending.pop(0)
            self.counts["too_old"] += 1
        self._compare_pending()

    def _hidden(self, m: Measurement) -> None:
        """Reflectors seen before and hidden since (one never seen faces away from the bar)."""
        for o in OBJECTS:
            seen = np.asarray(m.seen[o], bool)
            last = self._last_seen.get(o)
            if last is None or len(last) != len(seen):
                last = np.full(len(seen), np.nan)
            last = np.where(seen, m.exposure_s, last)
            self._last_seen[o] = last
            for i in np.flatnonzero(np.isfinite(last)):
                self.alarms.hidden(m.exposure_s, f"{o} reflector {i + 1}", m.exposure_s - last[i])

    def _compare_pending(self) -> None:
        run = self.run
        if run is None or not run.t:
            self.counts["waiting"] = len(self._pending)
            return
        latest = run.t[-1]
        ready = [m for m in self._pending if m.exposure_s <= latest + 0.5 * PHYSICS_DT]
        if not ready:
            self.counts["waiting"] = len(self._pending)
            return
        self._pending = [m for m in self._pending if m.exposure_s > latest + 0.5 * PHYSICS_DT]
        self.counts["waiting"] = len(self._pending)
        times = np.asarray(run.t)
        oldest = float(times.min())
        for m in sorted(ready, key=lambda x: x.exposure_s):
            if m.exposure_s < oldest - 0.5 * PHYSICS_DT:
                self.counts["too_old"] += 1
                continue
            self._compare(m, times)

    def _compare(self, m: Measurement, times: Vec) -> None:
        run = self.run
        assert run is not None and self.lc is not None
        i = int(nearest(times, np.array([m.exposure_s]))[0])
        sim = {
            "platform": self._T_ps_pb @ run.T_pb_pe[i],
            "head": self._T_ps_pb @ run.T_pb_se[i],
        }
        T_rec = {}
        row = {}
        for o in OBJECTS:
            p = np.asarray(m.pose_ps[o], float)
            if np.isfinite(p).all():
                T_rec[o] = transforms(p[None])[0]
                r = pose_residual(T_rec[o][None], sim[o][None])[0]
                self._stats[o].add(r)
            else:
                r = np.full(6, np.nan)
            row[o] = r
        self.counts["compared"] += 1
        t = m.exposure_s
        self._t.append(t)
        for o in OBJECTS:
            self._res[o].append(row[o])
        head = row["head"]
        if np.isfinite(head[0]):
            self.alarms.residual(t, float(np.linalg.norm(head[:3])))
        rel = np.full(6, np.nan)
        place = np.full(len(QUANTITIES), np.nan)
        if len(T_rec) == len(OBJECTS) and self._theta:
            tt, th = zip(*self._theta, strict=True)
            theta = float(np.interp(t, tt, th))
            pose = relative_pose(T_rec["platform"][None], T_rec["head"][None], np.array([theta]))
            rel = pose_error_mm_deg(desired_at(self.lc, np.array([t])), pose)[0]
            j = round((t - self.lc.course_start_s) / CONTROL_DT)
            if self.frame is not None and 0 <= j < len(self.frame):
                d = self.frame.deviations(np.array([j]), pose)
                place = np.array([float(d.values[q][0]) for q in QUANTITIES])
        self._rel.append(rel)
        self._place.append(place)
        if self.recorder is not None:
            self.recorder.residual(t, row, rel)

    def tick(self, health: StreamHealth | None) -> None:
        """The stream's silence, judged now (call it a few times a second)."""
        if health is not None:
            self.alarms.silent(health.silent_s, self._cell_t)
        self._emit()

    def _emit(self) -> None:
        for a in self.alarms.take_new():
            if self.recorder is not None:
                self.recorder.alarm(a)
            if self.on_alarm is not None:
                self.on_alarm(a)

    def set_limits(self, limits: AlarmLimits) -> None:
        self.limits = limits
        self.alarms.with_limits(limits)

    # -- what it shows ---------------------------------------------------------------------------

    def status(self, health: StreamHealth | None = None) -> str:
        silent = ""
        quiet = None if health is None else health.silent_s
        if quiet is not None and quiet > self.limits.silent_s:
            silent = f" (the cell silent for {quiet:.1f} s)"
        if self.problem is not None:
            return self.problem + silent
        if self.header is None:
            return "waiting for the cell's stream (its header names the course)" + silent
        h = self.header
        what = f"{h.course} on {h.mandrel}"
        if self.run is None or self._last_joint_t is None:
            return f"{what}: waiting for the cell's joint samples{silent}"
        return f"following {what}: cell t = {self._cell_t or 0.0:.2f} s{silent}"

    def lag_ms(self, health: StreamHealth | None = None) -> float | None:
        """How far the twin is behind the cell [ms]: the latest cell time received (by the feed,
        queued messages too, when ``health`` is given) minus the last joint sample taken."""
        if self.run is None or self._last_joint_t is None:
            return None
        latest = self._cell_t
        if health is not None and health.cell_time_s is not None:
            latest = max(latest or health.cell_time_s, health.cell_time_s)
        if latest is None:
            return None
        return (latest - self._last_joint_t) * 1e3

    def snapshot(self, health: StreamHealth | None = None) -> ShadowSnapshot:
        n = len(self._t)
        twin = None
        if self.run is not None and self.run.t:
            twin = {"platform": self.run.T_pb_pe[-1], "head": self.run.T_pb_se[-1]}
        return ShadowSnapshot(
            status=self.status(health),
            health=health,
            lag_ms=self.lag_ms(health),
            t=np.asarray(self._t, float),
            residual={o: np.asarray(self._res[o], float).reshape(n, 6) for o in OBJECTS},
            relative_error=np.asarray(self._rel, float).reshape(n, 6),
            placement={
                q: np.asarray(self._place, float).reshape(n, len(QUANTITIES))[:, i]
                for i, q in enumerate(QUANTITIES)
            },
            cell_pb=self._cell_pb,
            twin_pb=twin,
            standing=tuple(_standing_text(self.alarms)),
            events=tuple(a.text() for a in self.alarms.events[-20:]),
            counts=dict(self.counts),
            limits=self.limits,
            latency_limit_ms=self.alarms.latency_limit_ms,
        )

    def summary(self, health: StreamHealth | None = None) -> dict[str, Any]:
        """summary.json of the session: the residual per object and axis (as replay's), the
        stream, the counts and the alarm events."""
        residual: dict[str, Any] = {o: self._stats[o].document() for o in OBJECTS}
        residual["compared"] = self.counts["compared"]
        return {
            "schema": SHADOW_SCHEMA,
            "kind": "shadow",
            "header": None if self.header is None else self.header.document(),
            "status": self.status(),
            "residual": residual,
            "counts": dict(self.counts),
            "stream": None if health is None else health.document(),
            "limits": {
                "residual_mm": self.limits.residual_mm,
                "hidden_s": self.limits.hidden_s,
                "silent_s": self.limits.silent_s,
                "latency_ms": self.alarms.latency_limit_ms,
            },
            "alarms": [a.document() for a in self.alarms.events],
        }

    def close_plant(self) -> None:
        if self.run is not None:
            self.run.close()
            self.run = None

    def close(self) -> None:
        self.close_plant()


def _standing_text(alarms: Alarms) -> list[str]:
    return [KINDS[k] + (f" ({w})" if w else "") for k, w in alarms.standing()]
