"""Who is in a run: one liveliness token per member under ``neuromesh/<run>/alive/<who>``.

A member declares its token only after its subscribers, so a peer that sees the token knows the
member's subscriptions have reached it on the same ordered link (zenoh.md §5): that is the start
barrier. The same tokens detect failures: zenoh drops a token ~1 ms after its owner's socket closes
(SIGKILL) or one lease after the owner went silent (SIGSTOP, link down).

The same class watches the ``building/<k>`` tokens (``key=keys.building``): a worker declares one as
soon as it has the job, so the launcher can tell a worker that never arrived from one still building its
actors (the first run after an install compiles the kernels: minutes on a slow machine).

Events arrive on zenoh's callback thread; ``on_event(who, present)`` is called there, so callers
forward them to their own thread or loop.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import zenoh

from . import keys


class Membership:
    def __init__(self, session: zenoh.Session, run: str, on_event: Callable[[str, bool], None] | None = None,
                 key: Callable[[str, Any], str] = keys.alive):  # fmt: skip
        self.run, self.key = run, key
        self.on_event = on_event
        self.present: set[str] = set()  # written on zenoh's thread; readers take a copy (set ops are atomic)
        self._sub = session.liveliness().declare_subscriber(key(run, "*"), self._on_sample, history=True)
        self._token = None
        self.session = session

    def _on_sample(self, sample: zenoh.Sample) -> None:
        who = keys.last_chunk(str(sample.key_expr))
        present = sample.kind == zenoh.SampleKind.PUT
        (self.present.add if present else self.present.discard)(who)
        if self.on_event is not None:
            self.on_event(who, present)

    def join(self, who: int | str) -> None:
        """Declare this session's token (after its subscribers: see the module docstring)."""
        self._token = self.session.liveliness().declare_token(self.key(self.run, who))

    def close(self) -> None:
        if self._token is not None:
            self._token.undeclare()
        self._sub.undeclare()
