"""The methods the twin can run: one entry each, read by the loop's builder and every face.

The command line's choices, the web page's dropdowns and legends, and the results tables all come
from ``METHODS``. To add a method, write its module (a class with ``step(obs, sp) -> Command``, see
``twin.control.method``) and add its entry here (design.md §13).
"""

from __future__ import annotations

from twin.control.gains import Gains
from twin.control.method import LoopTiming, Method, MethodInfo
from twin.control.nonc import NonC
from twin.control.pblf import Pblf
from twin.control.pblf_ff import PblfFF
from twin.control.sots import Sots
from twin.model.cell import Cell
from twin.model.errors import ScenarioError, shown

__all__ = ["METHODS", "METHOD_KEYS", "method_info", "build_method"]

METHODS: dict[str, MethodInfo] = {
    m.key: m
    for m in (
        MethodInfo(
            "pblf",
            "PBLF",
            "#1f77b4",
            "the published law: leader PD, follower tracks the measured relative pose (Eq. 26-37)",
            Pblf,
            ("k_p1", "k_p2", "k_s1", "k_s2", "lam"),
        ),
        MethodInfo(
            "pblf_ff",
            "PBLF-FF",
            "#ff7f0e",
            "ours: PBLF plus a calibration-free feedforward of the mandrel frame's own motion",
            PblfFF,
            ("k_p1", "k_p2", "k_s1", "k_s2", "lam"),
        ),
        MethodInfo(
            "nonc",
            "Non-C",
            "#2ca02c",
            "no coordination: offline follower plan through the nominal calibration (Eq. 52)",
            NonC,
            ("k_p1", "k_p2", "k_s3", "k_s4"),
        ),
        MethodInfo(
            "sots",
            "SOTS (reconstruction)",
            "#d62728",
            "our reconstruction of semi-offline synchronisation: Non-C plus a split sensor correction",
            Sots,
            ("k_p1", "k_p2", "k_s3", "k_s4", "sots_w_f", "sots_w_l"),
        ),
    )
}
"""Every method by key, in the order the faces list them."""
METHOD_KEYS = tuple(METHODS)
"""The method keys, in registry order."""


def method_info(key: str) -> MethodInfo:
    """The registry entry of a method key; ``ScenarioError`` naming the choices otherwise."""
    try:
        return METHODS[key]
    except KeyError:
        raise ScenarioError(
            "methods", f"unknown method {shown(key)}; choose from {', '.join(METHOD_KEYS)}"
        ) from None


def build_method(key: str, cell: Cell, gains: Gains, timing: LoopTiming | None = None) -> Method:
    """A fresh instance of the method ``key`` for the nominal cell, a gain set and the loop
    timing the controller is configured for (default: no delays)."""
    return method_info(key).build(cell, gains, timing or LoopTiming())
