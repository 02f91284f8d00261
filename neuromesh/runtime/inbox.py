"""The per-actor barrier: collect, for each step, the packet of every neighbour.

An actor may start step t only when it holds the packet of step t-1 from every neighbour (its
senders, and its receivers, which send empty packets back so nobody runs beyond their window: the
Loihi mesh's neighbour barrier; Plan leaves out those another path makes redundant). A neighbour
whose first packet is step s0 (0 for an input source, 1 for cores) is not waited for on earlier
steps. The input source needs nothing from the mesh and may lead it (``Plan.lead``): its packets, and
the tokens sent back to it, may then come ``ahead`` steps earlier than the window allows others.

Packets are checked here before they are stored, so a bad one changes nothing: an unknown sender, a
step outside the window the barrier allows, or a duplicate raises ``PacketError``.
"""

from __future__ import annotations

import asyncio
from typing import NoReturn

from ..packet import Packet, PacketError

WINDOW = 2  # how far ahead of the receiver a legal sender can be (the neighbour barrier bounds it)


class Inbox:
    def __init__(self, owner: int, first_step_of: dict[int, int], ahead: dict[int, int] | None = None):
        self.owner = owner
        self.first_step_of = dict(first_step_of)
        self.window = {src: WINDOW + (ahead or {}).get(src, 0) for src in self.first_step_of}  # per sender
        self._late = max(self.first_step_of.values(), default=0)  # from this step on, every neighbour sends
        self._all = len(self.first_step_of)
        self._pending: dict[int, dict[int, Packet]] = {}
        self._want = -1  # the step being waited for
        self._waiter: asyncio.Future | None = None
        self.done = -1  # last step handed out
        self._latest = -1  # what latest() found last time

    def _needed(self, step: int) -> int:
        if step >= self._late:
            return self._all
        return sum(1 for s0 in self.first_step_of.values() if s0 <= step)

    def _refuse(self, p: Packet) -> NoReturn:
        """Raise the PacketError that says why ``put`` refused ``p``."""
        if p.src not in self.first_step_of:
            raise PacketError(f"actor {self.owner}: packet from actor {p.src}, which is not a neighbour")
        if p.step < self.first_step_of[p.src]:
            raise PacketError(
                f"actor {self.owner}: actor {p.src} cannot send step {p.step} (it starts at "
                f"{self.first_step_of[p.src]})"
            )
        hi = self.done + 1 + self.window[p.src]
        if not self.done < p.step <= hi:
            raise PacketError(
                f"actor {self.owner}: packet from actor {p.src} for step {p.step} is outside the barrier window "
                f"({self.done + 1}..{hi})"
            )
        raise PacketError(f"actor {self.owner}: duplicate packet from actor {p.src} for step {p.step}")

    def put(self, p: Packet) -> None:
        """Every packet of a run passes here, so the checks are one expression (``_refuse`` words them)."""
        step, src = p.step, p.src
        s0 = self.first_step_of.get(src)
        got = self._pending.get(step)
        if s0 is None or step < s0 or not self.done < step <= self.done + 1 + self.window[src] or (got and src in got):
            self._refuse(p)
        if got is None:
            got = self._pending[step] = {}
        got[src] = p
        w = self._waiter
        if w is not None and step == self._want and len(got) == self._needed(step):
            if not w.done():  # a waiter cancelled by a stopping run is simply dropped
                w.set_result(None)
            self._waiter = None

    def latest(self) -> int:
        """The last step whose packets have all arrived, taken or not: how far a leading source's receivers
        are known to have got (their tokens)."""
        s = max(self.done, self._latest)
        while self.ready(s + 1):
            s += 1
        self._latest = s
        return s

    def ready(self, step: int) -> bool:
        return len(self._pending.get(step, ())) == self._needed(step)

    async def get(self, step: int) -> list[Packet]:
        """The neighbours' packets of ``step`` (waits until all have arrived)."""
        if not self.ready(step):
            self._want = step
            self._waiter = asyncio.get_running_loop().create_future()
            await self._waiter
        return self.take(step)

    def take(self, step: int) -> list[Packet]:
        self.done = step
        return list(self._pending.pop(step, {}).values())

    def missing(self, step: int) -> list[int]:
        got = self._pending.get(step, {})
        return sorted(s for s, s0 in self.first_step_of.items() if s0 <= step and s not in got)
