"""Which actor runs which cores, and who waits for whom.

Cores are grouped into actors per worker: one actor per core (``batching="core"``, Loihi's picture,
every core its own asyncio task) or one per worker (``batching="worker"``: the same arithmetic with
the per-core overhead paid once per step). All input ports belong to one source actor (the gateway).

Each step an actor sends a packet to each actor its cores send spikes to (the packet, empty or not, says
it completed the step), and an empty packet (a token) back to each actor that sends it spikes, so that
that sender never runs beyond its inbox window. A token is left out where another path already bounds
the sender: if b sends no spikes to a, a's spikes to b need no token back when b's spikes reach a
through some c (b -> c -> a). Then a, at step t, waits for c's step t - 1, which waited for b's t - 2,
so a is at most two steps ahead of b: inside the window (inbox.WINDOW). On SLAM's 4-worker placement of
2026-12-21 this left out one of 8 envelopes a step (its placement now has no one-way link).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mapping import Mapping
from .inbox import WINDOW

BATCHING = ("core", "worker")
FIRST_STEP_CORES = 1
FIRST_STEP_SOURCE = 0
# steps the input source may run ahead of the actors it feeds. It needs nothing from them, so the barrier
# only bounds the packets in flight: a lead lets a gateway on another host (a robot) keep the mesh fed over
# a link whose round trip is many steps long, instead of one step per round trip (docs/deploy.md)
SOURCE_LEAD = 256


@dataclass
class Plan:
    actor_cores: list[list[int]]  # per actor: its cores (chip cores, or input ports for the source)
    actor_worker: list[int]  # per actor: the worker (process) that runs it
    actor_of_core: np.ndarray  # per core / port
    neighbours: list[dict[int, int]]  # per actor: the actors whose packets it waits for -> their first step
    source: int | None  # the input source actor, if the network has input groups

    def receivers(self, actor: int) -> list[int]:
        """The actors ``actor`` sends a packet to every step (those that wait for it)."""
        return [b for b in range(self.n_actors) if actor in self.neighbours[b]]

    @property
    def n_actors(self) -> int:
        return len(self.actor_cores)

    def first_step(self, actor: int) -> int:
        return FIRST_STEP_SOURCE if actor == self.source else FIRST_STEP_CORES

    def lead(self, actor: int) -> int:
        """How many steps ahead of its neighbours ``actor`` may run: at step t it waits for their packets of
        step t - 1 - lead. Only the source leads (its packets from them are empty barrier tokens)."""
        return SOURCE_LEAD if actor == self.source else 0

    def ahead(self, actor: int) -> dict[int, int]:
        """Per neighbour, how many steps beyond the usual barrier window its packets may come early: a
        leading source's packets to its receivers, and their tokens back to it."""
        me = self.lead(actor)
        return {nb: max(me, self.lead(nb)) for nb in self.neighbours[actor]}

    def actors_of_worker(self, w: int) -> list[int]:
        return [a for a, ww in enumerate(self.actor_worker) if ww == w]


def make_plan(mapping: Mapping, worker_of_core: np.ndarray | None = None, batching: str = "worker",
              source_worker: int = 0) -> Plan:  # fmt: skip
    """``source_worker``: the worker that runs the input source (the gateway): worker 0 with cores by
    default, or a worker of its own, so that sensors are encoded in a separate process."""
    if batching not in BATCHING:
        raise ValueError(f"batching must be one of {BATCHING}, got {batching!r}")
    if worker_of_core is None:
        worker_of_core = np.zeros(mapping.n_cores, np.int64)
    worker_of_core = np.asarray(worker_of_core, dtype=np.int64)
    if worker_of_core.shape != (mapping.n_cores,):
        raise ValueError(f"placement must give a worker for each of the {mapping.n_cores} cores")
    actor_cores: list[list[int]] = []
    actor_worker: list[int] = []
    if batching == "core":
        for c in range(mapping.n_cores):
            actor_cores.append([c])
            actor_worker.append(int(worker_of_core[c]))
    else:
        for w in sorted(set(worker_of_core.tolist())):
            actor_cores.append(np.nonzero(worker_of_core == w)[0].tolist())
            actor_worker.append(w)
    source = None
    if mapping.n_ports:
        source = len(actor_cores)
        actor_cores.append(list(range(mapping.n_cores, mapping.n_total)))
        actor_worker.append(int(source_worker))
    actor_of_core = np.zeros(mapping.n_total, np.int64)
    for a, cs in enumerate(actor_cores):
        actor_of_core[cs] = a
    spikes = set()
    for d, senders in enumerate(mapping.senders_to()):
        for s in senders:
            a, b = int(actor_of_core[s]), int(actor_of_core[d])
            if a != b:
                spikes.add((a, b))
    return Plan(actor_cores, actor_worker, actor_of_core, waits(spikes, len(actor_cores), source), source)


def waits(spikes: set[tuple[int, int]], n_actors: int, source: int | None) -> list[dict[int, int]]:
    """Per actor, the actors it waits for -> their first step: those that send it spikes, and those it
    sends spikes to, unless another path bounds them (bounded_tokens)."""
    first = [FIRST_STEP_SOURCE if a == source else FIRST_STEP_CORES for a in range(n_actors)]
    neighbours: list[dict[int, int]] = [{} for _ in range(n_actors)]
    for a, b in spikes | {(b, a) for a, b in spikes - bounded_tokens(spikes, source)}:
        neighbours[b][a] = first[a]
    return neighbours


def bounded_tokens(spikes: set[tuple[int, int]], source: int | None) -> set[tuple[int, int]]:
    """The spike edges (a, b) whose tokens back, b -> a, are left out (see ``token_free``)."""
    n = 1 + max((max(e) for e in spikes), default=-1)
    s = np.zeros((n, n), bool)
    for a, b in spikes:
        s[a, b] = True
    return set(zip(*(x.tolist() for x in np.nonzero(token_free(s, source))), strict=True))


def token_free(spikes: np.ndarray, source: int | None) -> np.ndarray:
    """``spikes[a, b]``: a sends b spikes (a square boolean matrix over actors, no diagonal). True where
    b's token back to a is left out: b sends no spikes to a, but to some c that sends spikes to a (a path
    of two lock-step links; the leading source bounds nothing). A matrix, so that the placement search
    can weigh thousands of placements by this rule."""
    assert WINDOW >= 2, "a path of two links bounds a sender two steps ahead"
    core = spikes.copy()
    if source is not None and source < len(core):
        core[source, :] = core[:, source] = False
    two = (core.astype(np.int64) @ core.astype(np.int64)) > 0  # two[b, a]: a path b -> c -> a
    return core & ~spikes.T & two.T
