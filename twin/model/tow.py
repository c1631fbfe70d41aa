"""The tow, the roller and what the laid tow must meet (design.md §10, placement quality).

A fiber placement head presses one tow (a slit tape of carbon fibre) onto the part under a
compaction roller carried on a short stroke. What decides a good ply is where the tow lands on the
surface and how the roller sits on it, not the head's pose error in F_ref; these figures turn one
into the other:

* the tow width: neighbouring courses of a ply are laid one tow width apart, so a lateral error of
  the tow makes a gap or an overlap with its neighbour;
* the roller width: a roller tilted about the course direction by t presses one edge
  (roller_width / 2) sin t harder than the middle and lifts the other;
* the compaction stroke: the roller rides on an actuator that takes up a normal deviation of the
  head within +-stroke / 2 of its mid position; beyond it the roller lifts off the part (above) or
  the head drives into it (below).

Defaults: a 1/4 in (6.35 mm) tow, the commonest AFP tow width; a 12.7 mm roller; a 4 mm stroke (so
+-2 mm of normal deviation is absorbed); lateral tolerance +-0.76 mm (0.03 in), fiber angle +-2 deg
and gap and overlap tolerances of 0.76 mm each, figures of the kind aerospace ply specifications
use; roller tilt +-3 deg (a 12.7 mm roller then presses one edge 0.33 mm harder). Every one is
settable (design.md §12); a tow wider than the roller is refused (the roller must press all of it).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from twin.model.errors import ScenarioError
from twin.model.ranges import NumberRange

__all__ = ["TowSpec", "tow_range"]


def _r(default: float, lo: float, hi: float, unit: str, lo_open: bool = True) -> Any:
    return field(default=default, metadata={"range": NumberRange(lo, hi, unit, lo_open=lo_open)})


@dataclass(frozen=True)
class TowSpec:
    """Tow, roller and placement tolerances [mm, deg]."""

    tow_width_mm: float = _r(6.35, 0.0, 100.0, "mm")
    """Width of the tow [mm]; neighbouring courses of a ply are this far apart."""
    roller_width_mm: float = _r(12.7, 0.0, 200.0, "mm")
    """Width of the compaction roller [mm]."""
    compaction_stroke_mm: float = _r(4.0, 0.0, 50.0, "mm")
    """Travel of the roller's actuator [mm]: normal deviations within +-stroke / 2 are absorbed."""
    lateral_tol_mm: float = _r(0.76, 0.0, 20.0, "mm")
    """Allowed lateral deviation of the tow's centre line, each way [mm]."""
    fiber_angle_tol_deg: float = _r(2.0, 0.0, 45.0, "deg")
    """Allowed deviation of the fibre direction about the surface normal, each way [deg]."""
    tilt_tol_deg: float = _r(3.0, 0.0, 45.0, "deg")
    """Allowed roller tilt about the course direction, each way [deg]."""
    gap_tol_mm: float = _r(0.76, 0.0, 20.0, "mm", lo_open=False)
    """Largest allowed gap between neighbouring tows of a ply [mm]."""
    overlap_tol_mm: float = _r(0.76, 0.0, 20.0, "mm", lo_open=False)
    """Largest allowed overlap of neighbouring tows of a ply [mm]."""

    def __post_init__(self) -> None:
        for f in fields(self):
            f.metadata["range"].check(f.name, getattr(self, f.name))
        if self.tow_width_mm > self.roller_width_mm:
            raise ScenarioError(
                "tow_width_mm",
                f"tow_width_mm {self.tow_width_mm:g} mm is wider than the "
                f"{self.roller_width_mm:g} mm roller, which must press the whole tow; narrow the "
                "tow or widen the roller",
            )

    @property
    def normal_tol_mm(self) -> float:
        """Normal deviation the stroke absorbs, each way [mm]."""
        return self.compaction_stroke_mm / 2.0

    def edge_press_mm(self, tilt_rad: float) -> float:
        """How much harder one roller edge presses than the middle at this tilt [mm]."""
        return self.roller_width_mm / 2.0 * abs(math.sin(tilt_rad))

    def as_dict(self) -> dict[str, float]:
        """summary.json's ``scenario.tow``."""
        return asdict(self)


def tow_range(name: str) -> NumberRange:
    """The documented range of a TowSpec field."""
    for f in fields(TowSpec):
        if f.name == name:
            rng: NumberRange = f.metadata["range"]
            return rng
    raise KeyError(name)
