"""Control: the leader's PD, the coordination methods and their registry, gains and stability checks.

Layer 5 of the twin (design.md §13): built on the nominal cell, the kinematics and what sensing
observes; never on the simulator (importing this package loads neither pybullet nor viser).
"""

from twin.control.gains import (
    GAIN_PRESETS,
    GAIN_RANGE,
    Gains,
    GainSpec,
    gain_names,
    gains_preset,
    preset_name,
)
from twin.control.leader import LEADER_GAINS, LeaderCommand, LeaderPD
from twin.control.loop_model import LoopModel, LoopView
from twin.control.method import Command, FollowerCommand, Method, MethodInfo, SetPoint
from twin.control.nonc import NonC, NonCFollower
from twin.control.pblf import J_w, Pblf, PBPTFollower
from twin.control.pblf_ff import PblfFF, frame_increment
from twin.control.registry import (
    METHOD_KEYS,
    METHODS,
    MethodError,
    build_method,
    method_info,
    method_keys,
    register_method,
    registered_method,
    unregister_method,
)
from twin.control.sots import Sots, SotsOffsets, sots_offsets
from twin.control.stability import StabilityReport, stability_at_home, stability_check

__all__ = [
    "GAIN_PRESETS",
    "GAIN_RANGE",
    "Gains",
    "GainSpec",
    "gain_names",
    "gains_preset",
    "preset_name",
    "LEADER_GAINS",
    "LeaderCommand",
    "LeaderPD",
    "LoopModel",
    "LoopView",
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
    "MethodError",
    "build_method",
    "method_info",
    "method_keys",
    "register_method",
    "registered_method",
    "unregister_method",
    "Sots",
    "SotsOffsets",
    "sots_offsets",
    "StabilityReport",
    "stability_at_home",
    "stability_check",
]
