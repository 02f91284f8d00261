"""Running a network in this process: every actor an asyncio task, packets handed over in memory."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numba import get_num_threads

from ..core.batch import CoreBatch
from ..core.kernel import N_COUNTERS
from ..flat import Flat, flatten
from ..inputs import SpikeSchedule
from ..mapping import CoreLimits, Mapping, map_network
from ..network import Network
from ..packet import Packet
from ..trace.probes import BatchRecorder, ProbeData, TraceOptions, merge
from ..trace.run import RunTrace, WorkerTrace
from .actor import Actor, EarlyStop, Transport, Unit
from .compile_lock import compile_lock
from .plan import Plan, make_plan
from .signals import handling
from .source import ScheduleSource, Source

if TYPE_CHECKING:  # zenoh is imported only by runs that tap
    from ..trace.tap import TapPublisher


class MemoryTransport:
    """Hands packets straight to the destination actor's inbox (same process, same event loop)."""

    def __init__(self) -> None:
        self.inboxes: dict = {}

    def send(self, dst: int, packet: Packet) -> None:
        self.inboxes[dst].put(packet)


@dataclass
class RunResult:
    probes: dict[str, ProbeData]
    counters: np.ndarray  # (n_cores, N_COUNTERS) per chip core: spikes, syn events, active, inactive, learning
    steps: int
    wall_s: float
    mapping: Mapping
    plan: Plan
    synapse_bytes: int = 0  # bytes of the engine's per-synapse arrays

    def __getitem__(self, probe_name: str) -> ProbeData:
        if probe_name not in self.probes:
            raise KeyError(f"no probe {probe_name!r}; probes are {sorted(self.probes)}")
        return self.probes[probe_name]

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.wall_s if self.wall_s > 0 else float("inf")


def run_local(
    net: Network,
    steps: int,
    *,
    schedule: SpikeSchedule | None = None,
    source: Callable[[Mapping], Source] | None = None,
    limits: CoreLimits | None = None,
    batching: str = "worker",
    worker_of_core=None,
    on_step: Callable[[int], None] | None = None,
    trace_dir: str | Path | None = None,
    trace: TraceOptions | None = None,
    tap: TapPublisher | None = None,
    threads: int | None = None,
    stop: EarlyStop | None = None,
) -> RunResult:
    """Map ``net``, run ``steps`` steps in this process, return the probes' data and the core counters.

    ``worker_of_core`` groups cores into (in-process) workers; with ``batching="worker"`` each group is
    one actor. Input comes from ``schedule`` or from ``source(mapping)`` (e.g. the sensor gateway).
    ``trace_dir`` writes a run directory (manifest, one trace file per worker; ``trace`` sets how, see
    docs/trace-format.md); ``tap`` publishes each step's spikes on zenoh while someone subscribes.
    ``threads``: how many parts of a batch may step at once (CoreBatch.set_parts); default numba's thread
    count, i.e. this machine's cores unless NUMBA_NUM_THREADS says otherwise. ``stop``: asked to
    (``stop.request()``, e.g. from a Ctrl-C handler), the run ends early at one step every actor reaches;
    the result's ``steps`` is that step and a trace's manifest says ``stopped``.
    """
    if not isinstance(steps, int) or steps < 0:
        raise ValueError(f"steps must be a non-negative integer, got {steps!r}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise ValueError(f"threads must be a positive integer (or None for numba's thread count), got {threads!r}")
    flat = flatten(net)
    mapping = map_network(flat, limits)
    plan = make_plan(mapping, worker_of_core, batching)
    transport = MemoryTransport()
    run_trace = None
    if trace_dir is not None:
        run_trace = RunTrace(trace_dir, net, mapping, plan, steps, batching=batching, options=trace or TraceOptions())
    recorders: list[BatchRecorder] = []
    error = None
    t0 = time.perf_counter()
    try:
        threads = get_num_threads() if threads is None else threads
        built = build_actors(net, flat, mapping, plan, transport, steps, schedule=schedule, source=source,
                             trace=run_trace, tap=tap, threads=threads)  # fmt: skip
        actors, recorders, batches = built.actors, built.recorders, built.batches
        transport.inboxes = {a.id: a.inbox for a in actors}
        if on_step is not None and batches:
            actors[min(batches)].progress = on_step
        if stop is not None:
            stop.actors = actors
            for a in actors:
                a.stop = stop

        async def main() -> None:
            async with asyncio.TaskGroup() as tg:
                for actor in actors:
                    tg.create_task(actor.run(steps))

        t0 = time.perf_counter()
        asyncio.run(main())
    except BaseException as e:
        error = e
        raise
    finally:
        wall = time.perf_counter() - t0
        # Ctrl-C while the records close is raised once they are closed: cut short, the trace would keep
        # 'running' and its files no end
        deferred: list[int] = []
        with handling(deferred.append):
            for r in recorders:
                r.finish()
            if tap is not None:
                tap.close()
            done = steps if stop is None or stop.at is None else min(stop.at, steps)
            if run_trace is not None:
                run_trace.close(None if error is not None else done, error, stopped=done < steps)
        if deferred:
            raise KeyboardInterrupt
    return RunResult(merge(net, net.probes, recorders), built.counters(mapping), done, wall, mapping, plan,
                     built.synapse_bytes)  # fmt: skip


@dataclass
class Actors:
    """The actors of (part of) a plan, their probe recorders (same order) and the core batches by actor."""

    actors: list[Actor]
    recorders: list[BatchRecorder]
    batches: dict[int, CoreBatch]

    def counters(self, mapping: Mapping) -> np.ndarray:
        """(n_cores, N_COUNTERS); rows of cores not in these batches stay zero."""
        out = np.zeros((mapping.n_cores, N_COUNTERS), np.int64)
        for b in self.batches.values():
            out[b.cores] = b.counters
        return out

    @property
    def synapse_bytes(self) -> int:
        return sum(b.synapse_bytes for b in self.batches.values())


def warm_up(net: Network, threads: int | None = None, source: Callable[[Mapping], Source] | None = None) -> None:
    """Two thrown-away steps of ``net`` (fed by ``source``, as the run will be): its kernels, and the
    source's, loaded (or, after an install, compiled) before a timed run, one process of this machine at a
    time (compile_lock)."""
    with compile_lock():
        run_local(net, 2, threads=threads, source=source)


def build_actors(
    net: Network,
    flat: Flat,
    mapping: Mapping,
    plan: Plan,
    transport: Transport,
    steps: int,
    *,
    actor_ids: list[int] | None = None,
    schedule: SpikeSchedule | None = None,
    source: Callable[[Mapping], Source] | None = None,
    unit_factory: Callable[[int], Unit] | None = None,
    trace: RunTrace | WorkerTrace | None = None,
    tap: TapPublisher | None = None,
    threads: int = 1,
) -> Actors:
    """Build the units, recorders and actors of ``actor_ids`` (default: all) wired to ``transport``.

    Shared by the in-process runner and the mesh worker (which builds only its own actors), so both
    step exactly the same units. ``unit_factory(actor)`` replaces every unit (the barrier-floor bench
    uses units that never spike). The caller registers the actors' inboxes with its transport.
    ``trace.sink(actor)`` is where an actor's recorder writes (and ``trace.options`` how); ``tap``
    gives each actor a live-tap port. Recorders are finished (and ``tap`` closed) by the caller. ``threads``:
    each batch's parts that may step at once (a mesh worker keeps 1: its machine's cores step the others)."""
    actors, recorders, batches = [], [], {}
    for a in range(plan.n_actors) if actor_ids is None else actor_ids:
        if unit_factory is not None:
            unit = unit_factory(a)
        elif a == plan.source:
            if source is not None:
                unit = source(mapping)
            else:
                gids = (schedule or SpikeSchedule()).gids_by_step(net, steps + 1)
                unit = ScheduleSource(mapping, flat.n, gids)
            unit.last = plan.first_step(a) + steps  # its step t sends the spikes of t + 1
        else:
            keep_ids = bool(flat.learning) or any(p.var == "w" for p in net.probes)
            unit = batches[a] = CoreBatch(flat, mapping, plan.actor_cores[a], keep_ids=keep_ids, threads=threads)
        actor = Actor(a, unit, plan.first_step(a), plan.neighbours[a], plan.actor_of_core, transport,
                      lead=plan.lead(a), ahead=plan.ahead(a), receivers=plan.receivers(a))  # fmt: skip
        if a == plan.source:
            unit.receivers_done = actor.inbox.latest
        opts = TraceOptions(counter_every=0) if trace is None else trace.options
        rec = BatchRecorder(net, unit, net.probes, actor=a, link=actor, sink=None if trace is None else trace.sink(a),
                            options=opts, counter_every=opts.counter_every)  # fmt: skip
        port = None if tap is None else tap.port(net, mapping, plan, a, unit)
        actor.on_step = chain(rec.record if rec.active else None, port)
        recorders.append(rec)
        actors.append(actor)
    if tap is None:
        _fuse(mapping, plan, actors, recorders)
    return Actors(actors, recorders, batches)


def _fuse(mapping: Mapping, plan: Plan, actors: list[Actor], recorders: list[BatchRecorder]) -> None:
    """Fuse the input source and the batch it feeds when that batch is the only one (it has no neighbour
    but the source) and the source gives blocks (``block``: see Actor.run_fused; ``max_block`` caps them);
    the source actor then has nothing left to do. A network without inputs fuses with an empty source."""
    by_id = {a.id: (a, r) for a, r in zip(actors, recorders, strict=True)}
    s = plan.source
    cores = [a for a in range(plan.n_actors) if a != s]
    if len(cores) != 1 or cores[0] not in by_id:
        return
    (b,) = cores
    if s is not None and (s not in by_id or not hasattr(by_id[s][0].unit, "block")):
        return
    if set(plan.neighbours[b]) - {s}:
        return
    batch_actor, batch_rec = by_id[b]
    source, src_rec = (by_id[s][0].unit, by_id[s][1]) if s is not None else (_NoInput(), None)
    if not batch_actor.unit.bind_source(mapping, source.gids):
        return

    def on_block(t0, k, in_ptr, in_src, spk_ptr, spk_out):
        if src_rec is not None:
            src_rec.record_block(t0 - 1, k, in_ptr, in_src)  # the source records its spikes at their own step
        batch_rec.record_block(t0, k, spk_ptr, spk_out)

    cap = getattr(source, "max_block", None)

    def limit(t: int) -> int:
        due = batch_rec.next_due(t) if src_rec is None else min(batch_rec.next_due(t), src_rec.next_due(t - 1) + 1)
        return int(min(due, 2**62 if cap is None else t + cap - 1))

    source.receivers_done = None  # the batch steps each block as soon as it is given: no one to wait for
    batch_actor.fused_source = source
    batch_actor.on_block = on_block
    batch_actor.block_limit = limit
    if s is not None:
        by_id[s][0].skip = True


class _NoInput:
    """The source of a network without input groups."""

    gids = np.zeros(0, np.int64)

    def block(self, t0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(n + 1, np.int64), np.zeros(0, np.int64)


def chain(*hooks: Callable[[int], None] | None) -> Callable[[int], None] | None:
    """One ``on_step`` hook calling the given ones in order (None entries skipped; None if none is left)."""
    live = [h for h in hooks if h is not None]
    if len(live) <= 1:
        return live[0] if live else None

    def each(t: int) -> None:
        for h in live:
            h(t)

    return each
