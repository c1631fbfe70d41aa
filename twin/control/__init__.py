"""Control: the leader's PD, the four coordination methods, their gains and stability check.

Layer 5 of the twin (design.md §13): built on the nominal cell, the kinematics and what sensing
observes; never on the simulator (importing this package loads neither pybullet nor viser).
"""

from twin.control.gains import (
    GAIN_PRESETS,
    GAIN_RANGE,
    Gains,
    gain_names,
    gains_preset,
    preset_name,
)
from twin.control.leader import LeaderCommand, LeaderPD
from twin.control.method import Command, FollowerCommand, Method, MethodInfo, SetPoint
from twin.control.nonc import NonC, NonCFollower
from twin.control.pblf import J_w, Pblf, PBPTFollower
from twin.control.pblf_ff import PblfFF, frame_increment
from twin.control.registry import METHOD_KEYS, METHODS, build_method, method_info
from twin.control.sots import Sots, SotsOffsets, sots_offsets
from twin.control.stability import StabilityReport, stability_at_home, stability_check

__all__ = [
    "GAIN_PRESETS",
    "GAIN_RANGE",
    "Gains",
    "gain_names",
    "gains_preset",
    "preset_name",
    "LeaderCommand",
    "LeaderPD",
    "Command",
    "FollowerCommand",
    "Method",
    "MethodInfo",
    "SetPoint",
    "NonC",
    "NonCFollower",
    "J_w",
    "Pblf",
    "PBPTFollower",
    "PblfFF",
    "frame_increment",
    "METHOD_KEYS",
    "METHODS",
    "build_method",
    "method_info",
    "Sots",
    "SotsOffsets",
    "sots_offsets",
    "StabilityReport",
    "stability_at_home",
    "stability_check",
]
