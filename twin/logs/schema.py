"""The cell log format (schema 1): what a cell records at its sensor rate, topic by topic.

A cell log is an MCAP file of JSON messages (each channel's schema a JSON schema under the name
given here) or, for labs that export their tracker's data as text, one wide CSV file of the same
fields (``twin.logs.csv_layout``). The twin writes exactly this format from its runs, and reads
logs of a real cell in it (design.md §17; the user guide's file formats page). Units are SI:
metres, radians, seconds; poses are positions and xyzw quaternions.

Topics of a cell:

* ``/cell/header`` (one message, at the start): the log's schema, the course and the mandrel it
  lays, the nominal cell it was made on, the control and sensor periods, when the course starts;
* ``/cell/measurement`` (each photogrammetry sample): its sequence number, exposure and arrival
  times, and per tracked object (``platform``, ``head``) its pose in the sensor's frame F_ps (null
  when it was not measured) and which of its reflectors were seen;
* ``/cell/joints`` (each control sample): both robots' encoders read and velocity commands sent
  at that instant: the leader's (the 6-RSS cranks and the rotary stage) and the follower's (the
  arm's six joints).

A log the twin records adds what only a simulation knows, for viewers and checks: ``/tf``
(``foxglove.FrameTransforms``: the true, measured, desired and commanded frames),
``/measurement/platform`` and ``/measurement/head`` (``foxglove.PoseInFrame``), and
``/twin/errors`` (the true relative error and the tow's placement deviations).
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "LOG_SCHEMA",
    "TOPICS",
    "CELL_TOPICS",
    "OBJECTS",
    "HEADER",
    "MEASUREMENT",
    "JOINTS",
    "TWIN_ERRORS",
    "SCHEMAS",
    "METADATA_SCENARIO",
]

LOG_SCHEMA = 1
"""Version of the cell log format."""
OBJECTS = ("platform", "head")
"""The tracked objects, in the order every log lists them."""

HEADER = "/cell/header"
MEASUREMENT = "/cell/measurement"
JOINTS = "/cell/joints"
TWIN_ERRORS = "/twin/errors"
TF = "/tf"
POSE_TOPICS = {o: f"/measurement/{o}" for o in OBJECTS}
CELL_TOPICS = (HEADER, MEASUREMENT, JOINTS)
"""What a cell log must hold (a real cell's logs hold only these)."""
METADATA_SCENARIO = "afp-twin scenario"
"""The MCAP metadata record holding the scenario file of a run the twin recorded."""


def _number(description: str) -> dict[str, Any]:
    return {"type": "number", "description": description}


def _numbers(n: int, description: str) -> dict[str, Any]:
    return {
        "type": "array",
        "items": {"type": "number"},
        "minItems": n,
        "maxItems": n,
        "description": description,
    }


_VECTOR3 = {
    "title": "foxglove.Vector3",
    "type": "object",
    "properties": {a: _number(f"{a} [m]") for a in "xyz"},
    "required": ["x", "y", "z"],
}
_QUATERNION = {
    "title": "foxglove.Quaternion",
    "type": "object",
    "properties": {a: _number(f"{a} of a unit quaternion") for a in "xyzw"},
    "required": ["x", "y", "z", "w"],
}
_POSE = {
    "title": "foxglove.Pose",
    "type": "object",
    "properties": {"position": _VECTOR3, "orientation": _QUATERNION},
    "required": ["position", "orientation"],
}
_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
    "required": ["sec", "nsec"],
}

FRAME_TRANSFORM = {
    "title": "foxglove.FrameTransform",
    "description": "Where a child frame is in its parent frame.",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _VECTOR3,
        "rotation": _QUATERNION,
    },
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}
FRAME_TRANSFORMS = {
    "title": "foxglove.FrameTransforms",
    "description": "Several frame transforms of one instant.",
    "type": "object",
    "properties": {"transforms": {"type": "array", "items": FRAME_TRANSFORM}},
    "required": ["transforms"],
}
POSE_IN_FRAME = {
    "title": "foxglove.PoseInFrame",
    "description": "A pose measured in a frame at one instant.",
    "type": "object",
    "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE},
    "required": ["timestamp", "frame_id", "pose"],
}

_OBJECT = {
    "type": "object",
    "properties": {
        "pose": {"oneOf": [_POSE, {"type": "null"}], "description": "pose in F_ps, or null"},
        "seen": {
            "type": "array",
            "items": {"type": "boolean"},
            "description": "which of the object's reflectors both cameras saw",
        },
    },
    "required": ["pose", "seen"],
}

CELL_HEADER = {
    "title": "afp_twin.CellLogHeader",
    "description": "What the log is of: its schema, course, mandrel, cell and periods.",
    "type": "object",
    "properties": {
        "log_schema": {"type": "integer", "const": LOG_SCHEMA},
        "course": {"type": "string", "description": "a built-in course's name or a file name"},
        "mandrel": {"type": "string", "description": "a built-in mandrel's name, a file or none"},
        "cell": {"type": "string", "description": "the nominal cell the log was made on"},
        "control_period_s": _number("interval of the leader's and follower's messages [s]"),
        "sensor_period_s": _number("interval of the measurements [s]"),
        "course_start_s": _number("when the course starts, on the log's clock [s]"),
        "reflectors": {
            "type": "object",
            "properties": {o: {"type": "integer", "minimum": 1} for o in OBJECTS},
            "required": list(OBJECTS),
            "description": "reflectors per tracked object",
        },
        "method": {"type": ["string", "null"], "description": "the coordination method run"},
        "course_speed_mm_s": {
            "type": ["number", "null"],
            "description": "the speed a built-in course ran at [mm/s]; null: its own",
        },
        "course_length_s": {
            "type": ["number", "null"],
            "description": "how much of the course ran [s]; null: all of it",
        },
        "source": {"type": "string", "description": "what wrote the log"},
    },
    "required": [
        "log_schema",
        "course",
        "mandrel",
        "cell",
        "control_period_s",
        "sensor_period_s",
        "course_start_s",
        "reflectors",
        "source",
    ],
}
CELL_MEASUREMENT = {
    "title": "afp_twin.Measurement",
    "description": "One photogrammetry sample of both tracked objects.",
    "type": "object",
    "properties": {
        "seq": {"type": "integer", "minimum": 0},
        "exposure_time_s": _number("when the cameras exposed, on the log's clock [s]"),
        "arrival_time_s": _number("when the poses reached the controller [s]"),
        "objects": {
            "type": "object",
            "properties": {o: _OBJECT for o in OBJECTS},
            "required": list(OBJECTS),
        },
    },
    "required": ["seq", "exposure_time_s", "arrival_time_s", "objects"],
}
CELL_JOINTS = {
    "title": "afp_twin.Joints",
    "description": "Both robots' encoders and velocity commands at one control sample.",
    "type": "object",
    "properties": {
        "time_s": _number("when the encoders were read and the commands sent [s]"),
        "leader": {
            "type": "object",
            "properties": {
                "crank_command_rad_s": _numbers(6, "crank velocity commands [rad/s]"),
                "crank_encoder_rad": _numbers(6, "crank encoders [rad]"),
                "stage_command_rad_s": _number("stage velocity command [rad/s]"),
                "stage_encoder_rad": _number("stage encoder [rad]"),
            },
            "required": [
                "crank_command_rad_s",
                "crank_encoder_rad",
                "stage_command_rad_s",
                "stage_encoder_rad",
            ],
        },
        "follower": {
            "type": "object",
            "properties": {
                "joint_command_rad_s": _numbers(6, "arm joint velocity commands [rad/s]"),
                "joint_encoder_rad": _numbers(6, "arm joint encoders [rad]"),
            },
            "required": ["joint_command_rad_s", "joint_encoder_rad"],
        },
    },
    "required": ["time_s", "leader", "follower"],
}
RUN_ERRORS = {
    "title": "afp_twin.RunErrors",
    "description": "What only a simulation knows: the true relative error and the tow as laid.",
    "type": "object",
    "properties": {
        "time_s": _number("sample time [s]"),
        "phase": {"enum": ["settle", "course", "hold"]},
        "relative_error_mm_deg": _numbers(
            6, "desired minus true relative pose: x, y, z [mm], gamma, beta, alpha [deg]"
        ),
        "placement": {
            "oneOf": [
                {"type": "null"},
                {
                    "type": "object",
                    "additionalProperties": {"type": "number"},
                    "description": "the tow's deviations here [mm, deg], by quantity",
                },
            ]
        },
    },
    "required": ["time_s", "phase", "relative_error_mm_deg", "placement"],
}

TOPICS: dict[str, dict[str, Any]] = {
    HEADER: CELL_HEADER,
    MEASUREMENT: CELL_MEASUREMENT,
    JOINTS: CELL_JOINTS,
    TF: FRAME_TRANSFORMS,
    POSE_TOPICS["platform"]: POSE_IN_FRAME,
    POSE_TOPICS["head"]: POSE_IN_FRAME,
    TWIN_ERRORS: RUN_ERRORS,
}
"""Every topic and its schema (the schema's ``title`` is its name in the file)."""
SCHEMAS = {s["title"]: s for s in TOPICS.values()}
"""Every schema by its name."""
