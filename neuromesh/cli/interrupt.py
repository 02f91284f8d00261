"""Ctrl-C on a run worth keeping: the first one ends it early and keeps what ran, a second one aborts."""

from __future__ import annotations

import sys

from ..runtime.actor import EarlyStop
from ..runtime.signals import handling, once_then_interrupt


def ctrl_c_stops(stop: EarlyStop, prog: str):
    """While the block runs, the first SIGINT asks ``stop`` to end the run at the next step every actor
    reaches (it is then decoded and written as usual); a second raises KeyboardInterrupt."""

    def first(signum: int) -> None:
        stop.request()
        print(f"\n{prog}: stopping at the next step and keeping what ran (Ctrl-C again to abort)", file=sys.stderr)

    return handling(once_then_interrupt(first))
