"""The linear model of the loop that a method's law is written against for the delay check.

Once the Jacobians cancel (every task term of the laws goes through the inverse of a Jacobian),
each task axis of the cell obeys one scalar linear system, at the physics step's resolution:

* the drives: a first-order lag of the velocity (time constant tau) behind a command that arrives
  after the transport delay and is held over the control interval (the acceleration caps are
  left out: they bound large motions, not the small ones of a linear check);
* the sensor: the leader's pose and the head's seen ``latency`` earlier, at each control sample,
  through the observer's constant-velocity Kalman filters at their steady-state gains;
* the controller: the method's law on that sample, with its memory.

Each method brings its law as a function of a ``LoopView`` (what the model lets a law read at one
sample: the filtered estimates, the encoders now and earlier, the motion still in the drives, the
law's memory) returning the arm's and the leader's commands; the model sends them to the drives
and records them as the commands in transit. Every value a law sees is a row vector, one entry
per unit state, so the law's arithmetic on them builds the loop's map over one control interval
(``loop_matrix``); ``twin.control.delay_stability`` judges it. Coordinates are errors from the
plan: the set-points are 0, and the relative coordinate is the follower's plus the leader's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains
from twin.model.control_interval import CONTROL_DT, PHYSICS_SUBSTEPS
from twin.model.timing import TimingProfile

__all__ = ["LoopLaw", "LoopModel", "LoopView", "Mix", "Robot", "loop_matrix", "PHYSICS_STEP_MS"]

Vec = NDArray[np.float64]
Robot = Literal["arm", "leader"]
"""The follower (the serial arm) or the leader (the 6-RSS robot and the stage)."""
PHYSICS_STEP_MS = round(CONTROL_DT * 1e3 / PHYSICS_SUBSTEPS)
"""The model's time step [ms]: latencies and delays are whole numbers of it."""
Mix = tuple[tuple[float, float, float], ...]
"""A control axis as the filters see it: (weight, position gain, velocity gain [1/s]) per filter
axis that contributes to it (weights sum to 1)."""
_WHO: dict[Robot, str] = {"arm": "f", "leader": "l"}

LoopLaw = Callable[["LoopView"], tuple[Vec, Vec]]
"""A method's law on one axis of the linear loop: (u_arm, u_leader), each a displacement over the
next sample, from what the view shows."""


@dataclass(frozen=True)
class LoopModel:
    """A method's law for the delay check, and the state it keeps."""

    law: LoopLaw
    """The law, written against ``LoopView``."""
    memory: tuple[str, ...] = ()
    """Names of the values the law keeps from one sample to the next (e(k-1), ...), one state
    each: ``LoopView.recall`` and ``store`` read and set them."""
    matched_latency: bool = False
    """The method is configured with the latency it meets (PBLF-FF): the margin search configures
    it for each latency it tries; otherwise it keeps the latency it was configured for."""


class _Drive:
    """One scalar drive: commanded displacement per sample in, position per physics step out."""

    def __init__(self, tau_s: float, transport_ms: int) -> None:
        h = PHYSICS_STEP_MS * 1e-3
        self.a = 1.0 if tau_s <= 0 else 1.0 - math.exp(-h / tau_s)
        self.n_transport = transport_ms // PHYSICS_STEP_MS


class _Layout:
    """The state of one scalar loop, flattened into a vector: named slices."""

    def __init__(self) -> None:
        self.slices: dict[str, slice] = {}
        self.n = 0

    def add(self, name: str, size: int) -> None:
        self.slices[name] = slice(self.n, self.n + max(size, 0))
        self.n += max(size, 0)


class LoopView:
    """One control sample of the linear loop, as a law sees it (every value a row vector)."""

    def __init__(
        self,
        x: Vec,
        sl: dict[str, slice],
        seen: tuple[Vec, Vec],
        *,
        gains: Gains,
        angular: bool,
        latency_ms: int,
        assumed_latency_ms: int,
        arm_delay_s: float,
        leader_delay_s: float,
    ) -> None:
        self._x = x
        self._sl = sl
        self.gains = gains
        """The gains the law runs with."""
        self.angular = angular
        """The axis is an orientation axis (gamma, beta, alpha), not a position one."""
        self.latency_ms = latency_ms
        """The measurement latency the loop meets [ms]."""
        self.assumed_latency_ms = assumed_latency_ms
        """The latency the controller is configured for [ms]."""
        self.arm_delay_s = arm_delay_s
        """From an arm command to its motion: transport delay plus the drive's time constant [s]."""
        self.leader_delay_s = leader_delay_s
        """The same for the leader [s]."""
        self.leader_seen = seen[0]
        """The observer's estimate of the leader's pose, from its view ``latency`` ago."""
        self.relative_seen = seen[1]
        """The observer's estimate of the relative pose (Eq. 16-18: the head's estimate plus the
        leader's), from their views ``latency`` ago."""

    def encoders(self, robot: Robot) -> Vec:
        """The robot's position now, as its encoders read it."""
        return self._x[self._sl[f"{_WHO[robot]}_y"]][0].copy()

    def encoders_ago(self, robot: Robot, ms: int) -> Vec:
        """The robot's position ``ms`` before now (the encoders' history; now for ms < one step).
        ``ValueError`` beyond the history kept: the larger of the latency and the assumed one."""
        hs = self._x[self._sl[f"{_WHO[robot]}_hist"]]
        i = ms // PHYSICS_STEP_MS
        if i >= len(hs):
            raise ValueError(
                f"the loop model keeps {len(hs) - 1} steps of history, not {i}: "
                "read the encoders at most the latency (or the assumed latency) ago"
            )
        return hs[i].copy() if i > 0 else self.encoders(robot)

    def in_transit(self, robot: Robot) -> Vec:
        """The motion the robot's commands of the last d = transport + tau still hold (a pure
        delay model of its drive; the oldest command in part)."""
        delay = self.arm_delay_s if robot == "arm" else self.leader_delay_s
        out, left = np.zeros(self._x.shape[1]), delay / CONTROL_DT
        for u in self._x[self._sl[f"{_WHO[robot]}_transit"]][::-1]:
            if left <= 0:
                break
            out += min(1.0, left) * u
            left -= 1.0
        return out

    def recall(self, name: str) -> Vec:
        """A value the law stored at the previous sample (0 at first)."""
        return self._x[self._memory(name)][0].copy()

    def store(self, name: str, value: Vec) -> None:
        """Keep a value for the next sample."""
        self._x[self._memory(name)][0] = value

    def _memory(self, name: str) -> slice:
        key = f"memory:{name}"
        if key not in self._sl:
            declared = [k.removeprefix("memory:") for k in self._sl if k.startswith("memory:")]
            raise KeyError(
                f"the law's memory has no {name!r}; its model declares {declared} "
                "(LoopModel.memory)"
            )
        return self._sl[key]


def _drive_substep(x: Vec, sl: dict[str, slice], who: str, drive: _Drive, h: float) -> None:
    """Advance one drive by one physics step, in place: transport queue, lag, position."""
    q = x[sl[f"{who}_queue"]]
    arriving = q[0].copy() if len(q) else x[sl[f"{who}_cmd"]][0]
    if len(q):
        q[:-1] = q[1:].copy()
        q[-1] = x[sl[f"{who}_cmd"]][0]
    v = x[sl[f"{who}_v"]]
    v[0] += drive.a * (arriving - v[0])
    x[sl[f"{who}_y"]][0] += v[0] * h


def _filtered(x: Vec, sl: dict[str, slice], who: str, n_lat: int, filt: str, mix: Mix) -> Vec:
    """One step of the observer's filters on the robot's position ``n_lat`` physics steps ago;
    the estimate along the control axis (the filters' axes weighted by their share of it)."""
    dt = CONTROL_DT
    hs = x[sl[f"{who}_hist"]]
    z = hs[n_lat].copy() if n_lat < len(hs) else x[sl[f"{who}_y"]][0].copy()
    fx = x[sl[filt]]
    out = np.zeros(x.shape[1])
    for i, (w, kp, kv) in enumerate(mix):
        p_pred = fx[2 * i] + dt * fx[2 * i + 1]
        innovation = z - p_pred
        fx[2 * i] = p_pred + kp * innovation
        fx[2 * i + 1] = fx[2 * i + 1] + kv * innovation
        out += w * fx[2 * i]
    return out


def _push(x: Vec, sl: dict[str, slice], name: str, u: Vec) -> None:
    tr = x[sl[name]]
    if len(tr):
        tr[:-1] = tr[1:].copy()
        tr[-1] = u


def loop_matrix(
    model: LoopModel,
    gains: Gains,
    timing: TimingProfile,
    latency_ms: int,
    assumed_ms: int,
    k_lead: Mix,
    k_rel: Mix,
    angular: bool,
) -> Vec:
    """The map of one axis' loop over one control interval, as a matrix: the law, the drives and
    the histories run on the identity, each column one unit state.

    latency_ms: the latency the loop meets; assumed_ms: the one the controller is configured for;
    k_lead, k_rel: how the leader's and the head's filters see this axis."""
    dt = CONTROL_DT
    h = PHYSICS_STEP_MS * 1e-3
    n_lat = latency_ms // PHYSICS_STEP_MS
    drives = {"f": _Drive(timing.arm.tau_s, timing.transport_ms)}
    drives["l"] = _Drive(timing.cranks.tau_s, timing.transport_ms)
    st = _Layout()
    for who, d in drives.items():
        st.add(f"{who}_y", 1)
        st.add(f"{who}_v", 1)
        st.add(f"{who}_cmd", 1)
        st.add(f"{who}_queue", d.n_transport)
    # Position histories at physics-step resolution (index 0 = now).
    n_hist = max(n_lat, assumed_ms // PHYSICS_STEP_MS) + 1
    st.add("l_hist", n_hist)
    st.add("f_hist", n_hist)
    for name in model.memory:
        st.add(f"memory:{name}", 1)
    st.add("lf", 2 * len(k_lead))  # the leader's filters: position, velocity each
    st.add("rf", 2 * len(k_rel))  # the head's filters
    # The commands still in the drives, per sample, newest last.
    arm_delay = timing.transport_ms * 1e-3 + timing.arm.tau_s
    lead_delay = timing.transport_ms * 1e-3 + timing.cranks.tau_s
    n_tr = int(math.ceil(max(arm_delay, lead_delay) / dt)) + 1
    st.add("f_transit", n_tr)
    st.add("l_transit", n_tr)
    sl = st.slices
    x = np.eye(st.n)
    # The observer's two filters on their delayed views: the platform's (the leader's pose) and
    # the head's; the relative pose is the head's estimate plus the platform's.
    lead = _filtered(x, sl, "l", n_lat, "lf", k_lead)
    rel = _filtered(x, sl, "f", n_lat, "rf", k_rel) + lead
    view = LoopView(
        x,
        sl,
        (lead, rel),
        gains=gains,
        angular=angular,
        latency_ms=latency_ms,
        assumed_latency_ms=assumed_ms,
        arm_delay_s=arm_delay,
        leader_delay_s=lead_delay,
    )
    u_f, u_l = model.law(view)
    _push(x, sl, "f_transit", u_f)
    _push(x, sl, "l_transit", u_l)
    x[sl["f_cmd"]][0] = u_f / dt
    x[sl["l_cmd"]][0] = u_l / dt
    for _ in range(PHYSICS_SUBSTEPS):
        for who, d in drives.items():
            _drive_substep(x, sl, who, d, h)
        for who in ("l", "f"):
            hs = x[sl[f"{who}_hist"]]
            if len(hs):
                hs[1:] = hs[:-1].copy()
                hs[0] = x[sl[f"{who}_y"]][0].copy()
    return x
