"""What some options set beyond a plain field: timing tables, gains tables and the setters that
change one figure of the timing (design.md §5, §12).

A timing that is not a named profile, and gains that are not a preset, are written whole into a
scenario file as tables (``timing_table``), so the file repeats the run exactly; the single-figure
options (``latency_ms``, ``arm_tau_ms``, ``accel_scale``, ...) change one figure of the timing in
use.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

from planner.courses import BUILTIN_TRAJECTORIES
from twin.control.gains import Gains, gain_names
from twin.control.gains_file import gains_option
from twin.model.errors import ScenarioError
from twin.model.ranges import finite_number
from twin.model.timing import (
    ACCEL_RANGE,
    TIMING_PROFILES,
    DriveResponse,
    TimingProfile,
    timing_profile,
)
from twin.run.option import Putter, what
from twin.run.scenario import Scenario

__all__ = [
    "DRIVES",
    "timing_table",
    "timing_from_table",
    "timing_value",
    "gains_value",
    "put_latency_samples",
    "get_tau",
    "put_tau",
    "put_accel_scale",
    "put_trajectory",
    "plain_field",
    "tow_field",
    "with_timing",
    "whole_ms",
]

DRIVES = (("arm", "arm"), ("crank", "cranks"), ("stage", "stage"))
"""(option prefix, TimingProfile field) of the three drive groups."""


def timing_table(t: TimingProfile) -> dict[str, Any]:
    """A timing as scenario.toml writes one that is not a named profile: every figure exact."""
    doc: dict[str, Any] = {"latency_ms": t.latency_ms, "transport_ms": t.transport_ms}
    for _, f in DRIVES:
        d = getattr(t, f)
        doc[f] = {"tau_s": d.tau_s, "accel_max": list(d.accel_max)}
    return doc


def timing_from_table(doc: Mapping[str, Any]) -> TimingProfile:
    """The timing a table of ``timing_table``'s shape describes (``ScenarioError`` naming the
    part that is wrong); equal to a named profile, it is that profile."""
    allowed = {"latency_ms", "transport_ms", *(f for _, f in DRIVES)}
    extra = sorted(set(doc) - allowed)
    if extra:
        raise ScenarioError(
            "timing", f"timing has no part {', '.join(extra)}; its parts are {', '.join(allowed)}"
        )
    parts: dict[str, Any] = {}
    for k in ("latency_ms", "transport_ms"):
        if k in doc:
            v = doc[k]
            if not finite_number(v):
                raise ScenarioError("timing", f"timing.{k} takes a number, got {what(v)}")
            parts[k] = int(v) if float(v).is_integer() else v
    for _, f in DRIVES:
        if f not in doc:
            continue
        d = doc[f]
        if not isinstance(d, Mapping) or set(d) - {"tau_s", "accel_max"}:
            raise ScenarioError(
                "timing", f"timing.{f} is a table of tau_s [s] and accel_max [rad/s^2, per joint]"
            )
        tau = d.get("tau_s", 0.0)
        caps = d.get("accel_max", [])
        if not finite_number(tau) or not isinstance(caps, list):
            raise ScenarioError("timing", f"timing.{f}: tau_s is a number, accel_max a list")
        if not all(finite_number(a) for a in caps):
            raise ScenarioError("timing", f"timing.{f}.accel_max holds numbers only")
        parts[f] = DriveResponse(float(tau), tuple(float(a) for a in caps))
    new = TimingProfile(name="custom", **parts)
    for profile in TIMING_PROFILES.values():
        if replace(new, name=profile.name) == profile:
            return profile
    return new


def timing_value(v: Any) -> TimingProfile:
    return timing_from_table(v) if isinstance(v, Mapping) else timing_profile(v)


def gains_value(v: Any) -> Gains:
    if isinstance(v, Mapping):
        names = gain_names()
        extra = sorted(set(v) - set(names))
        if extra:
            raise ScenarioError(
                "gains", f"gains has no gain {', '.join(extra)}; the gains are {', '.join(names)}"
            )
        for k, x in v.items():
            if not finite_number(x):
                raise ScenarioError("gains", f"gains.{k} takes a number, got {what(x)}")
        return Gains(**{k: float(x) for k, x in v.items()})
    return gains_option(v)


def with_timing(sc: Scenario, **changes: Any) -> Scenario:
    return replace(sc, timing=sc.timing.with_changes(**changes))


def whole_ms(v: float) -> int:
    return int(round(v))


def put_latency_samples(sc: Scenario, v: Any, given: Mapping[str, Any]) -> Scenario:
    if "latency_ms" in given:
        raise ScenarioError("latency", "latency: give latency or latency_ms, not both")
    return with_timing(sc, latency_ms=30 * int(v))


def get_tau(field_name: str) -> Callable[[Scenario], float]:
    def get(sc: Scenario) -> float:
        return round(getattr(sc.timing, field_name).tau_s * 1e3, 9)

    return get


def put_tau(field_name: str) -> Putter:
    def put(sc: Scenario, v: Any, _: Mapping[str, Any]) -> Scenario:
        d = getattr(sc.timing, field_name)
        return with_timing(sc, **{field_name: DriveResponse(v * 1e-3, d.accel_max)})

    return put


def put_accel_scale(sc: Scenario, k: Any, _: Mapping[str, Any]) -> Scenario:
    t = sc.timing
    caps = {f: getattr(t, f) for _, f in DRIVES}
    every = [a for d in caps.values() for a in d.accel_max]
    if not every:
        raise ScenarioError(
            "accel_scale",
            f"accel_scale: the {t.name} timing's drives have no acceleration caps to scale; "
            "leave it out, or take the cell timing",
        )
    lowest, highest = min(every), max(every)
    if not ACCEL_RANGE.contains(lowest * k) or not ACCEL_RANGE.contains(highest * k):
        raise ScenarioError(
            "accel_scale",
            f"accel_scale {k:g} takes the drives' acceleration caps to "
            f"[{lowest * k:.3g}, {highest * k:.3g}] rad/s^2, not all {ACCEL_RANGE.text()} as the "
            f"drives' model takes them; with the {t.name} timing the scale must be in "
            f"[{ACCEL_RANGE.lo / lowest:.3g}, {min(100.0, ACCEL_RANGE.hi / highest):.3g}]",
        )
    changes = {
        f: DriveResponse(d.tau_s, tuple(a * k for a in d.accel_max)) for f, d in caps.items()
    }
    return with_timing(sc, **changes)


def put_trajectory(sc: Scenario, v: Any, given: Mapping[str, Any]) -> Scenario:
    sc = replace(sc, trajectory=v)
    if "mandrel" not in given and v in BUILTIN_TRAJECTORIES:
        sc = replace(sc, mandrel=BUILTIN_TRAJECTORIES[v][0])  # the course's own part
    return sc


def plain_field(name: str) -> tuple[Callable[[Scenario], Any], Putter]:
    """get and put of a plain Scenario field."""
    return (
        lambda sc: getattr(sc, name),
        lambda sc, v, _: replace(sc, **{name: v}),
    )


def tow_field(name: str) -> tuple[Callable[[Scenario], Any], Putter]:
    """get and put of a TowSpec field (``scenario_from_values`` sets a group of them at once)."""
    return (
        lambda sc: getattr(sc.tow, name),
        lambda sc, v, _: replace(sc, tow=replace(sc.tow, **{name: v})),
    )
