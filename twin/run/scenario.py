"""A scenario: everything one run needs, as a validated value; and the paper's presets.

The command line, the web page, the benchmarks and the examples all build a ``Scenario`` and hand
it to the same functions (``twin.run.build``). Every numeric field has its documented range
(design.md §12), taken from where the quantity lives (the sensor, the injected errors, the loop);
a value outside it raises ``RangeError`` naming the field. Nothing is clamped.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

from planner.courses import PAPER_SPEED
from twin.control.gains import Gains, gains_preset
from twin.control.registry import METHOD_KEYS, method_info
from twin.model.control_interval import CONTROL_DT, DEFAULT_JOINT_MOTION, JOINT_MOTIONS
from twin.model.errors import ScenarioError, shown
from twin.model.injection import ARM_ERROR_MM, CALIB_SHIFT_MM, CALIB_TURN_DEG
from twin.model.ranges import NumberRange
from twin.model.timing import LATENCY_MS_RANGE, PHYSICS_STEP_MS, TIMING_PROFILES, TimingProfile
from twin.model.tow import TowSpec
from twin.run.loop import HOLD_RANGE, SETTLE_RANGE
from twin.sensing.sensor import DROPOUT_RANGE, NOISE_SCALE_RANGE

__all__ = [
    "Scenario",
    "PRESETS",
    "SEED_RANGE",
    "DURATION_RANGE",
    "CALIB_AXES",
    "field_range",
    "MANDREL_UNITS",
    "SPEED_RANGE",
    "DEFAULT_SPEED_MM_S",
    "DEFAULT_TIMING",
    "PLY_RANGE",
]

SEED_RANGE = NumberRange(0, 2**32 - 1, integer=True)
"""Accepted seeds (numpy's generators take any non-negative integer; 32 bits are plenty)."""
DURATION_RANGE = NumberRange(0.0, 3600.0, "s", lo_open=True)
"""Accepted course cut: longer than an hour of course is a study, not a run."""
CALIB_AXES = ("dx", "dy", "dz", "rx", "ry", "rz")
"""Components of the serial-base error: translations [mm] along F_pb, rotations [deg]."""
MANDREL_UNITS = ("mm", "m")
"""Length units a mandrel file may be in."""
SPEED_RANGE = NumberRange(1.0, 100.0, "mm/s")
"""Accepted course speed of built-in and section courses (100 mm/s: the trajectory limit)."""
DEFAULT_SPEED_MM_S = PAPER_SPEED * 1e3
"""The speed of a built-in or section course while the scenario sets none [mm/s]."""
PLY_RANGE = NumberRange(1, 20, "courses", integer=True)
"""Courses of a ply (design.md §8)."""
DEFAULT_TIMING = "cell"
"""The timing profile of a scenario that names none: a real cell's (design.md §5)."""


def _ranged(default: Any, rng: NumberRange) -> Any:
    return field(default=default, metadata={"range": rng})


@dataclass(frozen=True)
class Scenario:
    """One run's settings. Units as the field names say; ranges in ``field_range``."""

    preset: str | None = None
    """Preset it started from (``paper-sim``, ``paper-exp``) or None."""
    trajectory: str = "semicircle"
    """Built-in course name or a .csv/.json path."""
    mandrel: str = "d_prism"
    """Built-in mandrel name, a mesh path, or 'none'."""
    mandrel_units: str = "mm"
    """Length unit of a mandrel file: 'mm' or 'm'."""
    methods: tuple[str, ...] = METHOD_KEYS
    """Methods to run (registry keys), in order."""
    calib_error_mm_deg: tuple[float, ...] = (0.0,) * 6
    """Serial base error dx, dy, dz [mm], rx, ry, rz [deg] (design.md §4)."""
    arm_error_mm: float = _ranged(0.0, ARM_ERROR_MM)
    """Scale of the arm's kinematic error [mm]."""
    noise_scale: float = _ranged(1.0, NOISE_SCALE_RANGE)
    """Multiplies the photogrammetry pixel noise [-]."""
    timing: TimingProfile = field(default_factory=lambda: TIMING_PROFILES[DEFAULT_TIMING])
    """Measurement latency, transport delay and drive response of the true cell."""
    controller_latency_ms: int | None = _ranged(None, LATENCY_MS_RANGE)
    """The latency the controllers are configured for [ms] (None: the timing's own, as a cell's
    commissioning would measure it); set it apart to study a wrong setting."""
    speed_mm_s: float | None = _ranged(None, SPEED_RANGE)
    """Course speed of a built-in or section course [mm/s] (None: the course's own, 20 mm/s)."""
    tow: TowSpec = field(default_factory=TowSpec)
    """Tow, roller and placement tolerances."""
    ply: int = _ranged(1, PLY_RANGE)
    """Courses laid side by side, each one tow width across from the last (1: one course)."""
    dropout: float = _ranged(0.0, DROPOUT_RANGE)
    """Probability of losing an object's measurement per sample [-]."""
    seed: int = _ranged(0, SEED_RANGE)
    """Seed of every random draw."""
    gains: Gains = field(default_factory=Gains)
    """The controller gains that run (a preset's, or edited)."""
    duration_s: float | None = _ranged(None, DURATION_RANGE)
    """Cut the course after this many seconds (None: the whole course)."""
    joint_motion: str = DEFAULT_JOINT_MOTION
    """How the plant's physics steps move the joints: ``kinematic`` (by their velocities) or
    ``pybullet`` (its velocity motors and solver, within 1e-5 rad of it; design.md §5)."""
    settle_s: float = _ranged(3.0, SETTLE_RANGE)
    """Settle phase [s]."""
    hold_s: float = _ranged(3.0, HOLD_RANGE)
    """Hold phase [s]; its last second gives the steady error."""

    def __post_init__(self) -> None:
        for f in fields(self):
            rng = f.metadata.get("range")
            value = getattr(self, f.name)
            if rng is not None and value is not None:
                rng.check(f.name, value)
        c = self.calib_error_mm_deg
        if len(c) != 6:
            raise ScenarioError(
                "calib_error_mm_deg", f"calib_error_mm_deg needs 6 values, got {len(c)}"
            )
        for i, v in enumerate(c):
            (CALIB_SHIFT_MM if i < 3 else CALIB_TURN_DEG).check(CALIB_AXES[i], v)
        cl = self.controller_latency_ms
        if cl is not None and cl % PHYSICS_STEP_MS:
            raise ScenarioError(
                "controller_latency_ms",
                f"controller_latency_ms must be a multiple of {PHYSICS_STEP_MS} ms (the physics "
                f"step, as the latency itself), got {cl}",
            )
        if not self.methods:
            raise ScenarioError("methods", "methods: name at least one method")
        for m in self.methods:
            method_info(m)
        if len(set(self.methods)) != len(self.methods):
            raise ScenarioError("methods", f"methods: {', '.join(self.methods)} repeats a method")
        if self.mandrel_units not in MANDREL_UNITS:
            raise ScenarioError(
                "mandrel_units",
                f"mandrel_units must be mm or m, got {shown(self.mandrel_units)}",
            )
        if not isinstance(self.gains, Gains):
            raise ScenarioError("gains", f"gains must be a Gains, got {type(self.gains).__name__}")
        if self.ply > 1 and self.mandrel in ("", "none"):
            raise ScenarioError("ply", "ply: a ply is laid on a mandrel; choose one (or ply 1)")
        if not isinstance(self.tow, TowSpec):
            raise ScenarioError("tow", f"tow must be a TowSpec, got {type(self.tow).__name__}")
        if self.joint_motion not in JOINT_MOTIONS:
            raise ScenarioError(
                "joint_motion",
                f"joint_motion must be {' or '.join(JOINT_MOTIONS)}, got {shown(self.joint_motion)}",
            )
        if not isinstance(self.timing, TimingProfile):
            raise ScenarioError(
                "timing", f"timing must be a TimingProfile, got {type(self.timing).__name__}"
            )

    @property
    def assumed_latency_ms(self) -> int:
        """The latency the controllers are configured for [ms]."""
        if self.controller_latency_ms is None:
            return self.timing.latency_ms
        return int(self.controller_latency_ms)

    def course_samples(self, n: int) -> int:
        """How many of a course's ``n`` samples run: all of them, or those up to the course
        length ``duration_s`` (at least 2)."""
        if self.duration_s is None:
            return n
        return max(2, min(n, round(self.duration_s / CONTROL_DT) + 1))

    @staticmethod
    def from_preset(name: str, **overrides: Any) -> Scenario:
        """The preset's scenario, with fields overridden (``ScenarioError`` for an unknown name)."""
        if name not in PRESETS:
            raise ScenarioError(
                "preset", f"unknown preset {shown(name)}; choose one of {', '.join(PRESETS)}"
            )
        return replace(Scenario(preset=name, **PRESETS[name]), **overrides)


def field_range(name: str) -> NumberRange:
    """The documented range of a numeric Scenario field (for help texts and widgets)."""
    for f in fields(Scenario):
        if f.name == name and "range" in f.metadata:
            rng: NumberRange = f.metadata["range"]
            return rng
    raise KeyError(name)


PRESETS: dict[str, dict[str, Any]] = {
    # Table 2's simulation: semicircle, dx = dy = 20 mm, simulation gains.
    # The paper's simulation has no latency or drive dynamics: ideal timing.
    "paper-sim": {
        "trajectory": "semicircle",
        "mandrel": "d_prism",
        "calib_error_mm_deg": (20.0, 20.0, 0.0, 0.0, 0.0, 0.0),
        "gains": gains_preset("sim"),
        "timing": TIMING_PROFILES["ideal"],
    },
    # Table 4's experiment: Y-shape, experiment gains, a real cell's errors and timing (see
    # docs/results.md). The paper gives no speed; 2 mm/s is where the published PBLF's largest
    # relative position error comes closest to the paper's 1.8 mm (python -m docs.exp_speed_search).
    "paper-exp": {
        "trajectory": "y_shape",
        "mandrel": "y_shape",
        "calib_error_mm_deg": (0.5, -0.4, 0.3, 0.02, -0.02, 0.03),
        "arm_error_mm": 0.3,
        "gains": gains_preset("exp"),
        "timing": TIMING_PROFILES["cell"],
        "speed_mm_s": 2.0,
    },
}
"""Scenario presets (field values); explicit settings override them."""
