"""What recorders produce and how it is merged: chunks of steps, per-actor parts, per-probe results.

A recorder cuts its record into ``Chunk``s (one per flush interval); the chunks of one actor, with the
columns that actor holds of each state/weight probe, form a ``Part``. The same ``Part``s come from
memory (``BatchRecorder``) or from trace files (the reader), and ``merge_parts`` turns any set of them into
one ``ProbeData`` per probe in global ids, so a run in memory and a run read back from disk go
through one code path and cannot disagree.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..arrays import unique
from ..network import Probe
from .frames import TraceFormatError, pack_array, small_int, unpack_array

# the kernel's per-core counters, in its order (core/kernel.py CNT_*): the reader takes the width from the
# data, so a file written by a kernel with more counters still reads (the extras as "counter<k>")
CORE_COUNTERS = ("spikes", "syn_events", "active_updates", "inactive_updates", "learning_updates", "spike_msgs",
                 "hops_ew", "hops_ns")  # fmt: skip
LINK_COUNTERS = ("packets_sent", "bytes_sent", "barrier_wait_ns")
_NO_STEPS = np.zeros(0, np.int64)


@dataclass
class ProbeData:
    """What one probe recorded. Spikes: parallel arrays of step and neuron index. States / weights:
    one row per sampled step (``steps``), one column per selected neuron / synapse (``ids``)."""

    probe: Probe
    ids: np.ndarray
    steps: np.ndarray = field(default_factory=lambda: _NO_STEPS)
    values: np.ndarray | None = None  # (len(steps), len(ids)) for u / v / w
    spike_steps: np.ndarray = field(default_factory=lambda: _NO_STEPS)
    spike_ids: np.ndarray = field(default_factory=lambda: _NO_STEPS)


@dataclass
class Chunk:
    """Everything one actor recorded in steps t0..t1 (one trace-file frame)."""

    t0: int
    t1: int
    spikes: dict[int, tuple[np.ndarray, np.ndarray]]  # probe index -> (steps, neuron ids)
    series: dict[int, tuple[np.ndarray, np.ndarray]]  # probe index -> (steps (k,), values (k, n columns))
    counter_steps: np.ndarray = field(default_factory=lambda: _NO_STEPS)
    core_counters: np.ndarray | None = None  # (k, n cores of the actor, len(CORE_COUNTERS)), cumulative
    link_counters: np.ndarray | None = None  # (k, len(LINK_COUNTERS)), cumulative

    def to_frame(self, actor: int) -> dict:
        f = {
            "kind": "chunk",
            "actor": actor,
            "t0": self.t0,
            "t1": self.t1,
            "spikes": {pi: [pack_array(small_int(s)), pack_array(small_int(i))] for pi, (s, i) in self.spikes.items()},
            "series": {pi: [pack_array(small_int(s)), pack_array(small_int(v))] for pi, (s, v) in self.series.items()},
        }
        if self.link_counters is not None:
            f["counters"] = [pack_array(self.counter_steps), pack_array(self.link_counters)]
            if self.core_counters is not None:
                f["counters"].append(pack_array(self.core_counters))
        return f

    @classmethod
    def from_frame(cls, f: dict, where: str) -> Chunk:
        try:
            pairs = {
                key: {int(pi): (unpack_array(a, where), unpack_array(b, where)) for pi, (a, b) in f[key].items()}
                for key in ("spikes", "series")
            }
            c = cls(int(f["t0"]), int(f["t1"]), pairs["spikes"], pairs["series"])
            if "counters" in f:
                arrays = [unpack_array(a, where) for a in f["counters"]]
                c.counter_steps, c.link_counters = arrays[0], arrays[1]
                c.core_counters = arrays[2] if len(arrays) > 2 else None
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise TraceFormatError(f"{where}: malformed chunk frame ({type(e).__name__}: {e})") from None
        return c


@dataclass
class Part:
    """One actor's record: which columns of each state/weight probe it holds, and its chunks in order."""

    actor: int
    cores: list[int]
    columns: dict[int, np.ndarray]
    chunks: list[Chunk] = field(default_factory=list)

    @property
    def last_step(self) -> int | None:
        """The last step this part recorded completely (None: nothing yet)."""
        return self.chunks[-1].t1 if self.chunks else None


def _upto(steps: np.ndarray, end: int | None) -> np.ndarray:
    return np.ones(len(steps), bool) if end is None else steps <= end


def _merged_spikes(got: list[tuple[np.ndarray, np.ndarray]], end: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Chunks' (steps, ids) as int64, sorted by step then id, up to step ``end``. Cast while concatenated,
    masked and sorted only where needed (one actor's chunks are in order already): a concatenation, a cast,
    a mask and a sort, each a copy, held ~48 bytes per spike at once, most of a long run's memory."""
    s = np.concatenate([g[0] for g in got], dtype=np.int64)
    i = np.concatenate([g[1] for g in got], dtype=np.int64)
    if end is not None and len(s) and s.max() > end:
        keep = s <= end
        s, i = s[keep], i[keep]
    ds = np.diff(s)
    if (ds < 0).any() or ((ds == 0) & (np.diff(i) < 0)).any():
        o = np.lexsort((i, s))
        s, i = s[o], i[o]
    return s, i


def merge_parts(probes: list[Probe], ids: list[np.ndarray], parts: list[Part], end: int | None = None
                ) -> dict[str, ProbeData]:  # fmt: skip
    """One ProbeData per probe, in the probe's id order, from every part's chunks up to step ``end``."""
    out = {}
    for pi, p in enumerate(probes):
        d = ProbeData(p, ids[pi])
        if p.var == "spikes":
            got = [c.spikes[pi] for part in parts for c in part.chunks if pi in c.spikes]
            if got:
                d.spike_steps, d.spike_ids = _merged_spikes(got, end)
        else:
            holders = [part for part in parts if pi in part.columns]
            for k, part in enumerate(holders):
                got = [c.series[pi] for c in part.chunks if pi in c.series]
                steps = np.concatenate([g[0] for g in got]).astype(np.int64) if got else _NO_STEPS
                keep = _upto(steps, end)
                if k == 0:
                    d.steps = steps[keep]
                    d.values = np.zeros((len(d.steps), len(d.ids)), np.int64)
                elif not np.array_equal(steps[keep], d.steps):
                    raise TraceFormatError(
                        f"probe {p.name}: actor {part.actor} sampled steps that actor {holders[0].actor} did not"
                    )
                if got:
                    d.values[:, part.columns[pi]] = np.concatenate([g[1] for g in got])[keep]
        out[p.name] = d
    return out


@dataclass
class Counters:
    """Cumulative per-core and per-actor counters at each sampled step; -1 where an actor has no sample.

    ``core[k, c, j]``: counter ``core_names[j]`` of chip core c up to step ``steps[k]``.
    ``link[k, a, j]``: counter ``LINK_COUNTERS[j]`` of ``actors[a]`` (an actor runs ``actor_cores[a]``:
    one core, or a worker's batch of cores, none for the input source; packets, bytes and barrier
    waits belong to the actor).
    """

    steps: np.ndarray
    core: np.ndarray
    actors: list[int]
    actor_cores: list[list[int]]
    link: np.ndarray

    @property
    def core_names(self) -> tuple[str, ...]:
        return core_counter_names(self.core.shape[2])

    @property
    def packets_sent(self) -> np.ndarray:
        return self.link[:, :, 0]

    @property
    def bytes_sent(self) -> np.ndarray:
        """Spike payload bytes sent to other actors (4 per axon id; message framing not included)."""
        return self.link[:, :, 1]

    @property
    def barrier_wait_s(self) -> np.ndarray:
        return np.where(self.link[:, :, 2] >= 0, self.link[:, :, 2] / 1e9, np.nan)


def core_counter_names(n: int) -> tuple[str, ...]:
    return CORE_COUNTERS[:n] + tuple(f"counter{k}" for k in range(len(CORE_COUNTERS), n))


def merge_counters(parts: list[Part], n_cores: int, end: int | None = None) -> Counters | None:
    """The counter series of every part that sampled counters, aligned on the union of sample steps."""
    sampled = [(p, [c for c in p.chunks if c.link_counters is not None]) for p in parts]
    sampled = sorted(((p, cs) for p, cs in sampled if cs), key=lambda pc: pc[0].actor)
    if not sampled:
        return None
    per = []
    for p, cs in sampled:
        steps = np.concatenate([c.counter_steps for c in cs]).astype(np.int64)
        keep = _upto(steps, end)
        link = np.concatenate([c.link_counters for c in cs])[keep]
        core = np.concatenate([c.core_counters for c in cs])[keep] if cs[0].core_counters is not None else None
        per.append((p, steps[keep], link, core))
    steps = unique(np.concatenate([s for _, s, _, _ in per]))
    width = max((cc.shape[2] for *_, cc in per if cc is not None), default=len(CORE_COUNTERS))
    core = np.full((len(steps), n_cores, width), -1, np.int64)
    link = np.full((len(steps), len(per), len(LINK_COUNTERS)), -1, np.int64)
    for a, (p, s, lk, cc) in enumerate(per):
        rows = np.searchsorted(steps, s)
        link[rows, a] = lk
        if cc is not None:
            core[rows[:, None], np.asarray(p.cores)[None, :]] = cc
    return Counters(steps, core, [p.actor for p, *_ in per], [list(p.cores) for p, *_ in per], link)
