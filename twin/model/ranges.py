"""Documented ranges of numeric settings, and the one check that refuses a value outside them.

Every number a user can set (an option, a scenario field, a gain, a web control) has a
``NumberRange``: the widgets take their limits from it, the loaders and the command line check
against it, and the message of a refusal names the setting, the range and the value given (cut to
a few dozen characters). Nothing is clamped silently (design.md §12).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from twin.model.errors import RangeError, shown

__all__ = ["NumberRange", "finite_number"]


def finite_number(v: object) -> bool:
    """v is a number (not a bool) with a finite float value: an integer too large for a float
    (10**309, which JSON and TOML read) is not, where ``math.isfinite`` would raise."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _num(v: float) -> str:
    """A bound as a short number (integers without a decimal point)."""
    return str(int(v)) if float(v).is_integer() and abs(v) < 1e15 else f"{v:g}"


@dataclass(frozen=True)
class NumberRange:
    """A closed (or left-open) interval of accepted values, with its unit."""

    lo: float
    """Smallest accepted value (excluded when ``lo_open``)."""
    hi: float
    """Largest accepted value."""
    unit: str = ""
    """Unit shown after the interval ('mm', 's', '' for dimensionless)."""
    integer: bool = False
    """Only whole numbers are accepted."""
    lo_open: bool = False
    """The lower bound itself is refused (for example a duration must be > 0)."""

    def text(self) -> str:
        """The range as users read it: 'an integer in [0, 20]', 'in (0, 3600] s'."""
        left = "(" if self.lo_open else "["
        body = f"{left}{_num(self.lo)}, {_num(self.hi)}]" + (f" {self.unit}" if self.unit else "")
        return ("an integer in " if self.integer else "in ") + body

    def contains(self, value: object) -> bool:
        """Whether value is a finite number (whole where required) inside the range."""
        if not finite_number(value):  # float() of an integer beyond a float's range raises
            return False
        v = float(value)  # type: ignore[arg-type]  # finite_number() proved it is a number
        if self.integer and not v.is_integer():
            return False
        above_lo = v > self.lo if self.lo_open else v >= self.lo
        return above_lo and v <= self.hi

    def check(self, name: str, value: object) -> float:
        """value as a float if ``contains`` it; else ``RangeError`` naming ``name`` and the range."""
        if not self.contains(value):
            raise RangeError(name, self.text(), shown(value))
        return float(value)  # type: ignore[arg-type]  # contains() proved it is a number
