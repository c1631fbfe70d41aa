"""What sensing may read of the plant: a small read-only protocol (design.md §6, §13).

The photogrammetry sensor and the observer need the physics of measuring (where the reflectors
truly are, whether a line of sight is clear) and the encoders. They take any object with these
methods, so sensing imports no simulator: ``twin.plant.Plant`` satisfies the protocol, and so
would a recorded cell or a test double.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["PlantView", "RayHitsView"]

Vec = NDArray[np.float64]


class RayHitsView(Protocol):
    """The part of a ray query's answer that sensing uses."""

    @property
    def hit(self) -> NDArray[np.bool_]:
        """(N,) True where something lies on the segment."""
        ...


class PlantView(Protocol):
    """Read-only access to a simulated (or recorded) cell: true poses, ray tests, encoders."""

    def T_pb_pe(self) -> Vec:
        """(4, 4) true platform pose in F_pb."""
        ...

    def T_pb_se(self) -> Vec:
        """(4, 4) true head tip pose in F_pb."""
        ...

    def stage_theta(self) -> float:
        """True stage angle [rad]; the observer turns it into an encoder reading."""
        ...

    def arm_q(self) -> Vec:
        """(6,) arm joint encoders [rad]."""
        ...

    def crank_q(self) -> Vec:
        """(6,) crank encoders [rad]."""
        ...

    def ray_test(self, from_pb: ArrayLike, to_pb: ArrayLike) -> RayHitsView:
        """Batched segments from_pb (N, 3) -> to_pb (N, 3) [m] in F_pb against every body."""
        ...

    def lines_blocked(self, from_pb: ArrayLike, to_pb: ArrayLike) -> NDArray[np.bool_]:
        """(N,) whether something lies on each segment: ``ray_test(from_pb, to_pb).hit``, which
        a plant may answer more cheaply (the sensor asks only this)."""
        ...
