"""The control interval and the physics step: the constants that every default reads (design.md §10).

The photogrammetry bar samples at most every 30 ms; the loop, the planner's resampling, the
filters and the web page's pacing run on that grid. The plant steps physics three times per
interval (10 ms), and every delay of the timing model (design.md §5) is counted in those steps.
"""

from __future__ import annotations

__all__ = ["CONTROL_DT", "PHYSICS_SUBSTEPS", "PHYSICS_DT", "JOINT_MOTIONS", "DEFAULT_JOINT_MOTION"]

CONTROL_DT = 0.03
"""Control interval [s]: the photogrammetry sensor's fastest sample."""
PHYSICS_SUBSTEPS = 3
"""Physics steps per control interval."""
PHYSICS_DT = CONTROL_DT / PHYSICS_SUBSTEPS
"""Physics step [s] (10 ms): the resolution of latencies and transport delays."""
JOINT_MOTIONS = ("kinematic", "pybullet")
"""How a physics step moves the joints (design.md §5): by their velocities times the step, or by
pybullet's velocity motors and multibody solver."""
DEFAULT_JOINT_MOTION = "kinematic"
"""The joint motion of every run unless a scenario says otherwise."""
