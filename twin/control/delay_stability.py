"""Stability of each method's loop with the cell's timing, and its latency margin (design.md §9).

The delay-free check (``twin.control.stability``) looks at the law alone. A real loop adds the
measurement latency, the transport delay and the drives' lag, and a loop stable without them can
oscillate with them. Each method brings its loop as a ``LoopModel`` (``MethodInfo.loop``): its
law written against the linear model of ``twin.control.loop_model``, per task axis, at the physics
step's resolution (10 ms), with the drives, the sensor's delayed view through the observer's
steady-state filters (the filter's own lag matters: without it the leader's margin comes out 30 ms
too long, measured) and the law's memory. A key no method is registered under is an error.

The map of the whole state over one control interval is linear; its matrix is built by running
the same arithmetic on unit states, and the loop is stable iff its spectral radius is below 1. The
**latency margin** is the largest measurement latency (10 ms steps, up to 1 s) at which the loop
stays stable, everything else as configured; a method configured for the latency it meets
(``LoopModel.matched_latency``, PBLF-FF) is taken so at each latency tried.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.control.gains import Gains
from twin.control.loop_model import PHYSICS_STEP_MS, LoopModel, Mix, loop_matrix
from twin.control.registry import method_info
from twin.model.control_interval import CONTROL_DT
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
_H_MS = PHYSICS_STEP_MS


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


def _radius(
    model: LoopModel,
    g: Gains,
    t: TimingProfile,
    latency_ms: int,
    assumed_ms: int,
    k_lead: Mix,
    k_rel: Mix,
    angular: bool,
) -> float:
    """Spectral radius of one axis' loop map."""
    return spectral_radius(loop_matrix(model, g, t, latency_ms, assumed_ms, k_lead, k_rel, angular))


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

    method: a registered key (``ScenarioError`` naming the registered ones otherwise). axes: per
    control axis (x, y, z, gamma, beta, alpha), how the observer's filters see the leader's and
    the relative pose along it: (weight, FilterAxis) of each filter axis that shares in it
    (``twin.run.loop_stability`` builds them from the cell); the verdict is the worst axis'.
    assumed_latency_ms: the latency the controller is configured for (default: the timing's own).
    """
    model = method_info(method).loop
    lat = timing.latency_ms
    assumed = lat if assumed_latency_ms is None else assumed_latency_ms
    per_axis = [(_mix(lead), _mix(rel), i >= 3) for i, (lead, rel) in enumerate(axes)]

    def radius(L: int, a: int) -> float:
        return max(_radius(model, gains, timing, L, a, kl, kr, ang) for kl, kr, ang in per_axis)

    rho = radius(lat, assumed)
    margin: int | None = None
    for L in range(0, MARGIN_LIMIT_MS + _H_MS, _H_MS):
        if radius(L, L if model.matched_latency else assumed) >= 1.0:
            margin = max(L - _H_MS, 0)
            break
    return DelayStability(rho < 1.0, rho, margin)
