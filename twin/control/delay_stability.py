"""Stability of each method's loop with the cell's timing, and its latency margin (design.md §9).

The delay-free check (``twin.control.stability``) looks at the law alone. A real loop adds the
measurement latency, the transport delay and the drives' lag, and a loop stable without them can
oscillate with them. Here each method's loop is written, per task axis, as the linear system it is
once the Jacobians cancel (every task term of the laws goes through inv(J_w), so each axis obeys
the same scalar recursion), at the physics step's resolution (10 ms):

* the drive: a first-order lag of the velocity (time constant tau) behind a command that arrives
  after the transport delay and is held over the control interval (the acceleration caps are
  left out: they bound large motions, not the small ones of a linear check);
* the sensor: the relative (or leader) pose seen ``latency`` earlier, at each control sample,
  through the observer's constant-velocity Kalman filter at its steady-state gains (the filter's
  own lag matters: without it the leader's margin comes out 30 ms too long, measured);
* the controller: the method's law on that sample, with its memory (e(k-1), the predictor's
  history for PBLF-FF).

The map of the whole state over one control interval is linear; its matrix is built by running
the same arithmetic on unit states, and the loop is stable iff its spectral radius is below 1. The
**latency margin** is the largest measurement latency (10 ms steps, up to 1 s) at which the loop
stays stable, everything else as configured; PBLF-FF is taken as configured for the latency it
meets (matched).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains
from twin.model.control_interval import CONTROL_DT, PHYSICS_SUBSTEPS
from twin.model.timing import TimingProfile

__all__ = [
    "FilterAxis",
    "DelayStability",
    "delay_stability",
    "spectral_radius",
    "strong_components",
    "MARGIN_LIMIT_MS",
    "EDGE_RADIUS",
]

Vec = NDArray[np.float64]
MARGIN_LIMIT_MS = 1000
"""Latencies are searched up to this [ms]; a loop stable there has no margin to report (None)."""
EDGE_RADIUS = 0.002
"""A spectral radius within this of 1 is at the edge of stability: a disturbance grows or decays
by less than a factor e in 500 samples (15 s), and the check's simplifications (no acceleration
caps, one filter mix per axis) are larger than that; the page says so instead of a verdict."""
_H_MS = round(CONTROL_DT * 1e3 / PHYSICS_SUBSTEPS)


class FilterAxis(NamedTuple):
    """One pose axis as the observer filters it."""

    sigma: float
    """Measurement noise std of the axis [m or rad]."""
    accel: float
    """The filter's process acceleration std [m/s^2 or rad/s^2]."""

    def gains(self, dt: float = CONTROL_DT) -> tuple[float, float]:
        """Steady-state Kalman gains (position, velocity [1/s]) of the 2-state filter.

        The filter is constant velocity with piecewise-constant white acceleration (process
        covariance accel^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]], measurement variance sigma^2), so
        its Riccati equation has a closed solution, the steady-state alpha-beta filter: with the
        tracking index lam = accel dt^2 / sigma and r = sqrt(1 - alpha) the root below 1 of
        2 r^2 - (4 + lam) r + 2 = 0, alpha = 1 - r^2 and beta = 2 (1 - r)^2, the gains are
        (alpha, beta / dt). Both are written without cancellation; tests compare them with scipy's
        discrete Riccati solver.
        """
        lam = self.accel * dt * dt / max(self.sigma, 1e-9)
        r = 4.0 / (4.0 + lam + math.sqrt(lam * lam + 8.0 * lam))
        return (1.0 - r) * (1.0 + r), 2.0 * (1.0 - r) ** 2 / dt


Mix = tuple[tuple[float, float, float], ...]
"""A control axis as the filters see it: (weight, position gain, velocity gain [1/s]) per filter
axis that contributes to it (weights sum to 1)."""


class DelayStability(NamedTuple):
    """The verdict for one method, gain set and timing."""

    stable: bool
    """The linearised loop is stable at the configured latency."""
    spectral_radius: float
    """Of the loop's map over one control interval [-]."""
    latency_margin_ms: int | None
    """Largest latency at which it stays stable [ms]; None if stable up to 1 s (0 if unstable
    even without latency)."""

    @property
    def at_edge(self) -> bool:
        """The radius is within ``EDGE_RADIUS`` of 1: neither verdict is safe."""
        return abs(self.spectral_radius - 1.0) < EDGE_RADIUS


class _Drive:
    """One scalar drive: commanded displacement per sample in, position per physics step out."""

    def __init__(self, tau_s: float, transport_ms: int) -> None:
        h = _H_MS * 1e-3
        self.a = 1.0 if tau_s <= 0 else 1.0 - math.exp(-h / tau_s)
        self.n_transport = transport_ms // _H_MS


def _loop_map(n_state: int, step: Callable[[Vec], Vec]) -> float:
    """Spectral radius of a linear map given as arithmetic on state rows: run on the identity,
    each column one unit state, it returns the map's matrix."""
    return spectral_radius(step(np.eye(n_state)))


def spectral_radius(M: Vec) -> float:
    """max |eigenvalue| of a square M, from the blocks of its strongly connected components.

    Ordering the states by the components of the graph "state j feeds state i" (M[i, j] != 0)
    makes M block-triangular, so its eigenvalues are those of the diagonal blocks; a component of
    one state contributes its diagonal entry. Most of a loop map's states are delay lines that
    shift by three physics steps a sample: only a third of each line feeds back into the loop, the
    rest form one-state components with eigenvalue 0. For the 1 s latency of the margin search
    (220 states) the largest block has 41, and the eigenvalues cost a fiftieth of those of the
    whole matrix. The same eigenvalues, up to rounding (5e-15 on the radius, measured).
    """
    radius = 0.0
    for comp in strong_components(M):
        if len(comp) == 1:
            radius = max(radius, abs(float(M[comp[0], comp[0]])))
        else:
            idx = np.array(comp)
            radius = max(radius, float(np.max(np.abs(np.linalg.eigvals(M[np.ix_(idx, idx)])))))
    return radius


def strong_components(M: Vec) -> list[list[int]]:
    """The strongly connected components of the graph "state j feeds state i" (M[i, j] != 0),
    each as its states in increasing order (Tarjan's algorithm, without recursion)."""
    n = len(M)
    rows, cols = np.nonzero(M)
    starts = np.searchsorted(rows, np.arange(n + 1))
    succ = [cols[starts[i] : starts[i + 1]].tolist() for i in range(n)]
    index = [-1] * n
    low = [0] * n
    on_stack = [False] * n
    stack: list[int] = []
    comps: list[list[int]] = []
    counter = 0
    for root in range(n):
        if index[root] >= 0:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack[root] = True
        work = [(root, 0)]
        while work:
            v, i = work[-1]
            if i < len(succ[v]):
                work[-1] = (v, i + 1)
                w = succ[v][i]
                if index[w] < 0:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack[w] = True
                    work.append((w, 0))
                elif on_stack[w]:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                u = work[-1][0]
                low[u] = min(low[u], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack[w] = False
                    comp.append(w)
                    if w == v:
                        break
                comps.append(sorted(comp))
    return comps


class _Scalar:
    """The state of one method's scalar loop, flattened into a vector: named slices."""

    def __init__(self) -> None:
        self.slices: dict[str, slice] = {}
        self.n = 0

    def add(self, name: str, size: int) -> None:
        self.slices[name] = slice(self.n, self.n + max(size, 0))
        self.n += max(size, 0)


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


def _period(
    x0: Vec,
    sl: dict[str, slice],
    drives: dict[str, _Drive],
    law: Callable[[Vec], None],
    hist: dict[str, str],
) -> Vec:
    """One control interval: the law sets the commands, then the drives run PHYSICS_SUBSTEPS steps,
    the position histories (what the sensor will see later) recording each step."""
    x = x0.copy()
    law(x)
    h = _H_MS * 1e-3
    for _ in range(PHYSICS_SUBSTEPS):
        for who, d in drives.items():
            _drive_substep(x, sl, who, d, h)
        for name, source in hist.items():
            hs = x[sl[name]]
            if len(hs):
                hs[1:] = hs[:-1].copy()
                hs[0] = source_value(x, sl, source)
    return x


def source_value(x: Vec, sl: dict[str, slice], source: str) -> Vec:
    """The row a history records: 'rel' the relative coordinate (follower + leader)."""
    if source == "rel":
        return x[sl["f_y"]][0] + x[sl["l_y"]][0]
    return x[sl[source]][0].copy()


def _radius(
    method: str,
    g: Gains,
    t: TimingProfile,
    latency_ms: int,
    assumed_ms: int,
    k_lead: Mix,
    k_rel: Mix,
    angular: bool,
) -> float:
    dt = CONTROL_DT
    w_l = 0.0 if angular else g.sots_w_l  # SOTS moves the leader's set-point in position only
    n_lat = latency_ms // _H_MS
    f = _Drive(t.arm.tau_s, t.transport_ms)
    ld = _Drive(t.cranks.tau_s, t.transport_ms)
    st = _Scalar()
    for who, d in (("f", f), ("l", ld)):
        st.add(f"{who}_y", 1)
        st.add(f"{who}_v", 1)
        st.add(f"{who}_cmd", 1)
        st.add(f"{who}_queue", d.n_transport)
    # Position histories at physics-step resolution (index 0 = now).
    n_hist = max(n_lat, assumed_ms // _H_MS) + 1
    st.add("l_hist", n_hist)
    st.add("f_hist", n_hist)
    st.add("e_prev", 1)
    st.add("el_prev", 1)
    st.add("lf", 2 * len(k_lead))  # the leader's filters: position, velocity each
    st.add("rf", 2 * len(k_rel))  # the relative pose's filters
    # Commands still in the drives (PBLF-FF's transit model), newest last, per sample.
    arm_delay = t.transport_ms * 1e-3 + t.arm.tau_s
    lead_delay = t.transport_ms * 1e-3 + t.cranks.tau_s
    n_tr = int(math.ceil(max(arm_delay, lead_delay) / dt)) + 1
    st.add("f_transit", n_tr)
    st.add("l_transit", n_tr)
    sl = st.slices

    def seen(x: Vec, name: str, source: str) -> Vec:
        """The value latency_ms ago (the sensor's delayed view)."""
        hs = x[sl[name]]
        return hs[n_lat].copy() if n_lat < len(hs) else source_value(x, sl, source)

    def filtered(x: Vec, name: str, source: str, filt: str, mix: Mix) -> Vec:
        """One step of the observer's filters on the delayed view; the estimate along the
        control axis (the filters' axes weighted by their share of it)."""
        fx = x[sl[filt]]
        z = seen(x, name, source)
        out = np.zeros(x.shape[1])
        for i, (w, kp, kv) in enumerate(mix):
            p_pred = fx[2 * i] + dt * fx[2 * i + 1]
            innovation = z - p_pred
            fx[2 * i] = p_pred + kp * innovation
            fx[2 * i + 1] = fx[2 * i + 1] + kv * innovation
            out += w * fx[2 * i]
        return out

    def ago(x: Vec, name: str, ms: int, source: str) -> Vec:
        hs = x[sl[name]]
        i = ms // _H_MS
        return hs[i].copy() if 0 < i < len(hs) else source_value(x, sl, source)

    def transit(x: Vec, name: str, delay_s: float) -> Vec:
        out, left = np.zeros(x.shape[1]), delay_s / dt
        for u in x[sl[name]][::-1]:
            if left <= 0:
                break
            out += min(1.0, left) * u
            left -= 1.0
        return out

    def push(x: Vec, name: str, u: Vec | float) -> None:
        tr = x[sl[name]]
        if len(tr):
            tr[:-1] = tr[1:].copy()
            tr[-1] = u

    def leader_pd(x: Vec, q_seen: Vec) -> Vec:
        e = -q_seen
        de = e - x[sl["el_prev"]][0]
        x[sl["el_prev"]][0] = e
        return g.k_p1 * e + g.k_p2 * de

    def observe(x: Vec) -> tuple[Vec, Vec]:
        """The observer's two filters on their delayed views: the platform's (the leader's pose)
        and the head's; the relative pose is the head's estimate plus the platform's (the
        relative coordinate is y_f + y_l), as Eq. 16-18 combine the two filtered poses."""
        lead = filtered(x, "l_hist", "l_y", "lf", k_lead)
        head = filtered(x, "f_hist", "f_y", "rf", k_rel)
        return lead, head + lead

    def law(x: Vec) -> None:
        lead, rel = observe(x)
        if method == "pblf_ff":
            # Encoders now, moved forward by the commands still in the drives; the measurement
            # carried forward by the encoders (configured for assumed_ms).
            y_l = x[sl["l_y"]][0] + transit(x, "l_transit", lead_delay)
            u_l = leader_pd(x, lead + y_l - ago(x, "l_hist", assumed_ms, "l_y"))
            y_f = x[sl["f_y"]][0] + transit(x, "f_transit", arm_delay)
            rel_pred = (
                rel
                + (y_f + y_l)
                - (ago(x, "f_hist", assumed_ms, "f_y") + ago(x, "l_hist", assumed_ms, "l_y"))
            )
            e = -rel_pred
            s = g.lam * e + e - x[sl["e_prev"]][0]
            x[sl["e_prev"]][0] = e
            # The frame feedforward cancels the leader's own step: the follower adds -u_l.
            u_f = g.k_s1 * s + g.k_s2 * e - u_l
            push(x, "f_transit", u_f)
            push(x, "l_transit", u_l)
        elif method == "pblf":
            u_l = leader_pd(x, lead)
            e = -rel
            s = g.lam * e + e - x[sl["e_prev"]][0]
            x[sl["e_prev"]][0] = e
            u_f = g.k_s1 * s + g.k_s2 * e
        elif method == "nonc":
            u_l = leader_pd(x, lead)
            e = -x[sl["f_y"]][0]  # the arm's own encoders: no latency
            u_f = g.k_s3 * e + g.k_s4 * (e - x[sl["e_prev"]][0])
            x[sl["e_prev"]][0] = e
        else:  # sots: both set-points shifted by the measured relative error
            e_rel = -rel
            e_l = w_l * e_rel - lead
            de_l = e_l - x[sl["el_prev"]][0]
            x[sl["el_prev"]][0] = e_l
            u_l = g.k_p1 * e_l + g.k_p2 * de_l
            e = g.sots_w_f * e_rel - x[sl["f_y"]][0]
            u_f = g.k_s3 * e + g.k_s4 * (e - x[sl["e_prev"]][0])
            x[sl["e_prev"]][0] = e
        if method != "pblf_ff":  # the transit model is PBLF-FF's alone: keep it empty
            push(x, "f_transit", 0.0)
            push(x, "l_transit", 0.0)
        x[sl["f_cmd"]][0] = u_f / dt
        x[sl["l_cmd"]][0] = u_l / dt

    hist = {"l_hist": "l_y", "f_hist": "f_y"}
    drives = {"f": f, "l": ld}
    return _loop_map(st.n, lambda x: _period(x, sl, drives, law, hist))


def _mix(parts: tuple[tuple[float, FilterAxis], ...]) -> Mix:
    total = sum(w for w, _ in parts) or 1.0
    return tuple((w / total, *f.gains()) for w, f in parts if w > 1e-9)


def delay_stability(
    method: str,
    gains: Gains,
    timing: TimingProfile,
    axes: tuple[
        tuple[tuple[tuple[float, FilterAxis], ...], tuple[tuple[float, FilterAxis], ...]], ...
    ],
    assumed_latency_ms: int | None = None,
) -> DelayStability:
    """Stability and latency margin of a method's linearised loop with the cell's timing.

    axes: per control axis (x, y, z, gamma, beta, alpha), how the observer's filters see the
    leader's and the relative pose along it: (weight, FilterAxis) of each filter axis that shares
    in it (``twin.run.loop_stability`` builds them from the cell); the verdict is the worst
    axis'. assumed_latency_ms: the latency PBLF-FF is configured for (default: the timing's own).
    """
    lat = timing.latency_ms
    assumed = lat if assumed_latency_ms is None else assumed_latency_ms
    per_axis = [(_mix(lead), _mix(rel), i >= 3) for i, (lead, rel) in enumerate(axes)]

    def radius(L: int, a: int) -> float:
        return max(_radius(method, gains, timing, L, a, kl, kr, ang) for kl, kr, ang in per_axis)

    rho = radius(lat, assumed)
    margin: int | None = None
    for L in range(0, MARGIN_LIMIT_MS + _H_MS, _H_MS):
        if radius(L, L if method == "pblf_ff" else assumed) >= 1.0:
            margin = max(L - _H_MS, 0)
            break
    return DelayStability(rho < 1.0, rho, margin)
