"""The model: frames, the cell's numbers, injected errors, pose errors, ranges, the time step.

Layer 1 of the twin (design.md §13): plain numpy, no simulator, no GUI. Everything above reads
the cell from here; the true cell is derived here from the nominal one (``true_cell``).
"""

from twin.model.cell import Cell, nominal_cell
from twin.model.cell_frames import T_pe_ref, follower_setpoint, relative_pose
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import (
    CellConfigError,
    CourseError,
    JointLimitError,
    KinematicsError,
    MeshError,
    PlantError,
    RangeError,
    ScenarioError,
    SingularityError,
    TwinError,
    WorkspaceError,
    shown,
)
from twin.model.injection import ArmKinematicError, CalibrationError, random_arm_error, true_cell
from twin.model.pose_error import AXES, MM_DEG, pose_error, pose_error_mm_deg
from twin.model.ranges import NumberRange

__all__ = [
    "Cell",
    "nominal_cell",
    "T_pe_ref",
    "follower_setpoint",
    "relative_pose",
    "CONTROL_DT",
    "CellConfigError",
    "CourseError",
    "JointLimitError",
    "KinematicsError",
    "MeshError",
    "PlantError",
    "RangeError",
    "ScenarioError",
    "SingularityError",
    "TwinError",
    "WorkspaceError",
    "shown",
    "ArmKinematicError",
    "CalibrationError",
    "random_arm_error",
    "true_cell",
    "AXES",
    "MM_DEG",
    "pose_error",
    "pose_error_mm_deg",
    "NumberRange",
]
