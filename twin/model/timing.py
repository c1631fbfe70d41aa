"""The real cell's timing: measurement latency, transport delay and the drives' response.

A real cell is slower than an ideal one (design.md §5, §6). Three effects, each a field here:

* **Measurement latency** ``latency_ms``: from a photogrammetry exposure to the moment its pose
  reaches the controller (image processing in the sensor, transfer, pose fit), at the physics
  step's resolution (10 ms). The stage and joint encoders have none.
* **Transport delay** ``transport_ms``: from the controller's command to the drives (the robot
  controller's streaming interface buffers a command before its servo loop takes it).
* **Drive response** (``arm``, ``cranks``, ``stage``): each joint's velocity follows its command as
  a first-order lag of time constant ``tau_s``, its acceleration capped at ``accel_max``.

Two profiles. ``ideal``: none of it (the twin as it was first built: the sensor's pose in the same
sample, every joint at its commanded speed at once). ``cell``: our figures for a cell of this
class. They are engineering estimates, not vendor data: 30 ms of latency for a C-Track-class bar
(it exposes at about 30 Hz and delivers each pose after processing it on its controller and
sending it over Ethernet, about one frame period later; we take the low end of the plausible
range because the paper's own experiment ran its leader PD with the experiment gains, whose
loop the twin finds at the edge of stability with 40 ms: radius 0.995); 10 ms of transport for an
M-20iA-class controller taking external velocity set-points on a streaming interface (a few
milliseconds of interpolation cycles, at the physics step's resolution); drives answering with
time constants of 15-20 ms (velocity-loop bandwidths of about 8-10 Hz) and accelerations that let
each arm joint reach its rated speed in 0.2 s. A user sets any of them (design.md §12).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from twin.model.control_interval import PHYSICS_DT
from twin.model.errors import ScenarioError, shown
from twin.model.ranges import NumberRange

__all__ = [
    "PHYSICS_STEP_MS",
    "LATENCY_MS_RANGE",
    "TRANSPORT_MS_RANGE",
    "TAU_RANGE_S",
    "ACCEL_RANGE",
    "DriveResponse",
    "TimingProfile",
    "TIMING_PROFILES",
    "timing_profile",
]

PHYSICS_STEP_MS = round(PHYSICS_DT * 1e3)
"""Physics step [ms]: the resolution of every delay."""
LATENCY_MS_RANGE = NumberRange(0, 600, "ms")
"""Accepted measurement latency (a multiple of the physics step)."""
TRANSPORT_MS_RANGE = NumberRange(0, 100, "ms")
"""Accepted transport delay (a multiple of the physics step)."""
TAU_RANGE_S = NumberRange(0.0, 0.2, "s")
"""Accepted drive time constant (0: the velocity follows at once)."""
ACCEL_RANGE = NumberRange(0.1, 1.0e4, "rad/s^2")
"""Accepted acceleration caps (1e4: in effect none)."""


def _delay(name: str, value: float, rng: NumberRange) -> int:
    rng.check(name, value)
    if abs(value / PHYSICS_STEP_MS - round(value / PHYSICS_STEP_MS)) > 1e-9:
        raise ScenarioError(
            name,
            f"{name} must be a multiple of the {PHYSICS_STEP_MS} ms physics step, got {shown(value)}",
        )
    return int(round(value))


@dataclass(frozen=True)
class DriveResponse:
    """How a group of joints answers a velocity command."""

    tau_s: float = 0.0
    """Time constant of the first-order velocity lag [s] (0: none)."""
    accel_max: tuple[float, ...] = ()
    """Acceleration cap per joint [rad/s^2] (empty: none)."""

    def __post_init__(self) -> None:
        TAU_RANGE_S.check("tau_s", self.tau_s)
        for a in self.accel_max:
            ACCEL_RANGE.check("accel_max", a)

    @property
    def ideal(self) -> bool:
        """The joints follow their commands at once."""
        return self.tau_s == 0.0 and not self.accel_max


@dataclass(frozen=True)
class TimingProfile:
    """The timing of the loop between the sensor, the controller and the drives."""

    name: str = "ideal"
    """'ideal', 'cell', or 'custom' once a figure was changed."""
    latency_ms: int = 0
    """Measurement latency, exposure to controller [ms] (a multiple of 10)."""
    transport_ms: int = 0
    """Controller to drives [ms] (a multiple of 10)."""
    arm: DriveResponse = field(default_factory=DriveResponse)
    """The arm's six joints."""
    cranks: DriveResponse = field(default_factory=DriveResponse)
    """The 6-RSS cranks."""
    stage: DriveResponse = field(default_factory=DriveResponse)
    """The rotary stage."""

    def __post_init__(self) -> None:
        _delay("latency_ms", self.latency_ms, LATENCY_MS_RANGE)
        _delay("transport_ms", self.transport_ms, TRANSPORT_MS_RANGE)
        for n, d in (("arm", self.arm), ("cranks", self.cranks), ("stage", self.stage)):
            if d.accel_max and len(d.accel_max) != {"arm": 6, "cranks": 6, "stage": 1}[n]:
                raise ScenarioError("timing", f"timing: {n} needs one acceleration cap per joint")

    @property
    def drives_ideal(self) -> bool:
        """No transport delay and no drive dynamics."""
        return self.transport_ms == 0 and self.arm.ideal and self.cranks.ideal and self.stage.ideal

    def with_changes(self, **changes: Any) -> TimingProfile:
        """The profile with some figures changed: named 'custom' unless nothing changed."""
        new = replace(self, **changes)
        return new if new == self else replace(new, name="custom")

    def as_dict(self) -> dict[str, Any]:
        """summary.json's ``scenario.timing``."""
        return {
            "profile": self.name,
            "latency_ms": self.latency_ms,
            "transport_ms": self.transport_ms,
            **{
                f"{n}_tau_ms": round(d.tau_s * 1e3, 6)
                for n, d in (("arm", self.arm), ("cranks", self.cranks), ("stage", self.stage))
            },
            **{
                f"{n}_accel_max_rad_s2": list(d.accel_max) or None
                for n, d in (("arm", self.arm), ("cranks", self.cranks), ("stage", self.stage))
            },
        }


def _deg(values: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(round(math.radians(v), 6) for v in values)


TIMING_PROFILES = {
    "ideal": TimingProfile(),
    "cell": TimingProfile(
        name="cell",
        latency_ms=30,
        transport_ms=10,
        # M-20iA class: each joint reaches its rated speed (195, 175, 180, 360, 360, 550 deg/s)
        # in 0.2 s, as arms of this size do with a light tool (the head is far below the 20 kg
        # payload). With 0.4 s PBLF-FF's course RMSE on the semicircle rises from 0.24 to
        # 0.53 mm in y (measured): the fillets ask for short bursts of wrist acceleration.
        arm=DriveResponse(0.020, _deg((975, 875, 900, 1800, 1800, 2750))),
        # The 6-RSS cranks: small drives, quick, 20 rad/s^2 (1.5 rad/s top in 0.1 s).
        cranks=DriveResponse(0.015, (20.0,) * 6),
        # The rotary stage under the mandrel's inertia.
        stage=DriveResponse(0.015, (5.0,)),
    ),
}
"""The two profiles: today's ideal timing, and a real cell's (the default)."""


def timing_profile(name: str) -> TimingProfile:
    """A profile by name; ``ScenarioError`` naming the choices otherwise."""
    if name not in TIMING_PROFILES:
        raise ScenarioError(
            "timing",
            f"unknown timing profile {shown(name)}; choose one of {', '.join(TIMING_PROFILES)}",
        )
    return TIMING_PROFILES[name]
