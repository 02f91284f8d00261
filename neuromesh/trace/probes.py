"""Probes resolved onto the batch that owns the data, recorded there (no central bottleneck).

A probe names a group (and compartment) or a connection; ``BatchRecorder`` turns it into the local
indices of one batch once, so recording a step is a few appends, and a batch with no probed data
records nothing. Spikes cost one copy of the batch's fired list per step: they are sorted into probes
only when a chunk is cut (every ``flush_steps`` steps or ``flush_s`` seconds), vectorised over the
whole chunk. Each chunk goes to the sink (a trace file) and, if ``keep``, stays in memory for merging.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..network import Network, Probe
from .frames import small_int
from .records import Chunk, Part, ProbeData, merge_parts

__all__ = ["BatchRecorder", "ProbeData", "Sink", "TraceOptions", "merge", "probe_gids", "probe_ids"]


@dataclass(frozen=True)
class TraceOptions:
    """How a run is traced. Recorders cut chunks every ``flush_steps`` steps or ``flush_s`` wall seconds,
    whichever comes first (a killed worker loses at most that much), and sample counters every
    ``counter_every`` steps (0: never; counters are cumulative, so a sparse series loses no total).
    ``fsync`` syncs every frame to disk (survives a machine crash, not only a process crash);
    ``save_network`` keeps the network file in the run directory; ``run_id`` names the run (and its
    live-tap key space); ``meta`` is copied into the manifest (e.g. the input's seed)."""

    flush_steps: int = 1024
    flush_s: float = 1.0
    counter_every: int = 100
    fsync: bool = False
    save_network: bool = True
    run_id: str | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (isinstance(self.flush_steps, int) and self.flush_steps >= 1):
            raise ValueError(f"TraceOptions.flush_steps must be a positive integer, got {self.flush_steps!r}")
        if not (isinstance(self.flush_s, int | float) and self.flush_s > 0):
            raise ValueError(f"TraceOptions.flush_s must be > 0 seconds, got {self.flush_s!r}")
        if not (isinstance(self.counter_every, int) and self.counter_every >= 0):
            raise ValueError(f"TraceOptions.counter_every must be an integer >= 0, got {self.counter_every!r}")


def probe_gids(net: Network, p: Probe) -> np.ndarray:
    """The gids (or, for weights, synapse ids) a probe watches, in the order of its ids."""
    if p.var == "w":
        return net.connections[p.target].syn_base + probe_ids(net, p)
    g = net.groups[p.target]
    return g.gids(p.compartment, None if p.ids is None else np.array(p.ids, np.int64))


def probe_ids(net: Network, p: Probe) -> np.ndarray:
    """The neuron (or synapse) indices a probe reports, within its group (or connection)."""
    n = len(net.connections[p.target].pre) if p.var == "w" else net.groups[p.target].n
    return np.arange(n) if p.ids is None else np.array(p.ids, np.int64)


class Sink(Protocol):
    """Where a recorder's chunks go besides memory (``TraceWriter`` is the one that writes files)."""

    def declare(self, part: Part) -> None: ...

    def write_chunk(self, actor: int, chunk: Chunk) -> None: ...


class BatchRecorder:
    """Records the probes whose data live in one CoreBatch (or input source), and its counters.

    ``link`` is whatever counts the actor's traffic (the ``Actor``: ``packets_sent``, ``bytes_sent``,
    ``barrier_wait_s``); counters are sampled every ``counter_every`` steps and at ``finish``.
    """

    def __init__(self, net: Network, batch, probes: list[Probe], *, actor: int = 0, link=None, sink: Sink | None = None,
                 keep: bool = True, options: TraceOptions = TraceOptions(), counter_every: int = 0):  # fmt: skip
        self.batch = batch
        self.offset = getattr(batch, "record_offset", 0)
        self.link, self.sink, self.keep, self.options = link, sink, keep, options
        self.counter_every = counter_every
        self.spike_probes = []  # (probe index, local -> neuron id or -1)
        self.state_probes = []  # (probe index, var, local idx, every)
        self.weight_probes = []  # (probe index, global synapse ids, every)
        columns = {}
        n_local = len(batch.gids)
        for pi, p in enumerate(probes):
            gids = probe_gids(net, p)
            if p.var == "w":
                have = np.isin(gids, getattr(batch, "syn_ids", np.zeros(0, np.int64)))
                if have.any():
                    self.weight_probes.append((pi, gids[have], p.every))
                    columns[pi] = np.nonzero(have)[0]
                continue
            local = batch.lut[gids] if hasattr(batch, "lut") else np.full(len(gids), -1)
            have = local >= 0
            if not have.any():
                continue
            if p.var == "spikes":
                to_id = np.full(n_local, -1, np.int64)
                to_id[local[have]] = probe_ids(net, p)[have]
                self.spike_probes.append((pi, to_id))
            else:
                self.state_probes.append((pi, p.var, local[have], p.every))
                batch.observe(local[have])
                columns[pi] = np.nonzero(have)[0]
        self.part = Part(actor, [int(c) for c in getattr(batch, "cores", [])], columns)
        self._has_series = bool(self.state_probes or self.weight_probes)
        self.active = bool(self.spike_probes or self._has_series or self.counter_every)
        if self.active and sink is not None:
            sink.declare(self.part)
        self._last = None  # last step recorded
        self._sampled = None  # last step whose counters were sampled
        self._reset(None)

    def _reset(self, t1: int | None) -> None:
        self._t0 = None if t1 is None else t1 + 1
        self._flush_at = math.inf if t1 is None else t1 + self.options.flush_steps
        self._fired: list[tuple[np.ndarray, np.ndarray]] = []  # pieces of (steps, local ids), in step order
        self._series: dict[int, list] = {pi: [] for pi, *_ in self.state_probes + self.weight_probes}
        self._counters: list[tuple] = []
        self._deadline = time.monotonic() + self.options.flush_s

    def record(self, t: int) -> None:
        """After step t (the actor's ``on_step``): append this step's data; cut a chunk when due.
        This runs every step of every recording actor, so it only appends (see the module docstring)."""
        b = self.batch
        t += self.offset
        if self._t0 is None:
            self._t0, self._flush_at = t, t + self.options.flush_steps - 1
        if self.spike_probes:
            n = b.n_spk
            if n:
                self._fired.append((np.full(n, t, np.int64), b.spk_buf[:n].copy()))
        if self._has_series:
            self._record_series(b, t)
        if self.counter_every and t % self.counter_every == 0:
            self._sample(t)
        self._last = t
        if t >= self._flush_at or time.monotonic() >= self._deadline:
            self.flush()

    def next_due(self, t: int) -> float:
        """The first step >= t at which this recorder samples state, weights or counters (inf: never), so a
        fused actor can end its block there (record_block samples only at a block's last step)."""
        everys = [e for *_, e in self.state_probes] + [e for *_, e in self.weight_probes]
        if self.counter_every:
            everys.append(self.counter_every)
        t += self.offset
        return min((-(-t // e) * e for e in everys), default=math.inf) - self.offset

    def record_block(self, t0: int, k: int, ptr: np.ndarray, ids: np.ndarray) -> None:
        """Steps t0 .. t0+k-1 of a fused actor at once: ``ids[ptr[s]:ptr[s+1]]`` are the local ids that fired
        at step t0 + s; state, weights and counters are those after the last step (the actor ends blocks
        where they are due, see next_due). Same records as ``record`` called once per step."""
        if k <= 0:
            return
        t_first, t_last = t0 + self.offset, t0 + k - 1 + self.offset
        if self._t0 is None:
            self._t0, self._flush_at = t_first, t_first + self.options.flush_steps - 1
        if self.spike_probes and ptr[k] > ptr[0]:  # the block's spikes as one piece
            steps = t_first + np.repeat(np.arange(k, dtype=np.int64), np.diff(ptr[: k + 1]))
            self._fired.append((steps, ids[ptr[0] : ptr[k]].copy()))
        if self._has_series:
            self._record_series(self.batch, t_last)
        if self.counter_every and t_last % self.counter_every == 0:
            self._sample(t_last)
        self._last = t_last
        if t_last >= self._flush_at or time.monotonic() >= self._deadline:
            self.flush()

    def _record_series(self, b, t: int) -> None:
        for pi, var, local, every in self.state_probes:
            if t % every == 0:
                self._series[pi].append((t, b.state(var, local)))
        for pi, syn, every in self.weight_probes:
            if t % every == 0:
                self._series[pi].append((t, b.weights(syn)))

    def _sample(self, t: int) -> None:
        lk = self.link
        link = (0, 0, 0) if lk is None else (lk.packets_sent, lk.bytes_sent, int(lk.barrier_wait_s * 1e9))
        core = getattr(self.batch, "counters", None)
        self._counters.append((t, link, None if core is None else core.copy()))
        self._sampled = t

    def flush(self) -> Chunk | None:
        """Cut the steps recorded since the last chunk into a chunk (sink, memory); None if none."""
        if self._t0 is None or self._last is None or self._last < self._t0:
            return None
        chunk = Chunk(self._t0, self._last, self._sorted_spikes(), {})
        for pi, rows in self._series.items():
            if rows:
                chunk.series[pi] = (np.array([t for t, _ in rows], np.int64), np.stack([v for _, v in rows]))
        if self._counters:
            chunk.counter_steps = np.array([t for t, _, _ in self._counters], np.int64)
            chunk.link_counters = np.array([lk for _, lk, _ in self._counters], np.int64)
            if self._counters[0][2] is not None:
                chunk.core_counters = np.stack([c for _, _, c in self._counters])
        if self.sink is not None:
            self.sink.write_chunk(self.part.actor, chunk)
        if self.keep:
            self.part.chunks.append(chunk)
        self._reset(self._last)
        return chunk

    def _sorted_spikes(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        if not self._fired:
            return {}
        steps = np.concatenate([s for s, _ in self._fired])
        fired = np.concatenate([i for _, i in self._fired])
        out = {}
        for pi, to_id in self.spike_probes:  # kept as narrow ints: a long run holds every spike until it ends
            ids = to_id[fired]
            m = ids >= 0
            if m.any():
                out[pi] = (small_int(steps[m]), small_int(ids[m]))
        return out

    def finish(self) -> None:
        """At the end of the run: a last counter sample (so the totals are in the record), a last chunk."""
        if self.counter_every and self._last is not None and self._last != self._sampled:
            self._sample(self._last)
        self.flush()


def merge(net: Network, probes: list[Probe], recorders: list[BatchRecorder]) -> dict[str, ProbeData]:
    """Combine in-memory recorders (each flushed first) into one ProbeData per probe, in global ids."""
    for r in recorders:
        r.flush()
    return merge_parts(probes, [probe_ids(net, p) for p in probes], [r.part for r in recorders])
