"""Each method's stability with the scenario's timing, and its latency margin (design.md §9).

Builds, from the nominal cell, what the linear check of ``twin.control.delay_stability`` needs:
how the observer's filters see each control axis. The filters work in the sensor's chart axes;
a position control axis (F_pb's x, y, z) is a mix of them, weighted by the squares of the
sensor-to-base rotation; an orientation axis is taken as the filter's own axis. Results are
cached per method, gains, timing and noise scale: the web page asks again at every Apply.
"""

from __future__ import annotations

import functools
from typing import Any

from twin.control.delay_stability import DelayStability, FilterAxis, delay_stability
from twin.control.gains import Gains
from twin.model.cell import Cell, nominal_cell
from twin.model.timing import TimingProfile
from twin.run.scenario import Scenario
from twin.sensing.observer import Observer, SensingConfig
from twin.sensing.sensor import SensorConfig

__all__ = ["method_stability", "scenario_stability", "stability_dict", "stability_warning"]

_Axes = tuple[
    tuple[tuple[tuple[float, FilterAxis], ...], tuple[tuple[float, FilterAxis], ...]], ...
]


@functools.lru_cache(maxsize=8)
def _filter_axes(cell: Cell, noise_scale: float) -> _Axes:
    noise = Observer(
        cell, SensingConfig(sensor=SensorConfig(noise_scale=noise_scale))
    ).filter_noise()
    R = cell.sensor.T_ps_pb[:3, :3]  # F_pb's axes in F_ps
    out = []
    for j in range(6):
        objs = ("platform", "head")
        if j < 3:
            w = R[:, j] ** 2
            mixes = tuple(
                tuple((float(w[i]), FilterAxis(noise[o][0][i], noise[o][1][i])) for i in range(3))
                for o in objs
            )
        else:
            mixes = tuple(((1.0, FilterAxis(noise[o][0][j], noise[o][1][j])),) for o in objs)
        out.append((mixes[0], mixes[1]))
    return tuple(out)


@functools.lru_cache(maxsize=64)
def method_stability(
    method: str,
    gains: Gains,
    timing: TimingProfile,
    noise_scale: float = 1.0,
    assumed_latency_ms: int | None = None,
    cell: Cell | None = None,
) -> DelayStability:
    """The linear check of one method for these gains and this timing."""
    axes = _filter_axes(cell or nominal_cell(), noise_scale)
    return delay_stability(method, gains, timing, axes, assumed_latency_ms)


def scenario_stability(sc: Scenario, cell: Cell | None = None) -> dict[str, DelayStability]:
    """Every method of the scenario, checked at its timing and gains."""
    return {
        m: method_stability(
            m, sc.gains, sc.timing, sc.noise_scale, sc.assumed_latency_ms, cell or nominal_cell()
        )
        for m in sc.methods
    }


def stability_dict(checks: dict[str, DelayStability]) -> dict[str, Any]:
    """summary.json's ``stability``: per method, stable, spectral radius, latency margin."""
    return {
        m: {
            "stable": r.stable,
            "spectral_radius": round(r.spectral_radius, 6),
            "latency_margin_ms": r.latency_margin_ms,
        }
        for m, r in checks.items()
    }


def stability_warning(
    label: str, check: DelayStability, latency_ms: int, assumed_latency_ms: int | None = None
) -> str | None:
    """What a user is told of a method whose loop is unstable (or at the edge of stability)
    with this latency; None for a stable loop. assumed_latency_ms: the latency the controller is
    configured for (default: the latency itself), named when a loop with no latency margin up to
    1 s (``latency_margin_ms`` None: configured for the latency it meets, it stays stable) is
    unstable for being configured for another one."""
    margin = check.latency_margin_ms
    other = assumed_latency_ms is not None and assumed_latency_ms != latency_ms
    if margin == 0 and not check.stable:
        bound = "unstable even without latency"
    elif margin is not None:
        bound = f"stable up to {margin} ms"
    elif other:
        bound = (
            f"its controller is configured for {assumed_latency_ms} ms; configured for the "
            f"{latency_ms} ms it meets, it would be stable at any latency up to 1 s"
        )
    else:
        bound = "no latency margin found up to 1 s"
    if check.at_edge:
        return (
            f"{label}'s loop is at the EDGE of stability with {latency_ms} ms of latency "
            f"(spectral radius {check.spectral_radius:.4f}; {bound}): "
            "an oscillation may grow slowly."
        )
    if not check.stable:
        only = "only " if margin else ""
        return (
            f"{label}'s loop is UNSTABLE with {latency_ms} ms of latency ({only}{bound}): it will "
            "oscillate."
        )
    return None
