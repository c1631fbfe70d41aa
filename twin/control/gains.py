"""Controller gains (SPEC 7): per-sample, dimensionless, the paper's two presets.

A command u is the joint displacement wanted over the next sample; the servo gets u / dt. Every
gain is a scalar times the 6 x 6 identity, as in Sec. 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from twin.model.errors import CellConfigError

__all__ = ["Gains", "GAIN_PRESETS", "gains_preset"]


@dataclass(frozen=True)
class Gains:
    """All gains of the four methods [-] (per sample)."""

    k_p1: float = 0.35
    """Leader PD proportional gain (Eq. 28)."""
    k_p2: float = 0.07
    """Leader PD derivative gain (Eq. 28)."""
    k_s1: float = 0.23
    """Follower PBPT gain on the sliding variable s (Eq. 37)."""
    k_s2: float = 0.05
    """Follower PBPT proportional gain (Eq. 37)."""
    lam: float = 0.10
    """lambda of the sliding variable s = J^-1 (lambda e + e - e_prev) (Eq. 36)."""
    k_s3: float = 0.30
    """Non-C follower proportional gain (Eq. 52)."""
    k_s4: float = 0.05
    """Non-C follower derivative gain (Eq. 52)."""
    sots_w_f: float = 0.8
    """SOTS reconstruction: share of the measured relative error moved into the follower's set-point."""
    sots_w_l: float = 0.3
    """SOTS reconstruction: share moved (opposite way) into the leader's set-point."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise CellConfigError(f"gains: {f.name} must be a finite number >= 0, got {v}")


GAIN_PRESETS = {
    "sim": Gains(),
    "exp": Gains(k_p1=0.40, k_p2=0.06, k_s1=0.37, k_s2=0.05, lam=0.12, k_s3=0.37, k_s4=0.06),
}
"""Sec. 4: the simulation and the experiment gains."""


def gains_preset(name: str) -> Gains:
    """A preset by name ('sim' or 'exp')."""
    if name not in GAIN_PRESETS:
        raise CellConfigError(
            f"unknown gain preset {name!r}; choose one of {', '.join(GAIN_PRESETS)}"
        )
    return GAIN_PRESETS[name]
