"""Placing compartments onto Loihi-1 cores, routing between them, and the resource report.

Rules (loihi-model.md §4.3):
  * a neuron's whole tree lives on one core (joins are core-local);
  * at most ``max_cx`` compartments (1024), ``max_in_axons`` distinct source neurons feeding a core
    (4096), ``max_out_axons`` (source neuron, destination core) pairs leaving a core (4096), and
    ``max_syn_bits`` of synapse memory (16384 x 64 bits) per core;
  * settings that are core-wide registers on the chip (vmin/vmax, noise) must agree on a core, and so
    must the learning epoch of plastic connections into it.

Synapse memory is counted as the chip stores it: for every (input axon, connection) pair one synapse
list with a 10-bit header (4 + 6) and, per synapse, weight bits (rounded up to a supported width),
delay bits, 8 tag bits when the connection learns a tag, and 10 index bits; lists are padded to 64-bit
words. Placement is greedy in group order (whole neurons, bisected when a limit binds), which keeps
populations together and so keeps routing local.

Input groups are not on chip cores: each becomes a virtual *input port* that routes like a core
(the sensor gateway sends through it) and is listed apart in the report.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .arrays import unique
from .flat import Flat

HEADER_BITS = 10
INDEX_BITS = 10
WEIGHT_BITS_MAP = (0, 1, 2, 3, 4, 5, 6, 8)


@dataclass(frozen=True)
class CoreLimits:
    max_cx: int = 1024
    max_in_axons: int = 4096
    max_out_axons: int = 4096
    max_syn_bits: int = 16384 * 64

    def __post_init__(self) -> None:
        for name in ("max_cx", "max_in_axons", "max_out_axons", "max_syn_bits"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"CoreLimits.{name} must be a positive integer, got {v!r}")


class MappingError(ValueError):
    pass


CORES_PER_TILE = 4
TILES_X, TILES_Y = 4, 8  # one Loihi-1 chip: 128 cores = 32 tiles of 4, here a 4 x 8 tile mesh


def tile_xy(core) -> tuple[np.ndarray, np.ndarray]:
    """Mesh coordinates of a core's tile. Cores fill tiles in order, tiles fill a chip row by row, and
    chips sit side by side along x (so a hop between chips is an east-west hop)."""
    core = np.asarray(core)
    chip, tile = core // (CORES_PER_TILE * TILES_X * TILES_Y), (core // CORES_PER_TILE) % (TILES_X * TILES_Y)
    return chip * TILES_X + tile % TILES_X, tile // TILES_X


@dataclass
class Mapping:
    """Who owns what. Core ids 0..n_cores-1 are chip cores; n_cores.. are input ports."""

    n_cores: int  # chip cores
    n_ports: int  # input ports (one per input group)
    core_of: np.ndarray  # (n_gids,) core or port id of every gid
    cores_gids: list[np.ndarray]  # per core/port: its gids in step order (children before parents)
    in_axons: list[np.ndarray]  # per chip core: source gid of each input axon (axon id = position)
    out_ptr: np.ndarray  # (n_gids + 1,) CSR over source gids into out_core/out_axon
    out_core: np.ndarray  # destination core of each (source, core) route
    out_axon: np.ndarray  # axon id at that core
    syn_bits: np.ndarray  # (n_cores,)
    n_syn: np.ndarray  # (n_cores,) synapses stored per core
    limits: CoreLimits
    core_groups: list[list[str]] = field(default_factory=list)

    @property
    def n_total(self) -> int:
        return self.n_cores + self.n_ports

    def is_port(self, core: int) -> bool:
        return core >= self.n_cores

    def routes(self, gid: int) -> tuple[np.ndarray, np.ndarray]:
        a, b = self.out_ptr[gid], self.out_ptr[gid + 1]
        return self.out_core[a:b], self.out_axon[a:b]

    def senders_to(self) -> list[set[int]]:
        """For every core/port, the set of cores/ports that send spikes to it."""
        src_core = np.repeat(self.core_of, np.diff(self.out_ptr))
        out: list[set[int]] = [set() for _ in range(self.n_total)]
        for s, d in set(zip(src_core.tolist(), self.out_core.tolist(), strict=True)):
            out[d].add(s)
        return out

    def out_axon_counts(self) -> np.ndarray:
        src_core = np.repeat(self.core_of, np.diff(self.out_ptr))
        return np.bincount(src_core, minlength=self.n_total)


def _weight_bits(nwb: int) -> int:
    return next(b for b in WEIGHT_BITS_MAP if b >= nwb)


def _bits_per_synapse(flat: Flat) -> np.ndarray:
    """Per connection: stored bits of one synapse."""
    out = []
    for ci, c in enumerate(flat.connections):
        d = flat.delay[flat.conn == ci]
        dly_bits = int(d.max()).bit_length() if d.size else 0
        learns_delay = c.learning is not None and c.learning.dd is not None
        tag_bits = 8 if c.learning is not None and c.learning.dt is not None else 0
        out.append(_weight_bits(c.num_weight_bits) + (6 if learns_delay else dly_bits) + tag_bits + INDEX_BITS)
    return np.array(out, dtype=np.int64)


def _memory(pre: np.ndarray, conn: np.ndarray, bps: np.ndarray) -> tuple[int, int]:
    """(input axons, synapse bits) of a core holding these synapses."""
    if pre.size == 0:
        return 0, 0
    keys = pre * (len(bps) + 1) + conn
    uk, counts = np.unique(keys, return_counts=True)
    words = -(-(HEADER_BITS + counts * bps[uk % (len(bps) + 1)]) // 64)
    return len(unique(pre)), int(words.sum()) * 64


def map_network(flat: Flat, limits: CoreLimits | None = None) -> Mapping:
    """Place, route and check. Output axons depend on where the targets landed, so a core whose
    fan-out exceeds the limit has its groups re-placed with proportionally fewer neurons per core."""
    limits = limits or CoreLimits()
    caps: dict[str, int] = {}
    for _ in range(8):
        m = _place(flat, limits, caps)
        counts = m.out_axon_counts()[: m.n_cores]
        over = np.nonzero(counts > limits.max_out_axons)[0]
        if not over.size:
            return m
        for c in over.tolist():
            n_here = len(m.cores_gids[c])
            shrink = max(1, int(n_here * limits.max_out_axons / counts[c] * 0.9))
            for g in m.core_groups[c]:
                caps[g] = min(caps.get(g, limits.max_cx), shrink)
    c = int(over[0])
    raise MappingError(
        f"core {c} (groups {m.core_groups[c]}) needs {int(counts[c])} output axons > max_out_axons "
        f"{limits.max_out_axons} even after re-placing its groups; split the group or lower its fan-out"
    )


def _place(flat: Flat, limits: CoreLimits, caps: dict[str, int]) -> Mapping:
    """Greedy placement; ``caps`` limits the compartments per core of the named groups."""
    bps = _bits_per_synapse(flat)
    # synapses sorted by the root of their target neuron: a run of neurons is a contiguous slice
    post_root = flat.neuron_of[flat.post] if flat.n_syn else np.zeros(0, np.int64)
    order = np.argsort(post_root, kind="stable")
    s_root, s_pre, s_conn = post_root[order], flat.pre[order], flat.conn[order]
    epoch_of_root = _epochs(flat, post_root)

    core_of = np.full(flat.n, -1, dtype=np.int64)
    cores: list[list[tuple[int, int]]] = []  # per core: (gid_lo, gid_hi) ranges
    core_groups: list[list[str]] = []
    core_key: list = []
    fill = _CoreFill(flat.n, len(bps), bps)

    def open_core(key) -> None:
        cores.append([])
        core_groups.append([])
        core_key.append(key)
        fill.reset()

    def fits(extra: tuple[int, int], n_cx: int) -> tuple[bool, str]:
        if n_cx > limits.max_cx:
            return False, f"{n_cx} compartments > max_cx {limits.max_cx}"
        n_ax, bits = fill.with_(s_pre[extra[0] : extra[1]], s_conn[extra[0] : extra[1]])
        if n_ax > limits.max_in_axons:
            return False, f"{n_ax} input axons > max_in_axons {limits.max_in_axons}"
        if bits > limits.max_syn_bits:
            return False, f"{bits} synapse bits > max_syn_bits {limits.max_syn_bits}"
        return True, ""

    for gs in flat.groups:
        if gs.is_input:
            continue
        gname, base, n, C = gs.name, gs.base, gs.n, gs.cx_per_neuron
        roots = base + np.arange(n) * C + (C - 1)
        # one prototype per group, so the core-wide registers agree within a group by construction
        key = (flat.core_key[base], frozenset(epoch_of_root.get(r) for r in roots.tolist()))
        i = 0
        hint = n  # chunk size to try first: grows after a success, so a binding limit costs few checks
        if gs.new_core and cores and cores[-1]:
            open_core(key)
        while i < n:
            if not cores or core_key[-1] != key:
                open_core(key)
            n_cx = sum(b - a for a, b in cores[-1])
            room = (min(limits.max_cx, caps.get(gname, limits.max_cx)) - n_cx) // C
            k = min(n - i, room, hint)
            ok, why = (False, f"{C} compartments per neuron > max_cx {limits.max_cx}") if k <= 0 else (True, "")
            while k > 0:
                lo = np.searchsorted(s_root, roots[i], side="left")
                hi = np.searchsorted(s_root, roots[i + k - 1], side="right")
                ok, why = fits((lo, hi), n_cx + k * C)
                if ok:
                    break
                k //= 2
            if not ok:
                if cores[-1]:
                    open_core(key)
                    continue
                raise MappingError(
                    f"group {gname!r}: neuron {i} (gids {base + i * C}..{base + i * C + C - 1}) does not fit on an "
                    f"empty core: {why}"
                )
            hint = 2 * k
            lo_g, hi_g = base + i * C, base + (i + k) * C
            cores[-1].append((lo_g, hi_g))
            fill.add(s_pre[lo:hi], s_conn[lo:hi])
            core_of[lo_g:hi_g] = len(cores) - 1
            if gname not in core_groups[-1]:
                core_groups[-1].append(gname)
            i += k
    n_cores = len(cores)
    cores_gids = [np.concatenate([np.arange(a, b) for a, b in rs]) for rs in cores]
    n_ports = 0
    for gs in flat.groups:
        if gs.is_input:
            core_of[gs.base : gs.base + gs.n] = n_cores + n_ports
            cores_gids.append(np.arange(gs.base, gs.base + gs.n))
            core_groups.append([gs.name])
            n_ports += 1

    # input axons per core, and routes per source gid
    syn_core = core_of[flat.post] if flat.n_syn else np.zeros(0, np.int64)
    # one sort by (core, source) gives every core's axon table and synapse memory
    syn_bits = np.zeros(n_cores, np.int64)
    n_syn = np.bincount(syn_core, minlength=n_cores)[:n_cores] if flat.n_syn else np.zeros(n_cores, np.int64)
    o = np.lexsort((flat.pre, syn_core)) if flat.n_syn else np.zeros(0, np.int64)
    sc, sp, sconn = syn_core[o], flat.pre[o], flat.conn[o]
    bounds = np.searchsorted(sc, np.arange(n_cores + 1))
    in_axons: list[np.ndarray] = []
    for c in range(n_cores):
        a, b = bounds[c], bounds[c + 1]
        pre_c = sp[a:b]
        first = np.ones(len(pre_c), bool)
        first[1:] = pre_c[1:] != pre_c[:-1]
        in_axons.append(pre_c[first])
        syn_bits[c] = _memory(pre_c, sconn[a:b], bps)[1]
    rs = np.concatenate(in_axons) if in_axons else np.zeros(0, np.int64)
    rc = np.repeat(np.arange(n_cores), [len(x) for x in in_axons]).astype(np.int64)
    ra = np.concatenate([np.arange(len(x)) for x in in_axons]) if in_axons else np.zeros(0, np.int64)
    o = np.lexsort((rc, rs))
    rs, rc, ra = rs[o], rc[o], ra[o]
    out_ptr = np.zeros(flat.n + 1, np.int64)
    np.cumsum(np.bincount(rs, minlength=flat.n), out=out_ptr[1:])
    return Mapping(n_cores, n_ports, core_of, cores_gids, in_axons, out_ptr, rc.astype(np.int64), ra.astype(np.int64),
                   syn_bits, n_syn.astype(np.int64), limits, core_groups)  # fmt: skip


class _CoreFill:
    """Running input-axon count and synapse memory of the core being filled, updated per accepted chunk,
    so checking a candidate chunk costs time in the chunk's size, not the core's."""

    def __init__(self, n_gids: int, n_conn: int, bps: np.ndarray):
        self.stamp = np.full(n_gids, -1, np.int64)
        self.core = -1
        self.n_conn, self.bps = n_conn, bps
        self.reset()

    def reset(self) -> None:
        self.core += 1
        self.keys = np.zeros(0, np.int64)  # sorted (source, connection) synapse lists on this core
        self.counts = np.zeros(0, np.int64)
        self.n_axons = 0
        self.bits = 0

    def _words(self, counts: np.ndarray, keys: np.ndarray) -> np.ndarray:
        return -(-(HEADER_BITS + counts * self.bps[keys % self.n_conn]) // 64)

    def _delta(self, pre: np.ndarray, conn: np.ndarray):
        keys, cnt = np.unique(pre * self.n_conn + conn, return_counts=True)
        pos = np.searchsorted(self.keys, keys)
        have = pos < len(self.keys)
        have[have] = self.keys[pos[have]] == keys[have]
        old = np.zeros(len(keys), np.int64)
        old[have] = self.counts[pos[have]]
        dbits = 64 * int((self._words(old + cnt, keys) - np.where(have, self._words(old, keys), 0)).sum())
        new_src = unique(pre[self.stamp[pre] != self.core])
        return keys, cnt, have, pos, dbits, new_src

    def with_(self, pre: np.ndarray, conn: np.ndarray) -> tuple[int, int]:
        if pre.size == 0:
            return self.n_axons, self.bits
        _k, _c, _h, _p, dbits, new_src = self._delta(pre, conn)
        return self.n_axons + len(new_src), self.bits + dbits

    def add(self, pre: np.ndarray, conn: np.ndarray) -> None:
        if pre.size == 0:
            return
        keys, cnt, have, pos, dbits, new_src = self._delta(pre, conn)
        self.counts[pos[have]] += cnt[have]
        merged = np.concatenate([self.keys, keys[~have]])
        o = np.argsort(merged, kind="stable")
        self.keys = merged[o]
        self.counts = np.concatenate([self.counts, cnt[~have]])[o]
        self.stamp[new_src] = self.core
        self.n_axons += len(new_src)
        self.bits += dbits


def _epochs(flat: Flat, post_root: np.ndarray) -> dict[int, int]:
    """Learning epoch of the plastic connections into each neuron (root gid -> t_epoch)."""
    out: dict[int, int] = {}
    for spec in flat.learning:
        for r in unique(post_root[flat.conn == spec.conn]).tolist():
            if out.setdefault(r, spec.t_epoch) != spec.t_epoch:
                raise MappingError(
                    f"neuron gid {r}: plastic connections with different t_epoch ({out[r]}, {spec.t_epoch}) target "
                    "it; the learning epoch is core-wide on Loihi-1"
                )
    return out
