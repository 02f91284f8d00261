"""Signal handlers for the length of a block: how a run turns Ctrl-C and kill into an orderly ending."""

from __future__ import annotations

import contextlib
import queue
import signal
import threading
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def handling(handler: Callable[[int], None], signals: tuple[int, ...] = (signal.SIGINT,)) -> Iterator[None]:
    """``handler(signum)`` for ``signals`` while the block runs; the previous handlers are restored after.
    Only the main thread may set handlers, and a signal this process ignores (a background job's SIGINT)
    stays ignored: there the block runs unchanged."""
    old = {}
    if threading.current_thread() is threading.main_thread():
        for s in signals:
            if signal.getsignal(s) != signal.SIG_IGN:
                old[s] = signal.signal(s, lambda signum, frame: handler(signum))
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def once_then_interrupt(action: Callable[[int], None]) -> Callable[[int], None]:
    """A handler that calls ``action(signum)`` on the first signal and raises KeyboardInterrupt on the next,
    so a second Ctrl-C always gets the user out."""
    seen: list[int] = []

    def handler(signum: int) -> None:
        if seen:
            raise KeyboardInterrupt
        seen.append(signum)
        action(signum)

    return handler


def event_queue() -> queue.SimpleQueue:
    """A queue that a signal handler may put into. A handler runs on the main thread between two of its
    bytecodes, possibly while that thread is inside the same queue's ``get``: ``queue.Queue.put`` then
    waits for a lock its own thread holds, forever (a launcher hung after Ctrl-C this way, once in many
    runs). ``SimpleQueue.put`` takes no lock a Python frame can hold, so it is safe there."""
    return queue.SimpleQueue()
