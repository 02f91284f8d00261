"""CoreBatch: one or more co-located cores compiled to arrays and stepped as a pure function.

A batch of one core is Loihi's core; a batch of every core in a worker is the same arithmetic with the
per-core overhead paid once per step instead of once per core (spikes between its cores are routed
inside the kernel). Both give bit-identical results because every compartment, synapse and random draw
is identified by its global id, not by its position in the batch.

``step(t, packets)`` is the whole contract: the packets emitted at step t-1 by every sender go in, the
state advances by one step, and the packets of step t come out, one per receiving actor. No clocks, no
I/O, no event loop. Packets are validated before anything is touched.

Synapses are stored grouped by presynaptic source (kernel.LAST_OF_AXON says how), so a spike's synapses
in the batch are one contiguous range whatever the number of cores they reach.

A big batch is cut into parts that step at once on numba's threads (set_parts): each a run of bitmap
words that no dendritic tree crosses, so no two parts touch the same word, compartment or counter row.
Such a batch holds its cores interleaved, each part every k-th one, and sorts each step's fired somas
back into the order of its cores sorted.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import get_num_threads

from ..arrays import unique
from ..flat import Flat, P
from ..mapping import Mapping, tile_xy
from ..model import fixedpoint as fx
from ..model.compartment import STACK_V, THR_PASS_V
from ..model.dendrite import AND
from ..packet import Packet, PacketError
from . import kernel as K
from .outbox import Outbox
from .sync import SYNC_LEN

_EMPTY = np.zeros(0, np.int64)
# compartments a part needs to be worth a thread: a parallel region costs a few us a step (2.3 us empty on
# this VM), and 2048 of SLAM's compartments (~2.6 active updates per 10, ~30 ns each) are ~15 us of work
MIN_PART_CX = 2048


def _zeros(*dims_dtype):
    return tuple(np.zeros((0,) * nd, dt) for nd, dt in dims_dtype)


_I1, _I2, _I3 = (1, np.int64), (2, np.int64), (3, np.int64)
# argument tuples of the learning kernels for a batch without plastic synapses (never called, but
# run_block is compiled for one set of types)
_NO_LEARNING = (
    _zeros(_I1, _I1, _I1, _I2, _I1, _I1, _I1, _I1, _I1, _I2, _I1, _I1, _I1, _I1, _I1, _I2, _I2, _I2, _I1,
           (1, np.bool_), _I3, _I3, (1, np.bool_), (1, np.bool_)),
    _zeros(_I1, _I1, _I1, _I1, _I1, (1, np.int16), (1, np.int32), (1, np.uint8), (1, np.int16), _I1, _I1, _I1, _I1,
           _I3, _I3, _I1, _I1, _I1, (1, np.bool_), _I2, _I2, _I2, _I2, _I2, (1, np.bool_), (1, np.bool_),
           (1, np.bool_)),
    _EMPTY,
    np.zeros(0, np.bool_),
)  # fmt: skip


class CoreBatch:
    def __init__(self, flat: Flat, mapping: Mapping, cores: Sequence[int], keep_ids: bool = True, threads: int = 1):
        """``keep_ids``: keep each synapse's global id and mantissa (6 bytes a synapse), which weight probes
        need (learning keeps the mantissas anyway). ``threads``: how many parts the step may run at once
        (set_parts)."""
        cores = sorted(int(c) for c in cores)
        bad = [c for c in cores if not 0 <= c < mapping.n_cores]
        if bad or not cores:
            raise ValueError(f"CoreBatch: cores must be chip cores in [0, {mapping.n_cores}), got {list(cores)}")
        in_order = np.concatenate([mapping.cores_gids[c] for c in cores])
        n = len(in_order)
        k = min(int(threads), n // MIN_PART_CX)
        if k > 1:  # each part takes every k-th core (see set_parts), and so its share of every group
            cores = [c for j in range(k) for c in cores[j::k]]
        self.cores = cores
        self.seed = flat.seed
        self.gids = np.concatenate([mapping.cores_gids[c] for c in cores])
        lut = np.full(flat.n, -1, np.int64)
        lut[self.gids] = np.arange(n)
        self.lut = lut
        # a step's fired somas are put back in the order of the cores sorted (kernel.step), as if uncut: rows
        # rank (a compartment's place in that order), the compartment at each place, and room to sort in
        self.spk_order = np.zeros((3, 0), np.int64)
        if k > 1:
            rank = np.empty(n, np.int64)
            rank[lut[in_order]] = np.arange(n)
            self.spk_order = np.stack([rank, lut[in_order], np.zeros(n, np.int64)])
        self.cx_core = np.repeat(np.arange(len(cores)), [len(mapping.cores_gids[c]) for c in cores]).astype(np.int32)
        prm = flat.params[:, self.gids].copy()
        for row in (P["child_a"], P["child_b"]):
            has = prm[row] >= 0
            prm[row, has] = lut[prm[row, has]]
        # which path of the kernel updates each compartment (kernel.C_*): point neurons, leaves, and the rest
        general = (prm[P["child_a"]] >= 0) | (prm[P["is_root"]] == 0) | (prm[P["noise_target"]] != 0)
        leaf = (prm[P["child_a"]] < 0) & (prm[P["is_root"]] == 0) & (prm[P["noise_target"]] == 0)
        leaf &= prm[P["join_op"]] != AND  # an AND without children never spikes: _general knows that
        leaf_kind = np.where(prm[P["thr_mode"]] == THR_PASS_V, K.C_LEAF_PASS,
                             np.where(prm[P["stack_out"]] == STACK_V, K.C_LEAF_V, K.C_LEAF_U))  # fmt: skip
        path = np.where(leaf, leaf_kind, np.where(general, K.C_TREE, K.C_POINT))
        sizes = [len(mapping.cores_gids[c]) for c in cores]
        self.core_ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        # the kernel does not visit a compartment that rests in one step to return it to rest (rests_in_one_step),
        # it only counts that update (``pendm``: those whose last update was the last step's and left state)
        rests = rests_in_one_step(prm)
        # noisy and biased compartments may change every step; the others only when live or poked
        always = ((prm[P["noise_target"]] != 0) | (prm[P["bias"]] != 0)) & ~rests
        self.live = np.where(always, K.LIVE_ALWAYS, K.LIVE_NO).astype(np.int8)
        parent = np.full(n, -1, np.int64)
        for row in (P["child_a"], P["child_b"]):
            has = prm[row] >= 0
            parent[prm[row, has]] = np.nonzero(has)[0]
        child = np.nonzero(parent >= 0)[0]
        if (parent[child] <= child).any():  # the kernel's scan relies on it (the mapper's step order)
            raise AssertionError("batch: a parent compartment precedes its child in step order")
        self.kind, self.ptab = prototypes(prm, path, parent)

        # input-axon space of the batch: the cores' axon tables back to back
        n_ax = np.array([len(mapping.in_axons[c]) for c in cores], np.int64)
        self.n_axons = dict(zip(cores, n_ax.tolist(), strict=True))
        self.axon_base = dict(zip(cores, (np.cumsum(n_ax) - n_ax).tolist(), strict=True))
        self._base_lut = np.full(mapping.n_total, -1, np.int64)  # core id -> first batch axon id (-1: not here)
        self._nax_lut = np.zeros(mapping.n_total, np.int64)
        for c in cores:
            self._base_lut[c] = self.axon_base[c]
            self._nax_lut[c] = self.n_axons[c]
        in_batch = lut[flat.post] >= 0 if flat.n_syn else np.zeros(0, bool)
        syn = np.nonzero(in_batch)[0]
        pre, post = flat.pre[syn], lut[flat.post[syn]]
        # synapses by source, then target (kernel.LAST_OF_AXON): a spike's synapses here are one range
        o = np.lexsort((syn, post, pre))
        syn, pre, post = syn[o], pre[o], post[o]
        # each synapse's input axon: (core, source) ranked in the cores' axon tables back to back
        n_gids = np.int64(flat.n)
        wire_keys = np.concatenate([c * n_gids + mapping.in_axons[c] for c in cores]) if cores else _EMPTY
        by_key = np.argsort(wire_keys)  # the cores may be interleaved
        ax = by_key[np.searchsorted(wire_keys[by_key], mapping.core_of[flat.post[syn]] * n_gids + pre)]
        id_dtype = np.int32 if flat.n_syn < 2**31 else np.int64
        self.syn_ids = syn.astype(id_dtype) if keep_ids else np.zeros(0, id_dtype)  # global ids, kernel order
        sources, src = np.unique(pre, return_inverse=True)  # gids of the presynaptic sources, batch id
        src = src.ravel()
        src_ptr = np.zeros(len(sources) + 1, np.int32 if len(syn) < 2**31 else np.int64)
        np.cumsum(np.bincount(src, minlength=len(sources)), out=src_ptr[1:])
        # each source's synapse range, [part_ptr[c, 0], part_ptr[c, -1]); the columns between split it where
        # the batch is cut into parts (set_parts)
        self.part_ptr = np.stack([src_ptr[:-1], src_ptr[1:]], 1)
        inputs = np.nonzero(flat.is_input[sources])[0]  # the sources a fused input unit may feed (bind_source)
        self._input_sources = (sources[inputs], inputs)
        first = np.ones(len(syn), bool)
        first[1:] = ax[1:] != ax[:-1]
        last = np.ones(len(syn), bool)
        last[:-1] = first[1:]
        self.ax_start = np.full(int(n_ax.sum()), -1, np.int32 if len(syn) < 2**31 else np.int64)
        self.ax_start[ax[first]] = np.nonzero(first)[0]
        if (self.ax_start < 0).any():  # the mapper makes an axon only for a (source, core) with synapses
            raise AssertionError("batch: an input axon without synapses")
        # the batch source id of each input axon (the learning traces need it), and the per-core event counts
        # of a delivered axon: (its core, its synapses), also grouped by source (kernel.count_events)
        ax_src = src[first][np.argsort(ax[first])]
        self._ax_src = ax_src if flat.learning else _EMPTY
        ax_len = np.bincount(ax, minlength=len(self.ax_start))
        self._ax_cnt = np.stack([np.repeat(np.arange(len(cores)), n_ax), ax_len], 1).astype(np.int32)
        by_src = np.argsort(ax_src, kind="stable")
        self._src_cnt = self._ax_cnt[by_src]
        self._src_ax_ptr = np.zeros(len(sources) + 1, np.int64)
        np.cumsum(np.bincount(ax_src, minlength=len(sources)), out=self._src_ax_ptr[1:])
        # compact per-synapse storage (9-15 bytes): target (LAST_OF_AXON in its sign bit), actual weight,
        # delay, the mantissa only where learning or weight probes read it, the tag only where a rule learns one
        self.s_post = post.astype(np.int32) | np.where(last, K.LAST_OF_AXON, np.int32(0))
        plastic = bool(flat.learning)
        self.s_w = flat.w[syn].astype(np.int16) if keep_ids or plastic else np.zeros(0, np.int16)
        self.s_wact = flat.w_act[syn].astype(np.int32)
        self.s_delay = flat.delay[syn].astype(np.uint8)
        self.s_tag = np.zeros(len(syn) if any("t" in s.rules for s in flat.learning) else 0, np.int16)
        # the batch source id of each compartment (-1: a soma without synapses here, or not a soma)
        self.soma_src = np.full(n, -1, np.int64)
        here = lut[sources] >= 0
        self.soma_src[lut[sources[here]]] = np.nonzero(here)[0]

        # routes of this batch's somas, one per destination core (mapping.routes)
        is_root = prm[P["is_root"]] == 1
        out_ptr = np.zeros(n + 1, np.int64)
        dst, axn = [], []
        for i in np.nonzero(is_root)[0]:
            d, a = mapping.routes(self.gids[i])
            out_ptr[i + 1] = len(d)
            dst.append(d)
            axn.append(a)
        np.cumsum(out_ptr, out=out_ptr)
        dst = np.concatenate(dst) if dst else _EMPTY
        axn = np.concatenate(axn) if axn else _EMPTY
        here = np.zeros(mapping.n_total, bool)
        here[cores] = True
        internal = here[dst]  # delivered from the soma's source range next step (soma_src), not routed
        self.outbox = Outbox(unique(dst[~internal]).tolist())
        # per soma: its number of routes (spike messages per spike) and their tile hops east-west / north-south
        src_xy = tile_xy(mapping.core_of[self.gids])
        dst_xy = tile_xy(dst)
        owner = np.repeat(np.arange(n), np.diff(out_ptr))
        self.route_cost = np.zeros((n, 3), np.int64)
        np.add.at(self.route_cost[:, 0], owner, 1)
        np.add.at(self.route_cost[:, 1], owner, np.abs(dst_xy[0] - src_xy[0][owner]))
        np.add.at(self.route_cost[:, 2], owner, np.abs(dst_xy[1] - src_xy[1][owner]))
        # routes to other actors' cores: destination slot and the axon id there
        self.out_ptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(owner[~internal], minlength=n), out=self.out_ptr[1:])
        self.out_slot = self.outbox.slots(dst[~internal])
        self.out_axon = axn[~internal].astype(np.uint32)
        self.out_buf = np.zeros(len(self.out_axon), np.uint32)
        self.loop_src = np.zeros(n + 1, np.int64)  # the batch sources of the somas fired last step
        self.loop_n = np.zeros(1, np.int64)
        self.slot_ptr = np.zeros(len(self.outbox.cores) + 1, np.int64)
        self._starts = np.zeros(0, np.int64)  # first synapses of the input axons of a step (grown on demand)

        # state
        learns_delay = any("d" in s.rules for s in flat.learning)  # a learned delay may grow to the maximum
        self.max_delay = 62 if learns_delay else (int(self.s_delay.max()) if len(syn) else 0)
        self.u = np.zeros(n, np.int64)
        self.v = np.zeros(n, np.int64)
        self.ref = np.zeros(n, np.int64)
        ring = 1 << self.max_delay.bit_length()  # slots for t .. t + max_delay, a power of two: a mask, no division
        # int32: q is read modulo 2^22 (kernel: wrap to Q_BITS), and int32 sums wrap modulo 2^32
        self.Q = np.zeros((ring, n), np.int32)
        # the kernel's bitmaps (64 compartments a word): who to visit next step, who has input per delay slot,
        # who was poked by a child this step; compartments that may change every step are always visited
        words = (n + 63) // 64
        self.qmask = np.zeros((ring, words), np.uint64)
        self.pokem = np.zeros(words, np.uint64)
        self.visit = _bitmap(np.nonzero(self.live == K.LIVE_ALWAYS)[0], words)
        # column 0: the compartments that rest in one step; 1: those of them that are unbiased leaves (their rest
        # is 0, the kernel updates them first, on their own path); 2: the biased ones (an update at rest is
        # active, so it is counted every step they are not visited)
        biased = prm[P["bias"]] != 0
        self.lazym = np.stack([_bitmap(np.nonzero(r)[0], words) for r in
                               (rests, rests & ~biased & (path >= K.C_LEAF_U), rests & biased)], 1)  # fmt: skip
        self.pendm = np.zeros(words, np.uint64)
        self._observed = np.zeros(n, np.bool_)  # whose u and v ``state`` may read (observe)
        ends = self.cx_core[np.minimum(64 * np.arange(words) + 63, n - 1)]
        self.wcore = np.where(self.cx_core[64 * np.arange(words)] == ends, ends, -1).astype(np.int32)  # -1: cores
        self.val = np.zeros(n, np.int64)
        self.spk = np.zeros(n, np.bool_)
        self.spk_buf = np.zeros(n, np.int64)
        self.fired_t = np.full(n, -1, np.int64)
        self.n_spk = 0
        self.counters = np.zeros((len(cores), K.N_COUNTERS), np.int64)
        self._learning = L = _LearningState(flat, self, syn, src) if flat.learning and len(syn) else None
        self._block_learning = (L.lt_args, L.le_args, L.epoch, L.due) if L else _NO_LEARNING
        self._ext = np.zeros(2 * len(self.loop_src), np.int64)  # the sources delivered at a step (for learning)
        self._sync = np.zeros(SYNC_LEN, np.int64)  # kernel.run_block's scratch (core/sync.py)
        # where the batch may be cut into parts: word boundaries that no dendritic tree crosses
        cross = np.zeros(n + 2, np.int64)
        np.add.at(cross, child + 1, 1)  # a child i and its parent j > i: boundaries i+1 .. j are crossed
        np.add.at(cross, parent[child] + 1, -1)
        words = np.arange(1, (n + 63) // 64)
        self._cuts = words[np.cumsum(cross)[64 * words] == 0]
        self.set_parts(threads)

    # ------------------------------------------------------------------ parts run at once
    def set_parts(self, threads: int) -> None:
        """Cut the batch into up to ``threads`` parts of about equal numbers of compartments, at word
        boundaries that no tree crosses, each of at least MIN_PART_CX compartments; kernel.step runs the
        parts on numba's threads. Any cut gives the same results.

        A batch built for k > 1 parts holds its cores interleaved (every k-th core, in turn), so each part
        takes its share of every group: SLAM's groups are placed on runs of cores and work at different
        phases of its cycle, so contiguous parts took turns (phase 2, the likelihood trees: 121 us on one
        part, 40 on the other). Measured side by side, SLAM env 2 on two threads: 12.4-14.9k -> 15.4-17.5k
        steps/s. Cutting by the work each core had done (active updates and synaptic events) instead was
        slower: B1 on 2 threads ran 19-22k steps/s re-cut so, 25.4k on the equal cut (1 thread: 12-18k)."""
        n = len(self.gids)
        k = max(1, min(int(threads), n // MIN_PART_CX, len(self._cuts) + 1))
        lo = [0]
        for j in range(1, k):
            c = int(self._cuts[np.argmin(np.abs(64 * self._cuts - n * j / k))]) * 64
            if c > lo[-1]:
                lo.append(c)
        self._apply_cut(np.array(lo + [n], np.int64))

    def _apply_cut(self, part_lo: np.ndarray) -> None:
        self.part_lo = part_lo
        self.n_parts = len(part_lo) - 1
        # where each source's synapses (sorted by target) reach each part's first compartment
        first, end = self.part_ptr[:, 0], self.part_ptr[:, -1]
        n_src = len(first)
        post = self.s_post & K.POST
        owner = np.repeat(np.arange(n_src), end - first)
        self.part_ptr = np.empty((n_src, self.n_parts + 1), first.dtype)
        self.part_ptr[:, 0] = first
        self.part_ptr[:, -1] = end
        for j in range(1, self.n_parts):
            self.part_ptr[:, j] = first + np.bincount(owner[post < part_lo[j]], minlength=n_src)
        self._part_cnt = np.zeros((self.n_parts, len(self.cores), K.N_COUNTERS), np.int64)
        self._part_n = np.zeros(self.n_parts, np.int64)
        self._pack()

    def _pack(self) -> None:
        """step()'s arguments after (t, seed, axons, n_axons), in kernel.step's order (run_block indexes it)."""
        self._step_args = (
            self.loop_src, self.loop_n, self._starts, self.ax_start, self.part_ptr, self.s_post, self.s_wact,
            self.s_delay, self.kind, self.ptab, self.gids, self.live, self.core_ptr, self.u, self.v,
            self.ref, self.Q, self.val, self.spk, self.spk_buf, self.fired_t, self.counters, self.cx_core,
            self.soma_src, self.out_ptr, self.out_slot, self.out_axon, self.slot_ptr, self.out_buf, self.route_cost,
            self.visit, self.qmask, self.pokem, self.lazym, self.pendm, self.wcore, self._ax_cnt, self._src_ax_ptr,
            self._src_cnt, self.part_lo, self._part_cnt, self._part_n, self.spk_order,
        )  # fmt: skip

    # ------------------------------------------------------------------ blocks of steps
    def bind_source(self, mapping: Mapping, source_gids: np.ndarray) -> bool:
        """Prepare ``run_block`` for a source whose local id i is the input neuron ``source_gids[i]``. Only
        possible when every route of the source lands in this batch; returns whether it is."""
        for g in source_gids.tolist():
            if any(int(c) not in self.axon_base for c in mapping.routes(g)[0]):
                return False
        gids, ids = self._input_sources  # the batch source id of each port (-1: no synapses here)
        self._port_src = np.full(len(source_gids), -1, np.int64)
        if len(gids):
            k = np.minimum(np.searchsorted(gids, source_gids), len(gids) - 1)
            found = gids[k] == source_gids
            self._port_src[found] = ids[k[found]]
        self.loop_src = np.zeros(len(self.loop_src) + len(source_gids), np.int64)  # own somas + the ports
        self._pack()
        self._ext = np.zeros(2 * len(self.loop_src), np.int64)  # two buffers (kernel.run_block)
        return True

    def run_block(self, t0: int, n: int, in_ptr: np.ndarray, in_src: np.ndarray, spk_ptr: np.ndarray,
                  spk_out: np.ndarray) -> int:  # fmt: skip
        """Steps t0 .. t0+n-1 with the bound source's inputs; see kernel.run_block. Returns steps done."""
        lt, le, epoch, due = self._block_learning
        k = K.run_block(t0, n, self.seed, in_ptr, in_src, self._port_src, self._ext, self._step_args,
                        self._learning is not None, lt, le, epoch, due, spk_ptr, spk_out, self._sync,
                        get_num_threads())  # fmt: skip
        self.n_spk = int(spk_ptr[k] - spk_ptr[k - 1]) if k else self.n_spk
        return k

    @property
    def synapse_bytes(self) -> int:
        """Bytes of every array that grows with synapses, axons, sources or routes (not with compartments)."""
        return sum(a.nbytes for a in (self.s_post, self.s_w, self.s_wact, self.s_delay, self.s_tag, self.syn_ids,
                                      self.ax_start, self._ax_src, self.part_ptr, *self._input_sources,
                                      self.out_slot, self.out_axon, self.out_buf))  # fmt: skip

    # ------------------------------------------------------------------ the step
    def check(self, t: int, packets: Sequence[Packet]) -> np.ndarray:
        """Validate the inbound packets of step t; return their batch axon ids (nothing is modified).

        One compiled pass over all entries (kernel.translate_axons); Python only gathers the arrays and,
        for a bad packet, words the error."""
        full = []
        for p in packets:
            if p.step != t - 1:
                raise PacketError(f"packet from actor {p.src} carries step {p.step}, but step {t} needs step {t - 1}")
            if len(p.cores):
                full.append(p)
        if not full:
            return _EMPTY
        if len(full) == 1:
            cores, lens, ax = full[0].cores, full[0].counts, full[0].axons
        else:
            cores = np.concatenate([p.cores for p in full])
            lens = np.concatenate([p.counts for p in full])
            ax = np.concatenate([p.axons for p in full])
        out = np.empty(len(ax), np.int64)
        bad = K.translate_axons(cores, lens, ax, self._base_lut, self._nax_lut, out)
        if bad >= 0:
            i, c = bad // 2, int(cores[bad // 2])
            src, (_, a) = [(p.src, e) for p in full for e in p.entries()][i]
            if bad % 2 == 0:
                raise PacketError(f"packet from actor {src} (step {t - 1}) names core {c}, not in {self.cores}")
            a = np.asarray(a, np.int64)
            wrong = int(a[(a < 0) | (a >= self.n_axons[c])][0])
            raise PacketError(
                f"packet from actor {src} (step {t - 1}): axon {wrong} unknown at core {c} "
                f"(it has {self.n_axons[c]} input axons)"
            )
        return out

    def group_outputs(self, me: int, actor_of_core: np.ndarray) -> None:
        """Address output packets to actors (this batch being actor ``me``); see core/outbox.py."""
        self.outbox.group(me, actor_of_core, self.out_slot)

    def step(self, t: int, packets: Sequence[Packet] = ()) -> dict[int, Packet]:
        """Step t on the packets of step t - 1; returns the packets of step t by receiving actor (only
        those that receive spikes)."""
        axons = self.check(t, packets) if packets else _EMPTY
        n = len(axons)
        if n > len(self._starts):
            self._starts = np.zeros(2 * n, np.int64)
            self._pack()
        if self._learning is None:  # (step_learn would unpack the empty learning arrays for nothing)
            self.n_spk = K.step(t, self.seed, axons, n, *self._step_args)
        else:
            if n + len(self.loop_src) > len(self._ext):
                self._ext = np.zeros(2 * (n + len(self.loop_src)), np.int64)
            lt, le, epoch, due = self._block_learning
            self.n_spk = K.step_learn(t, self.seed, axons, n, self._step_args, self._ax_src, self._ext, lt, le, epoch,
                                      due)  # fmt: skip
        return self.outbox.packets(t, self.slot_ptr, self.out_buf)

    # ------------------------------------------------------------------ views for probes
    def observe(self, local: np.ndarray) -> None:
        """Keep the u and v of the compartments ``local`` exact after every step, for ``state`` (probes; before
        the run). Unobserved, a coincidence leaf (a PASS leaf that rests in one step, on the kernel's leaf
        path) whose input did not pass stores nothing: it pushes nothing, and its state is gone a step
        later. Those are most of SLAM's likelihood-tree updates, and skipping their four stores made the
        kernel ~5 % faster (docs/engine.md). An observed one takes the general path, which stores every update."""
        local = np.asarray(local, np.int64)
        self._observed[local] = True
        leaf = local[self.ptab[self.kind[local], K.C_GENERAL] == K.C_LEAF_PASS]
        self.lazym[:, 1] &= ~_bitmap(leaf, len(self.lazym))

    def state(self, var: str, local: np.ndarray) -> np.ndarray:
        """``var`` ("u" or "v") of the compartments ``local`` (observed: ``observe``) after the last step. A
        compartment that rests in one step (``lazym``) and was not updated in the last step keeps a stale
        value; its state is its rest: u = 0, v = its bias clipped to [vmin, vmax] (rests_in_one_step)."""
        if not self._observed[local].all():
            bad = np.asarray(local)[~self._observed[local]]
            raise ValueError(f"CoreBatch.state: compartments {bad[:4].tolist()} are not observed (CoreBatch.observe)")
        w = local >> 6
        stale = ((self.lazym[w, 0] & ~self.pendm[w]) >> (local & 63).astype(np.uint64)) & np.uint64(1)
        c = self.ptab[self.kind[local]]
        rest = np.clip(c[:, K.C_BIAS], c[:, K.C_VMIN], c[:, K.C_VMAX]) if var == "v" else 0
        return np.where(stale == 1, rest, getattr(self, var)[local])

    @property
    def fired_gids(self) -> np.ndarray:
        """Gids of the somas that fired in the last step."""
        return self.gids[self.spk_buf[: self.n_spk]]

    def weights(self, syn_ids: np.ndarray) -> np.ndarray:
        """Current weight mantissas of the given global synapse ids (all must live in this batch)."""
        pos = np.searchsorted(self._syn_sorted, syn_ids)
        return self.s_w[self._syn_order[pos]]

    @property
    def _syn_sorted(self) -> np.ndarray:
        if not hasattr(self, "_ss"):
            self._syn_order = np.argsort(self.syn_ids)
            self._ss = self.syn_ids[self._syn_order]
        return self._ss


class _LearningState:
    """Traces, epoch flags and rule tables of the plastic synapses in a batch."""

    def __init__(self, flat: Flat, b: CoreBatch, syn: np.ndarray, src: np.ndarray):
        spec_of_conn = {s.conn: i for i, s in enumerate(flat.learning)}
        conn = flat.conn[syn]
        j = np.nonzero(np.isin(conn, list(spec_of_conn)))[0]
        self.active = len(j) > 0
        sp = np.array([spec_of_conn[c] for c in conn[j].tolist()], np.int64)
        pre, post = flat.pre[syn[j]], flat.post[syn[j]]
        x_key = np.stack([sp, pre], 1)
        y_key = np.stack([sp, post], 1)
        ux, self.ls_x = np.unique(x_key, axis=0, return_inverse=True)
        uy, self.ls_y = np.unique(y_key, axis=0, return_inverse=True)
        self.ls_x, self.ls_y = self.ls_x.ravel().astype(np.int64), self.ls_y.ravel().astype(np.int64)
        self.ls_syn = j.astype(np.int64)
        self.ls_spec = sp
        self.ls_gid = syn[j].astype(np.int64)
        conns = np.array([s.conn for s in flat.learning], np.int64)
        self.x_spec, self.y_spec = ux[:, 0].copy(), uy[:, 0].copy()
        self.x_gid = (conns[self.x_spec] << 32) + ux[:, 1]
        self.y_gid = (conns[self.y_spec] << 32) + uy[:, 1]
        self.y_root = b.lut[flat.neuron_of[uy[:, 1]]]
        # which x slots each batch source feeds
        pairs = np.unique(np.stack([src[j], self.ls_x], 1), axis=0)
        self.srcx = pairs[:, 1].copy()
        self.srcx_ptr = np.zeros(len(b.part_ptr) + 1, np.int64)
        np.cumsum(np.bincount(pairs[:, 0], minlength=len(b.part_ptr)), out=self.srcx_ptr[1:])
        n_x, n_y = len(ux), len(uy)
        self.xs = np.zeros((n_x, 2), np.int64)
        self.ys = np.zeros((n_y, 3), np.int64)
        self.x0 = np.zeros(n_x, np.int64)
        self.tx = np.zeros(n_x, np.int64)
        self.x_last = np.full(n_x, -1, np.int64)
        self.y0 = np.zeros(n_y, np.int64)
        self.ty = np.zeros(n_y, np.int64)
        specs = flat.learning
        self.epoch = np.array([s.t_epoch for s in specs], np.int64)
        self.due = np.zeros(len(specs), np.bool_)  # kernel.learn's scratch: which specs end an epoch now
        self.xhist = np.zeros((int(self.epoch.max()), n_x, 2), np.int64)
        self.yhist = np.zeros((int(self.epoch.max()), n_y, 3), np.int64)
        self.decay = np.stack([s.trace_decay for s in specs])
        self.imp = np.stack([s.trace_impulse for s in specs])
        self.frac = np.stack([s.trace_frac for s in specs])
        self.stoch = np.array([s.stochastic for s in specs], np.bool_)
        takes = (self.imp > 0) | (self.frac > 0)  # a trace kind that never takes an impulse stays 0
        self.x_live, self.y_live = takes[:, :2].any(1), takes[:, 2:].any(1)
        # each spec's plastic synapses per core of the batch (all are counted each epoch), and scratch
        self.n_plastic = np.zeros((len(specs), len(b.cores)), np.int64)
        np.add.at(self.n_plastic, (sp, b.cx_core[b.s_post[j] & K.POST]), 1)
        self.by_u = np.zeros(len(specs), np.bool_)
        tables, self.rule_ptr = [], np.zeros((len(specs), 4), np.int64)
        row = 0
        for i, s in enumerate(specs):
            for k, tgt in enumerate(("w", "d", "t")):
                self.rule_ptr[i, k] = row
                if tgt in s.rules:
                    tables.append(s.rules[tgt])
                    row += len(s.rules[tgt])
            self.rule_ptr[i, 3] = row
        self.rules = np.concatenate(tables) if tables else np.zeros((0, 16), np.int64)
        deps = [self.rules[self.rule_ptr[i, 0] : self.rule_ptr[i, 3], 0] for i in range(len(specs))]
        self.on_x0 = np.array([(d == 1).any() for d in deps], np.bool_)  # some term depends on x0 / y0
        self.on_y0 = np.array([(d == 2).any() for d in deps], np.bool_)
        self.wq = np.zeros((len(specs), 6), np.int64)
        for i, s in enumerate(specs):
            c = flat.connections[s.conn]
            prec = fx.weight_precision(c.num_weight_bits, c.sign_code)
            lo, hi = fx.WEIGHT_RANGE[c.sign_code]
            self.wq[i] = (prec.bit_length() - 1, lo, hi, c.num_weight_bits, c.weight_exp, c.sign_code)
        self.b = b

    @property
    def lt_args(self) -> tuple:
        b = self.b
        return (self.srcx_ptr, self.srcx, b.fired_t, self.xs, self.x0, self.tx, self.x_last, self.x_spec, self.x_gid,
                self.ys, self.y0, self.ty, self.y_spec, self.y_gid, self.y_root, self.decay, self.imp, self.frac,
                self.epoch, self.stoch, self.xhist, self.yhist, self.x_live, self.y_live)  # fmt: skip

    @property
    def le_args(self) -> tuple:
        b = self.b
        return (self.ls_syn, self.ls_x, self.ls_y, self.ls_spec, self.ls_gid, b.s_w, b.s_wact, b.s_delay, b.s_tag,
                self.x0, self.tx, self.y0, self.ty, self.xhist, self.yhist, self.x_spec, self.y_spec, self.epoch,
                self.stoch, self.rule_ptr, self.rules, self.wq, b.counters, self.n_plastic, self.on_x0, self.on_y0,
                self.by_u)  # fmt: skip


def prototypes(prm: np.ndarray, path: np.ndarray, parent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's compartment profiles: (``kind``, ``ptab``) with ``ptab[kind[i]]`` compartment i's row
    (columns kernel.C_*) of its parameters (columns of ``prm``, rows as ``flat.P``, children as batch
    indices), its kernel path, and the offsets from it to its children and its parent (0: none). Every
    neuron of a group gives the same rows, so SLAM's 22k compartments have 27 profiles: the kernel reads
    its config from a table in L1 instead of two cache lines a compartment (one int32 each now)."""
    n = prm.shape[1]
    idx = np.arange(n)
    g = lambda k: prm[P[k]]  # noqa: E731
    rel = lambda x: np.where(x >= 0, x - idx, 0)  # noqa: E731
    cols = {K.C_DU: g("du"), K.C_DV: g("dv"), K.C_VTH: g("vth"), K.C_BIAS: g("bias"), K.C_REF: g("refract"),
            K.C_VMIN: g("vmin"), K.C_VMAX: g("vmax"), K.C_GENERAL: path, K.C_THR: g("thr_mode"),
            K.C_STACK: g("stack_out"), K.C_NT: g("noise_target"), K.C_NE: g("noise_exp"), K.C_NO: g("noise_off"),
            K.C_JOIN: g("join_op"), K.C_ROOT: g("is_root"), K.C_DA: rel(g("child_a")), K.C_DB: rel(g("child_b")),
            K.C_DP: rel(parent)}  # fmt: skip
    rows = np.zeros((n, K.N_PROTO_COLS), np.int64)
    for c, x in cols.items():
        rows[:, c] = x
    table, kind = np.unique(rows, axis=0, return_inverse=True)
    return kind.reshape(-1).astype(np.int32), np.ascontiguousarray(table, dtype=np.int32)


def rests_in_one_step(prm: np.ndarray) -> np.ndarray:
    """Which compartments (columns of ``prm``, rows as ``flat.P``) are at a rest that pushes and fires nothing
    the step after any update that had no input, whatever their state before: full decay of u and v, no
    noise, a one-step refractory period (so an update never depends on the state it starts from), and a
    silent rest, u = 0 and v = bias clipped to [vmin, vmax] (0 when unbiased), that is not above vth, or is
    but cannot fire: an AND join whose children pushed no spike. Such a compartment needs no visit to
    return to rest, and a parent clears what it pushed once read. Most dendrite leaves are such (40 % of
    SLAM's updates were their returns to rest), and so are the biased somas of AND coincidences (the
    transition and border cells: 500 of SLAM's 1500 visits a step of tree members)."""
    g = lambda k: prm[P[k]]  # noqa: E731
    out = (g("du") == fx.DECAY_ONE) & (g("dv") == fx.DECAY_ONE) & (g("noise_target") == 0) & (g("refract") == 1)
    v_rest = np.clip(g("bias"), g("vmin"), g("vmax"))
    # the kernel's general path (a tree member) applies the join; a point neuron (a root alone) fires on theta
    joined = (g("child_a") >= 0) | (g("is_root") == 0)
    blocked = joined & (g("join_op") == AND) & (g("thr_mode") != THR_PASS_V)  # s = theta AND spikes of children
    pushed = np.where(g("thr_mode") == THR_PASS_V, 0, np.where(g("stack_out") == STACK_V, v_rest, 0))
    quiet = ((v_rest <= g("vth")) | blocked) & ((pushed == 0) | (g("is_root") != 0))  # a root pushes to no one
    # an unbiased one must rest at 0: the kernel takes an update from (0, 0) without input for the identity
    return out & quiet & ((g("bias") != 0) | (v_rest == 0))


def _bitmap(idx: np.ndarray, words: int) -> np.ndarray:
    """The kernel's bitmap (64 compartments a word, bit i & 63 of word i >> 6) of the compartments ``idx``."""
    out = np.zeros(words, np.uint64)
    np.bitwise_or.at(out, idx >> 6, np.left_shift(np.uint64(1), (idx & 63).astype(np.uint64)))
    return out
