"""Opening and closing zenoh sessions so that no process of a run can hang on the way out.

Two hangs are known (zenoh.md §1, eclipse-zenoh/zenoh#2675): a process that exits with a callback
subscriber and an unclosed session hangs at interpreter exit, and ``Session.close()`` blocks for
its internal 10 s timeout (then raises) while a link is dead or a peer is being redialled over one
(a cut cable, a host that vanished). So every session is closed, always, but the close runs on a
helper thread and is waited for at most ``close_timeout_s``; a worker process then leaves with
``os._exit`` (cli/worker.py), which nothing can hold up.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import zenoh

log = logging.getLogger(__name__)

CLOSE_TIMEOUT_S = 2.0

# zenoh runs its work on five runtimes (rx, tx, net, acc, app), each a pool of its own threads. A worker
# with 2 rx threads, a tx thread and the rest makes several thread hand-overs per envelope, and with
# four workers on two vCPUs every hand-over is a context switch that also cools the caches of the event
# loop's thread. Handing every runtime over to the app pool cut B1's CPU per step on 4 workers by ~8 %
# and raised its steps/s by ~10 % (docs/deploy.md). The pool has two threads, not one: with one, a link
# cut (tests/test_mesh_netns.py) took 8-10 s from link down to both sides' exit instead of ~2 s (an
# earlier session saw the one thread stall, keep-alives to the healthy peers included).
# A ZENOH_RUNTIME set by the user is left alone; it takes effect only before a process's first session.
RUNTIME = "(app: (worker_threads: 2), " + ", ".join(f"{r}: (handover: app)" for r in ("rx", "tx", "net", "acc")) + ")"


def close(session: zenoh.Session, timeout_s: float = CLOSE_TIMEOUT_S) -> bool:
    """Close ``session``; False if it was still closing after ``timeout_s`` (it goes on in the background)."""

    def run() -> None:
        try:
            session.close()
        except zenoh.ZError as e:  # "close operation timed out" with a dead link: closed enough
            log.debug("session close: %s", e)

    t = threading.Thread(target=run, name="zenoh-close", daemon=True)
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        log.warning("zenoh session still closing after %.1f s (a dead link?); not waiting for it", timeout_s)
        return False
    return True


def open_session(cfg: zenoh.Config) -> zenoh.Session:
    """``zenoh.open(cfg)`` with zenoh's runtimes on one thread pool (RUNTIME) unless ZENOH_RUNTIME says
    otherwise. Every session of ours opens here (and ends with ``close``), the ROS 2 source's and the
    tap's included."""
    os.environ.setdefault("ZENOH_RUNTIME", RUNTIME)
    return zenoh.open(cfg)


@contextmanager
def session(cfg: zenoh.Config, close_timeout_s: float = CLOSE_TIMEOUT_S) -> Iterator[zenoh.Session]:
    """``with session(cfg) as s:`` like ``with zenoh.open(cfg)``, on ``open_session``, with the bounded
    close above."""
    s = open_session(cfg)
    try:
        yield s
    finally:
        close(s, close_timeout_s)
