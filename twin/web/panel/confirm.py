"""Click twice to go ahead: the first click warns, a second one within a while goes on."""

from __future__ import annotations

import time

__all__ = ["ConfirmTwice", "CONFIRM_S"]

CONFIRM_S = 15.0
"""A second click within this time goes ahead with what the first click warned of [s]."""


class ConfirmTwice:
    """The state of one button that asks for a second click."""

    def __init__(self, within_s: float = CONFIRM_S) -> None:
        self.within_s = within_s
        self._armed_until = 0.0

    def go(self, warning: str) -> bool:
        """Whether to go ahead now: always when there is nothing to warn of (``warning`` ''),
        else on a second click within ``within_s`` of a first one, which arms it (and answers
        False: the caller shows the warning)."""
        now = time.monotonic()
        if warning and now > self._armed_until:
            self._armed_until = now + self.within_s
            return False
        self._armed_until = 0.0
        return True

    def armed(self) -> bool:
        """Whether a click now would go ahead with what the last one warned of."""
        return self._armed_until > 0.0 and time.monotonic() <= self._armed_until
