"""Ctrl-C on a run worth keeping: the first one ends it early and keeps what ran, a second one aborts."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

from ..runtime.actor import EarlyStop


@contextlib.contextmanager
def ctrl_c_stops(stop: EarlyStop, prog: str):
    """While the block runs, the first SIGINT asks ``stop`` to end the run at the next step every actor
    reaches (it is then decoded and written as usual); a second raises KeyboardInterrupt. Only the main
    thread may set handlers: elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    asked = []

    def handler(signum, frame):
        if asked:
            raise KeyboardInterrupt
        asked.append(signum)
        stop.request()
        print(f"\n{prog}: stopping at the next step and keeping what ran (Ctrl-C again to abort)", file=sys.stderr)

    old = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
