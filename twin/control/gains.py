"""Controller gains: per-sample, dimensionless, with the paper's two presets (design.md §9).

A command u is the joint displacement wanted over the next sample; the servo gets u / dt. Every
gain is a scalar times the 6 x 6 identity, as in the paper's Sec. 4. Each field carries its range
(``GAIN_RANGE``): the web page's gain fields, the gains files and the checks all read it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

from twin.model.errors import ScenarioError, shown
from twin.model.ranges import NumberRange

__all__ = ["Gains", "GAIN_RANGE", "GAIN_PRESETS", "gains_preset", "preset_name", "gain_names"]

GAIN_RANGE = NumberRange(0.0, 2.0)
"""Accepted range of every gain [-]: beyond 2 per sample every law here is far past unstable."""


def _gain(default: float, help: str) -> Any:
    return field(default=default, metadata={"range": GAIN_RANGE, "help": help})


@dataclass(frozen=True)
class Gains:
    """All gains of the four methods [-] (per sample); each field's help says what it does."""

    k_p1: float = _gain(0.35, "Leader PD proportional gain (Eq. 28).")
    k_p2: float = _gain(0.07, "Leader PD derivative gain (Eq. 28).")
    k_s1: float = _gain(0.23, "Follower PBPT gain on the sliding variable s (Eq. 37).")
    k_s2: float = _gain(0.05, "Follower PBPT proportional gain (Eq. 37).")
    lam: float = _gain(
        0.10, "lambda of the sliding variable s = J^-1 (lambda e + e - e_prev) (Eq. 36)."
    )
    k_s3: float = _gain(0.30, "Non-C follower proportional gain (Eq. 52).")
    k_s4: float = _gain(0.05, "Non-C follower derivative gain (Eq. 52).")
    sots_w_f: float = _gain(
        0.8,
        "SOTS reconstruction: share of the measured relative error moved into the follower's set-point.",
    )
    sots_w_l: float = _gain(
        0.3, "SOTS reconstruction: share moved (opposite way) into the leader's set-point."
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            f.metadata["range"].check(f.name, getattr(self, f.name))

    @staticmethod
    def help(name: str) -> str:
        """What a gain does, with its equation (for help texts and tooltips)."""
        return str(next(f.metadata["help"] for f in fields(Gains) if f.name == name))

    def as_dict(self) -> dict[str, float]:
        """Every gain by name."""
        return {k: float(v) for k, v in asdict(self).items()}


GAIN_PRESETS = {
    "sim": Gains(),
    "exp": Gains(k_p1=0.40, k_p2=0.06, k_s1=0.37, k_s2=0.05, lam=0.12, k_s3=0.37, k_s4=0.06),
}
"""The paper's Sec. 4: the simulation and the experiment gains."""


def gain_names() -> tuple[str, ...]:
    """Field names of ``Gains``, in order."""
    return tuple(f.name for f in fields(Gains))


def gains_preset(name: str) -> Gains:
    """A preset by name ('sim' or 'exp'); ``ScenarioError`` otherwise."""
    if name not in GAIN_PRESETS:
        raise ScenarioError(
            "gains", f"unknown gain preset {shown(name)}; choose one of {', '.join(GAIN_PRESETS)}"
        )
    return GAIN_PRESETS[name]


def preset_name(gains: Gains) -> str | None:
    """The name of the preset these gains equal, or None for edited gains."""
    return next((n for n, g in GAIN_PRESETS.items() if g == gains), None)
