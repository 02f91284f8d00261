"""Actors: an asyncio task per unit (a core batch or an input source) that steps under the barrier.

An actor's loop is the whole runtime protocol:

    for each of its steps t:  packets = await inbox.get(t - 1 - lead);  out = unit.step(t, packets)
                              send one packet (possibly empty) to every receiver;  record probes

``lead`` is 0 but for the input source, which needs nothing from the mesh (its neighbours' packets are
empty tokens) and so may run ``Plan.lead`` steps ahead of the actors it feeds.

The transport decides how ``send`` reaches the neighbour's inbox (in memory, or zenoh between
processes); the actor never knows which.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from ..packet import Packet
from .inbox import Inbox

YIELD_EVERY = 64  # steps between voluntary yields of an actor that never has to wait
# steps a fused actor takes from its source at once (and at most per compiled call). The source's and the
# recorder's work per block is mostly fixed costs of numpy calls: SLAM's gateway took 5.3/4.5 us a step in
# blocks of up to 256 steps and 3.2/3.2 in blocks of up to 1024 (30 s runs, alternating)
BLOCK = 1024
SPIKE_ROOM = 1 << 20  # entries a fused actor's spike buffer may grow to (8 MB)


class Unit(Protocol):
    def group_outputs(self, me: int, actor_of_core: np.ndarray) -> None:
        """Told once which actor holds each core, so that ``step`` can address its packets."""

    def step(self, t: int, packets: list[Packet]) -> dict[int, Packet]:
        """Step t on the neighbours' packets of step t - 1; the packets of step t by receiving actor
        (only those with spikes: the actor sends the empty ones)."""


class Transport(Protocol):
    def send(self, dst: int, packet: Packet) -> None: ...


class EarlyStop:
    """Ends an in-process run before its last step, at one step every actor reaches (Ctrl-C on a live run
    that should keep what it ran). ``request()`` may come from any thread or a signal handler; the first
    actor to look afterwards fixes the last step at one past the furthest actor's. Every actor then has all
    its inputs up to there (each upstream runs to it too), and none waits for a step that nobody sends."""

    def __init__(self) -> None:
        self._asked = threading.Event()
        self.actors: list[Actor] = []
        self.at: int | None = None  # the run's last step, once fixed

    def request(self) -> None:
        self._asked.set()

    def last(self) -> int | None:
        """The last step to run (None: not asked to stop)."""
        if self.at is None and self._asked.is_set():
            self.at = max(a.last_step for a in self.actors) + 1
        return self.at


class Actor:
    def __init__(
        self,
        actor_id: int,
        unit: Unit,
        first_step: int,
        neighbours: dict[int, int],
        actor_of_core: np.ndarray,
        transport: Transport,
        on_step: Callable[[int], None] | None = None,
        lead: int = 0,
        ahead: dict[int, int] | None = None,
        receivers: list[int] | None = None,
    ):
        """``neighbours``: the actors it waits for -> their first step; ``receivers``: those it sends to
        (by default the same: Plan.receivers leaves out the tokens another path makes redundant)."""
        self.id = actor_id
        self.unit = unit
        unit.group_outputs(actor_id, actor_of_core)
        self.first_step = first_step
        self.receivers = sorted(neighbours if receivers is None else receivers)
        self.lead = lead
        self.inbox = Inbox(actor_id, neighbours, ahead)
        self.transport = transport
        self.on_step = on_step
        self.last_step = first_step - 1
        self.barrier_wait_s = 0.0
        self.packets_sent = 0
        self.bytes_sent = 0  # spike payload sent to other actors: 4 bytes per axon id (framing not included)
        # fusion: a batch whose only neighbour is an input source that gives blocks of steps (see run_fused)
        self.fused_source = None
        self.on_block: Callable[[int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None] | None = None
        self.block_limit: Callable[[int], int] | None = None  # last step a block may end on, given its first
        self.skip = False  # a source fused into its batch: nothing left to run
        self.progress: Callable[[int], None] | None = None  # told the last completed step (e.g. a progress line)
        self.stop: EarlyStop | None = None

    async def run(self, n_steps: int) -> None:
        if self.skip:
            return
        if self.fused_source is not None:
            return await self.run_fused(n_steps)
        inbox, unit, send, me, receivers = self.inbox, self.unit, self.transport.send, self.id, self.receivers
        stop, behind = self.stop, 1 + self.lead
        for t in range(self.first_step, self.first_step + n_steps):
            if stop is not None and (last := stop.last()) is not None and t > last:
                break
            if inbox.ready(t - behind):
                packets = inbox.take(t - behind)
                if t % YIELD_EVERY == 0:
                    await asyncio.sleep(0)
            else:
                packets = await self._wait(t - behind)
            out = unit.step(t, packets)
            if out:
                for nb in receivers:
                    p = out.get(nb)
                    if p is None:
                        send(nb, Packet(t, me))
                    else:
                        send(nb, p)
                        self.bytes_sent += p.axons.nbytes
            else:
                for nb in receivers:
                    send(nb, Packet(t, me))
            self.packets_sent += len(receivers)
            self.last_step = t
            if self.on_step is not None:
                self.on_step(t)
            if self.progress is not None:
                self.progress(t)
        if self.lead:  # a leader (the source) ends where lock-step would: once its receivers took its packets
            for s in range(max(self.last_step - self.lead, 0), self.last_step):
                await self._wait(s)
            unit.caught_up()

    async def _wait(self, step: int) -> list[Packet]:
        t0 = time.perf_counter()
        packets = await self.inbox.get(step)
        self.barrier_wait_s += time.perf_counter() - t0
        return packets

    async def run_fused(self, n_steps: int) -> None:
        """The same steps as ``run``, for a batch fed by a source alone: the source needs nothing from the
        mesh, so the batch pulls its input a block at a time (at most ``block_limit``: a probe's sample, a
        paced source's ``max_block``) and steps the whole block in one compiled call, with no packets,
        barrier or Python in between. Bit-identical to ``run`` (tests/test_engine_vs_reference.py runs
        both)."""
        src, unit = self.fused_source, self.unit
        t, last = self.first_step, self.first_step + n_steps - 1
        spk_ptr = np.zeros(BLOCK + 1, np.int64)
        spk_out = np.zeros(max(BLOCK * 16, 2 * len(unit.gids)), np.int64)
        pending = None  # inputs already taken from the source but not yet stepped (a block cut short)
        while t <= last:
            if self.stop is not None and (at := self.stop.last()) is not None:
                if t > at:
                    break
                last = at
                if pending is not None and len(pending[0]) - 1 > last - t + 1:  # inputs taken beyond the stop
                    m = last - t + 1
                    pending = (pending[0][: m + 1], pending[1][: pending[0][m]])
            if pending is None:
                end = min(last, t + BLOCK - 1, self.block_limit(t) if self.block_limit else last)
                pending = src.block(t, end - t + 1)
            in_ptr, in_src = pending
            n = len(in_ptr) - 1
            k = unit.run_block(t, n, in_ptr, in_src, spk_ptr, spk_out)
            if self.on_block is not None:
                self.on_block(t, k, in_ptr, in_src, spk_ptr, spk_out)
            pending = None if k == n else (in_ptr[k:] - in_ptr[k], in_src[in_ptr[k] :])
            if k < n and len(spk_out) < SPIKE_ROOM:  # the block was cut short for room: more next time
                spk_out = np.zeros(min(2 * len(spk_out), SPIKE_ROOM), np.int64)
            t += k
            self.last_step = t - 1
            if self.progress is not None:
                self.progress(self.last_step)
            await asyncio.sleep(0)
