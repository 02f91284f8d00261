"""An asyncio loop whose thread waits for zenoh samples itself, instead of being woken for them.

Why: with a callback subscriber every envelope crosses two extra threads before an actor sees it
(zenoh's rx thread -> the Python callback thread, which takes the GIL -> a ``call_soon_threadsafe``
that wakes the loop through its self-pipe). On the 2-vCPU machine those hand-overs are most of a
step's CPU (docs/deploy.md). A bare 4-process barrier measured side by side: 1.43-1.49k steps/s at
1.26-1.31 ms CPU per step with callbacks, 2.5-2.7k at 0.69-0.74 ms with the loop thread blocking
on a FIFO channel (``recv`` releases the GIL, so zenoh's own callbacks still run meanwhile).

How: the loop's selector is wrapped. When asyncio has nothing to run and no file descriptor is
ready, ``select`` blocks in the armed source's ``wait`` (a FIFO ``recv``) rather than in epoll.
Anything that must interrupt that wait puts a *wake* sample on the same channel, session-local:

* ``call_soon_threadsafe`` (zenoh's liveliness and control callbacks, executors) wakes it, so a lost
  peer or an abort is seen at once;
* a timer thread wakes it when the loop's next timer is due (asyncio's own ``timeout``), and at
  least every ``TICK_S`` so that a signal's handler runs (CPython runs it on the loop thread only
  once that thread is back in Python).

Unarmed (before a transport attaches, after it detaches) the selector is the default one.
"""

from __future__ import annotations

import asyncio
import math
import selectors
import threading
import time
from typing import Protocol

TICK_S = 0.2  # longest a blocked loop stays blocked without a wake (signals are seen within this)


class Source(Protocol):
    def drain(self) -> int:
        """Handle samples already received (a bounded batch of them), without blocking; how many."""

    def wait(self) -> None:
        """Block until one sample arrives (possibly a wake), then handle it and everything behind it."""

    def wake(self) -> None:
        """Put a wake sample on the channel ``wait`` blocks on (any thread)."""


class PumpSelector(selectors.BaseSelector):
    def __init__(self) -> None:
        self._inner = selectors.DefaultSelector()
        self._source: Source | None = None
        self._cond = threading.Condition()
        self._deadline = math.inf  # when the timer thread must wake a blocked loop
        self._ticker: threading.Thread | None = None
        self._loop_thread: int | None = None  # the thread that calls select()

    # ------------------------------------------------------------------ the source
    def attach(self, source: Source) -> None:
        with self._cond:
            self._source = source
            if self._ticker is None:
                self._ticker = threading.Thread(target=self._tick, name="pump-timer", daemon=True)
                self._ticker.start()

    def detach(self) -> None:
        """After this the loop waits in epoll again, and nothing calls the source any more."""
        with self._cond:
            self._source = None
            self._cond.notify()
        if self._ticker is not None and self._ticker is not threading.current_thread():
            self._ticker.join()
        self._ticker = None

    def wake(self) -> None:
        """Interrupt a blocked wait. Not from the loop's own thread: it is not blocked then, and a put
        into its own full channel would wait for the very thread that drains it."""
        src = self._source
        if src is not None and threading.get_ident() != self._loop_thread:
            src.wake()

    def _tick(self) -> None:
        last = time.monotonic()
        while True:
            with self._cond:
                if self._source is None:
                    return
                now = time.monotonic()
                due = min(self._deadline, last + TICK_S)
                if now < due:
                    self._cond.wait(due - now)
                    continue
                self._deadline, last, src = math.inf, now, self._source
            src.wake()  # outside the lock: select() may need it while this put waits for room

    # ------------------------------------------------------------------ the selector
    def select(self, timeout: float | None = None) -> list:
        self._loop_thread = threading.get_ident()
        src = self._source
        if src is None:
            return self._inner.select(timeout)
        if src.drain() or (timeout is not None and timeout <= 0):
            return self._inner.select(0)  # handling samples may have made work: do not block
        ready = self._inner.select(0)
        if ready:
            return ready
        if timeout is not None:
            deadline = time.monotonic() + timeout
            if deadline < self._deadline - 1e-4:  # a timer is due before the one already set: re-arm
                with self._cond:
                    self._deadline = deadline
                    self._cond.notify()
        src.wait()
        return self._inner.select(0)

    def register(self, fileobj, events, data=None):
        return self._inner.register(fileobj, events, data)

    def unregister(self, fileobj):
        return self._inner.unregister(fileobj)

    def modify(self, fileobj, events, data=None):
        return self._inner.modify(fileobj, events, data)

    def get_key(self, fileobj):
        return self._inner.get_key(fileobj)

    def get_map(self):
        return self._inner.get_map()

    def close(self) -> None:
        self.detach()
        self._inner.close()


class PumpLoop(asyncio.SelectorEventLoop):
    """``asyncio.Runner(loop_factory=PumpLoop)``; a transport arms it with ``loop.pump.attach(...)``."""

    def __init__(self) -> None:
        self.pump = PumpSelector()
        super().__init__(self.pump)

    def call_soon_threadsafe(self, callback, *args, context=None):
        handle = super().call_soon_threadsafe(callback, *args, context=context)
        self.pump.wake()
        return handle
