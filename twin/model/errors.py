"""Domain exceptions: one base class, one subclass per kind of problem.

Every message says what is wrong, where (leg, joint, file, line, field) and how to fix it. The
faces (CLI, web twin) catch ``TwinError`` and show its message; anything else is a bug.
"""

from __future__ import annotations

__all__ = [
    "TwinError",
    "CellConfigError",
    "KinematicsError",
    "WorkspaceError",
    "SingularityError",
    "JointLimitError",
    "PlantError",
    "MeshError",
]


class TwinError(Exception):
    """Base of every error the twin raises on purpose (bad input, unreachable request)."""


class CellConfigError(TwinError, ValueError):
    """A cell description (geometry, limits, sensor) is invalid; the message names the field."""


class KinematicsError(TwinError):
    """A kinematic request has no valid answer."""


class WorkspaceError(KinematicsError):
    """The requested pose is outside a robot's workspace (the message names the leg or joint)."""


class SingularityError(KinematicsError):
    """The request sits at or too near a singular configuration."""


class JointLimitError(KinematicsError):
    """A joint would leave its position range (the message names the joint and the limit)."""


class PlantError(TwinError):
    """The plant was asked something it cannot do (unknown joint, wrong array shape)."""


class MeshError(TwinError, ValueError):
    """A mesh is empty, degenerate, non-finite, absurdly sized or too large."""
