"""Contacts and clearances: closest points between the arm and every other body (design.md §5).

Contact response is off between every pair of bodies (the twin is kinematic): a head driven into
the mandrel is reported here, not pushed back by a force that would fight the servos. pybullet
measures a closest-point distance between the collision margins around the two shapes, so the
plant gives each shape's margin back (``getDynamicsInfo``'s, a box's being inside the box): the
contacts and the feasibility's clearances (``closest_distances``) are the shapes' own distances.
The plant's construction asks ``COLLISION_MARGIN_M`` of the robots' links; pybullet applies it to
the fixed bases only, the links, rods and mandrel keeping its 1 mm.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from twin.plant.bullet import pybullet
from twin.plant.joint_motion import JointMotion

__all__ = ["COLLISION_MARGIN_M", "Contact", "Contacts"]

Vec = NDArray[np.float64]

COLLISION_MARGIN_M = 1e-6
"""The collision margin asked of the robots' links [m] (pybullet's default for meshes is 1 mm;
it takes effect on the fixed bases only, design.md §5)."""

_ARM_LINKS = ("base", *(f"link{i}" for i in range(1, 7)), "head")
"""The arm's link names by pybullet link index + 1 (the base is -1)."""


class Contact(NamedTuple):
    """A closest-point pair between two bodies (negative distance = penetration)."""

    body_a: str
    """First body, with link: ``follower/head``."""
    body_b: str
    """Second body, with link: ``mandrel``."""
    distance: float
    """Signed distance [m]."""
    point_a_pb: Vec
    """(3,) closest point on a, F_pb [m]."""


class Contacts(JointMotion):
    """The plant's closest-point queries between the arm and everything else (a base of
    ``Plant``)."""

    # Set by the plant's construction (twin/plant/plant.py).
    _names: dict[int, str]
    """Body id -> name."""
    _obstacles: set[int]
    """The obstacle boxes a study added."""
    _margins: dict[tuple[int, int], float]
    """(body, link) -> collision margin [m], asked of pybullet once."""

    def contacts(self, distance_m: float = 0.0) -> list[Contact]:
        """Closest-point pairs closer than distance_m [m] between the arm and everything else.

        Pairs: every arm link (head included) against the mandrel, the platform/stage, the rods and
        the leader base. Negative distance = penetration; the head's roller touching the mandrel
        shows as a distance near 0.
        """
        out = []
        for other, points in self._closest_points(distance_m):
            for pt in points:
                la, ma, d = self._true_distance(other, pt)
                if d > distance_m:
                    continue
                # pybullet's point lies on the arm link's margin; the link's own surface is ma
                # further along the normal (which points from the other body to the arm).
                on_arm = np.asarray(pt[5], dtype=float) + ma * np.asarray(pt[7], dtype=float)
                out.append(Contact(self._follower_link(la), self._names[other], d, on_arm))
        return out

    def closest_distances(self, distance_m: float = 0.0) -> dict[tuple[str, str], float]:
        """The least signed distance [m] of each (arm link, other body) pair closer than
        distance_m, the pairs of ``contacts`` (negative = penetration).

        What the feasibility sweep needs, without a ``Contact`` per point: a link digging into a
        mandrel gives some thousand points per query.
        """
        out: dict[tuple[str, str], float] = {}
        for other, points in self._closest_points(distance_m):
            least: dict[int, float] = {}
            for pt in points:
                la, _, d = self._true_distance(other, pt)
                if d <= distance_m and d < least.get(la, math.inf):
                    least[la] = d
            for la, d in least.items():
                out[(self._follower_link(la), self._names[other])] = d
        return out

    def _true_distance(self, other: int, pt: tuple[Any, ...]) -> tuple[int, float, float]:
        """(arm link, its margin [m], the distance [m]) of one of pybullet's closest points
        between the arm and another body, the shapes' margins given back: pybullet measures
        between the margins around the two shapes (design.md §5)."""
        la = int(pt[3])
        ma = self._margin(self.arm, la)
        return la, ma, float(pt[8]) + ma + self._margin(other, int(pt[4]))

    def _margin(self, body: int, link: int) -> float:
        """The collision margin pybullet keeps around a body's link [m]: 1 um on the fixed bases,
        1 mm on the links, the rods and the mandrel, none on an obstacle box (a box's margin lies
        inside it)."""
        if body in self._obstacles:
            return 0.0
        key = (body, link)
        m = self._margins.get(key)
        if m is None:
            m = float(pybullet.getDynamicsInfo(body, link, physicsClientId=self._cid)[-1])
            self._margins[key] = m
        return m

    def _closest_points(self, distance_m: float) -> list[tuple[int, tuple[Any, ...]]]:
        """pybullet's closest points between the arm and each other body, per body."""
        self._ensure_placed()
        others = [self.platform, self.rss_base, *self.rods]
        if self.mandrel is not None:
            others.append(self.mandrel)
        return [
            (o, pybullet.getClosestPoints(self.arm, o, distance_m, physicsClientId=self._cid))
            for o in others
        ]

    @staticmethod
    def _follower_link(link: int) -> str:
        """The arm's link name of a pybullet link index (-1 = the base)."""
        return f"follower/{_ARM_LINKS[link + 1] if link + 1 < len(_ARM_LINKS) else link}"
