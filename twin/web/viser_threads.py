"""A guard for viser's message buffer when GUI handles are set from our own threads.

viser's ``AsyncMessageBuffer.push`` stores a message and then calls ``asyncio.Event.set()``
directly, from whichever thread pushes, as well as through the event loop. ``Event.set`` walks the
event's waiters while the loop's thread may be adding or removing one, and now and then raises
``RuntimeError: deque mutated during iteration`` in the pushing thread (seen with a panel per
page, each updated by its own simulation thread). The message is already stored then; only the
wake-up of the loop's consumers is lost. ``install`` wraps ``push`` so that this one error is
taken for what it is: the consumers are woken from the loop's own thread instead, and nothing is
raised into the twin.
"""

from __future__ import annotations

import contextlib
from typing import Any

__all__ = ["install"]


def install() -> None:
    """Wrap viser's ``AsyncMessageBuffer.push`` (once; harmless if viser changed it)."""
    from viser.infra import _async_message_buffer as amb

    cls: Any = getattr(amb, "AsyncMessageBuffer", None)
    push = getattr(cls, "push", None)
    if push is None or getattr(push, "_twin_guarded", False):
        return

    def guarded(self: Any, message: Any) -> Any:
        try:
            return push(self, message)
        except RuntimeError as e:
            if "mutated during iteration" not in str(e):
                raise
            with contextlib.suppress(RuntimeError):  # the loop is closed: nobody to wake
                self.event_loop.call_soon_threadsafe(self.message_event.set)
            return None

    guarded._twin_guarded = True  # type: ignore[attr-defined]
    cls.push = guarded
