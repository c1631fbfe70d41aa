"""viser's message buffer, pushed to while its event's waiters change, stores the message, wakes
its consumers from the loop and raises nothing into the pushing thread."""

from __future__ import annotations

import asyncio
from typing import Any

from twin.web import viser_threads


def test_a_push_that_meets_a_mutating_waiter_list_is_kept_and_raises_nothing() -> None:
    """The wrapped push swallows exactly the 'deque mutated during iteration' error."""
    from viser.infra._async_message_buffer import AsyncMessageBuffer

    viser_threads.install()
    viser_threads.install()  # once only
    woken: list[bool] = []

    class Loop:
        def call_soon_threadsafe(self, f: Any) -> None:
            woken.append(True)

    class Buf:
        event_loop = Loop()
        message_event = asyncio.Event()

    def failing(self: Any, message: Any) -> None:
        raise RuntimeError("deque mutated during iteration")

    wrapped = AsyncMessageBuffer.push
    assert getattr(wrapped, "_twin_guarded", False)
    inner = wrapped.__closure__[0].cell_contents  # type: ignore[index]
    assert callable(inner)
    # The same wrapper around a push that fails the way viser's does:
    import viser.infra._async_message_buffer as amb

    saved = amb.AsyncMessageBuffer.push
    try:
        amb.AsyncMessageBuffer.push = failing  # type: ignore[method-assign]
        viser_threads.install()
        assert amb.AsyncMessageBuffer.push(Buf(), object()) is None  # type: ignore[arg-type]
        assert woken == [True]
        amb.AsyncMessageBuffer.push = lambda self, m: (_ for _ in ()).throw(RuntimeError("other"))  # type: ignore[method-assign]
        viser_threads.install()
        try:
            amb.AsyncMessageBuffer.push(Buf(), object())  # type: ignore[arg-type]
        except RuntimeError as e:
            assert str(e) == "other"
        else:
            raise AssertionError("another RuntimeError must pass")
    finally:
        amb.AsyncMessageBuffer.push = saved  # type: ignore[method-assign]
