"""The compiled per-step kernels of a batch of co-located cores (numba).

These loops are the engine's hot path. They are written as plain scalar loops because that is what
makes the step event-driven: a compartment with no state, no input and no bias is never visited (the
step walks bitmaps of the compartments that can change; each one at rest is counted as an *inactive*
update, as Loihi's energy model does), and a step with few spikes touches few synapses. The
arithmetic itself comes from ``neuromesh.model`` (compiled here), so this module only orchestrates:
deliver, update children before parents, route, learn.

Step order inside one step t (loihi-model.md §8.5):
  1. deliver the axon events of step t-1 (and external input for t) into the delay ring:
     a spike emitted at t-1 on a synapse with delay d is added to the accumulator slot t + d;
  2. update compartments in index order, which is children-before-parents (the mapper guarantees
     it), each reading the slot for t;
  3. route the somas' spikes: to cores of this batch (next step's delivery) or out to other cores;
  4. learning: traces decay and take impulses every step; rules apply at epoch ends.
"""

from __future__ import annotations

import numpy as np
from numba import get_num_threads, njit, prange
from numba.cpython.unsafe.numbers import trailing_zeros

from ..model import fixedpoint as fx
from ..model import rng
from ..model.compartment import NOISE_U, NOISE_V, STACK_V, THR_PASS_V
from ..model.dendrite import ADD, AND, BLOCK, MAX, MIN, OR, PASS
from .sync import JOINED, barrier, join

# per-core event counters (the energy model's inputs): somas fired, synaptic events delivered, active and
# inactive compartment updates, plastic synapse updates, spike messages sent (one per spike and
# destination core) and the tile hops those messages travel east-west and north-south
CNT_SPIKES, CNT_SYN_EVENTS, CNT_ACTIVE, CNT_INACTIVE, CNT_LEARN, CNT_MSGS, CNT_HOPS_EW, CNT_HOPS_NS = range(8)
N_COUNTERS = 8

_decay, _wrap, _shift, _noise, _actual_weight = fx.decay, fx.wrap, fx.shift, fx.noise_value, fx.actual_weight
_mix = rng.mix


@njit(cache=True, inline="always")
def _bits(seed, stream, gid, step, nbits):
    z = _mix(np.uint64(seed), np.uint64(stream), np.uint64(gid), np.uint64(step))
    return np.int64(z >> np.uint64(64 - nbits))


# Compartments are configured by prototype, as Loihi's are (a compartment holds an index into its core's
# profile table): ``kind[i]`` is compartment i's row of ``ptab``, whose columns are these. The tree is
# part of the prototype, as offsets from the compartment to its children and parent (0: none), so a
# network of 22k compartments has a few dozen rows, all in L1, and an update reads one int32 of config
# instead of two cache lines. C_GENERAL says which path: a point neuron, a leaf (pushing u, v, or v when
# it passes the threshold), or any other tree member or noisy compartment (_general).
C_DU, C_DV, C_VTH, C_BIAS, C_REF, C_VMIN, C_VMAX, C_GENERAL = range(8)
C_THR, C_STACK, C_NT, C_NE, C_NO, C_JOIN, C_ROOT, C_DA, C_DB, C_DP = range(8, 18)
N_PROTO_COLS = 18
C_POINT, C_TREE, C_LEAF_U, C_LEAF_V, C_LEAF_PASS = range(5)


_ONE = np.uint64(1)


@njit(cache=True, inline="always")
def _bit(i):
    return _ONE << np.uint64(i & 63)


_M1, _M2, _M4, _H01 = (np.uint64(m) for m in (0x5555555555555555, 0x3333333333333333, 0x0F0F0F0F0F0F0F0F,
                                                0x0101010101010101))  # fmt: skip


@njit(cache=True, inline="always")
def _popcount(x):
    """Set bits of a uint64 word (SWAR)."""
    x -= (x >> np.uint64(1)) & _M1
    x = (x & _M2) + ((x >> np.uint64(2)) & _M2)
    x = (x + (x >> np.uint64(4))) & _M4
    return np.int64((x * _H01) >> np.uint64(56))


# A batch stores its synapses grouped by presynaptic source (a soma of the batch, an input neuron, a soma
# elsewhere), each source's synapses sorted by target. So the synapses one spike reaches in this batch are
# one contiguous range (``part_ptr[c, 0]`` .. ``part_ptr[c, -1]``), and a core's input axon (source, core)
# is a sub-range of it, found from its first synapse (``ax_start``) and ended by the LAST_OF_AXON bit of its
# last synapse's target.
LAST_OF_AXON = np.int32(-(2**31))  # the sign bit of s_post
POST = np.int32(2**31 - 1)


@njit(cache=True, inline="always")
def _deliver(t, lo, hi, part, starts, n_axons, srcs, n_srcs, part_ptr, s_post, s_wact, s_delay, Q, qmask, cx_core,
             core_ptr):  # fmt: skip
    """Add the events of step t-1 whose targets are in [lo, hi) (the batch's part ``part``) into the delay
    ring and mark their targets in the slot's bitmap: input axons (their first synapses in ``starts``, from
    packets of other actors) and ``srcs`` (sources whose every synapse here is reached: the batch's own
    somas, a fused input source; ``part_ptr[c, part]`` .. ``part_ptr[c, part + 1]`` are the synapses of
    source c in this part). Delivery is order-free (integer sums, and a slot's first event marks it whatever
    the order). One loop serves both kinds: a per-event helper taking the arrays cost 5x (reference counts
    on every call). The events are counted per axon, not here (``count_events``)."""
    ring = Q.shape[0] - 1  # the ring's length is a power of two
    for i in range(n_axons + n_srcs):
        whole = i >= n_axons  # a source's part, or an axon up to LAST_OF_AXON (one core's targets, ascending)
        if whole:
            c = srcs[i - n_axons]
            s, end = part_ptr[c, part], part_ptr[c, part + 1]
        else:
            s, end = starts[i], s_post.shape[0]
            k = cx_core[s_post[s] & POST]
            if core_ptr[k + 1] <= lo or core_ptr[k] >= hi:
                continue
        while s < end:
            x = s_post[s]
            p = x & POST
            s += 1
            if not whole and p >= hi:
                break
            if whole or p >= lo:
                slot = (t + s_delay[s - 1]) & ring
                q = Q[slot, p]
                Q[slot, p] = q + s_wact[s - 1]
                if q == 0:  # the first event since the slot was cleared (any non-zero sum passed through here)
                    qmask[slot, p >> 6] |= _bit(p)
            if x < 0 and not whole:
                break


@njit(cache=True, inline="always")
def count_events(axons, n_axons, srcs, n_srcs, ax_cnt, src_ax_ptr, src_cnt, cnt):
    """The synaptic events a step delivers, per target core: every synapse of each delivered axon (batch
    axon ids ``axons``: ``ax_cnt[a]`` = (its core, its synapses)) and of each source delivered whole (batch
    source ids ``srcs``: its axons' (core, synapses) are ``src_cnt[src_ax_ptr[c]:src_ax_ptr[c + 1]]``). One
    add per axon: counting each event as it was delivered made a chain of read-modify-writes."""
    for i in range(n_axons):
        a = axons[i]
        cnt[ax_cnt[a, 0], CNT_SYN_EVENTS] += ax_cnt[a, 1]
    for j in range(n_srcs):
        c = srcs[j]
        for e in range(src_ax_ptr[c], src_ax_ptr[c + 1]):
            cnt[src_cnt[e, 0], CNT_SYN_EVENTS] += src_cnt[e, 1]


SORT_MIN = 1 << 16  # input axons per step from which they are sorted before delivery
_DIGIT = 12


@njit(cache=True)
def sort_keys(keys, n, n_keys):
    """Sort keys[:n] (each in 0..n_keys-1) in place, LSD radix on 12-bit digits."""
    if n < 2:
        return
    tmp = np.empty(n, keys.dtype)
    cnt = np.empty(1 << _DIGIT, np.int64)
    shift = 0
    while (n_keys - 1) >> shift:
        cnt[:] = 0
        for i in range(n):
            cnt[(keys[i] >> shift) & ((1 << _DIGIT) - 1)] += 1
        acc = 0
        for b in range(cnt.shape[0]):
            c = cnt[b]
            cnt[b] = acc
            acc += c
        for i in range(n):
            k = keys[i]
            d = (k >> shift) & ((1 << _DIGIT) - 1)
            tmp[cnt[d]] = k
            cnt[d] += 1
        for i in range(n):
            keys[i] = tmp[i]
        shift += _DIGIT


# The per-compartment helpers take and return scalars only: passing arrays into a numba function costs
# reference-count updates on every call, which measured 60-70 ns per compartment, ten times the arithmetic.


@njit(cache=True, inline="always")
def _point(ui, vi, ri, q, du, dv, bias, vth, refract, vmin, vmax):
    """A point neuron (root, no children, no noise): returns (u, v, ref, fired)."""
    ui = _wrap(_decay(ui, du) + q, fx.U_BITS)
    vi = min(max(_decay(vi, dv) + ui + bias, vmin), vmax)
    fired = 0
    if ri > 0:
        vi = 0
        ri -= 1
    elif vi > vth:
        vi = 0
        ri = refract - 1
        fired = 1
    return ui, vi, ri, fired


@njit(cache=True, inline="always")
def _general(ui, vi, ri, q, op, has_a, has_b, va, vb, sa, sb, noise, nt, du, dv, bias, vth, refract, vmin, vmax,
             thr, stack, root):  # fmt: skip
    """A tree member (or a noisy compartment); ``noise`` is its draw for this step.
    Returns (u, v, ref, value pushed to the parent, spike bit, fired soma), or fired = -1 when the
    update was provably a no-op (all-zero state, no input: it stays zero and cannot cross vth >= 0)."""
    J = 0
    if has_a:
        if not has_b:
            vb = va
        if op == ADD:
            J = va + vb if has_b else va
        elif op == MIN:
            J = min(va, vb)
        elif op == MAX:
            J = max(va, vb)
        elif op == PASS:
            J = vb if sa else 0
        elif op == BLOCK:
            J = 0 if sa else vb
    if ui == 0 and vi == 0 and ri == 0 and q == 0 and J == 0 and bias == 0 and nt == 0 and not sa and not sb:
        return ui, vi, ri, 0, False, -1
    if nt == NOISE_U:
        q += noise
    ui = _wrap(_decay(ui, du) + q + J, fx.U_BITS)
    vi = _decay(vi, dv) + ui + bias
    if nt == NOISE_V:
        vi += noise
    vi = min(max(vi, vmin), vmax)
    if ri > 0:
        vi = 0
    theta = vi > vth
    s = theta
    if op == OR:
        s = theta or sa or sb
    elif op == AND:
        s = theta and sa and (sb or not has_b)
    fired = 0
    if thr == THR_PASS_V:
        val = vi if theta else 0
        spk = theta
    else:
        val = vi if stack == STACK_V else ui
        spk = s
        if s:
            vi = 0
            ri = refract
            fired = root
    return ui, vi, max(ri - 1, 0), val, spk, fired


LIVE_NO, LIVE_YES, LIVE_ALWAYS = 0, 1, 2


@njit(cache=True, inline="always")
def _part(t, seed, part, lo, hi, shared, cnt):
    """Deliver and update the compartments [lo, hi) of a batch, a whole number of bitmap words that no
    dendritic tree crosses, so parts touch disjoint words and can run at once. Their fired somas go to
    spk_buf[lo:] (returns how many); ``cnt`` is the part's own counter table. ``shared``:
    the arrays all parts use (step's, one tuple: with 30 arguments or more CPython passes them as *args,
    which numba cannot inline)."""
    (starts, n_axons, srcs, n_srcs, part_ptr, s_post, s_wact, s_delay, kind, ptab, gid, live, core_ptr, u, v, ref,
     Q, val, spk, spk_buf, fired_t, cx_core, visit, qmask, pokem, lazym, pendm, wcore) = shared  # fmt: skip
    _deliver(t, lo, hi, part, starts, n_axons, srcs, n_srcs, part_ptr, s_post, s_wact, s_delay, Q, qmask, cx_core,
             core_ptr)  # fmt: skip
    sl = t & (Q.shape[0] - 1)
    qrow = Q[sl]
    qm = qmask[sl]
    n_spk = 0
    for wi in range(lo >> 6, (hi + 63) >> 6):
        poked = pokem[wi]  # this word's pokes: from earlier words, then from its own children below
        fed = qm[wi]  # who has input: a non-zero slot always has its bit (set by its first event)
        lazy = lazym[wi, 0]
        rest_act = lazym[wi, 2]  # the biased ones among them: an update at rest is active
        pend = pendm[wi]
        stale = lazy & ~pend  # resting ones not updated in the last step: their stored state is stale
        fl = fed & lazym[wi, 1]  # resting unbiased leaves with input (their only visits), first: they need no order
        m = (visit[wi] | fed | poked) & ~fl
        seen = m | fl
        qm[wi] = 0
        pokem[wi] = 0
        keep = np.uint64(0)
        act = np.uint64(0)  # the active updates, counted per word
        while fl != 0:  # the leaf path below where u and v decay fully, bias is 0 and ref stays 0; its PASS
            # leaves hold val 0 and spk False whenever they did not pass (the parent clears what it read)
            i = wi * 64 + np.int64(trailing_zeros(fl))
            fl &= fl - _ONE
            q = _wrap(qrow[i], fx.Q_BITS)
            qrow[i] = 0
            if q == 0:  # inputs that cancel: a return to rest if it held state
                if pend & _bit(i):
                    act |= _bit(i)
                continue
            k = kind[i]
            vi = min(max(q, ptab[k, C_VMIN]), ptab[k, C_VMAX])
            theta = vi > ptab[k, C_VTH]
            g = ptab[k, C_GENERAL]
            act |= _bit(i)
            keep |= _bit(i)  # u = q holds state: its return to rest is counted next step
            if g == C_LEAF_PASS and not theta:  # a coincidence that did not happen: it pushes nothing and
                continue  # forgets its state in one step, so nothing is stored (its u, v are not observed)
            if g == C_LEAF_PASS:
                vl = vi
            else:
                vl = vi if g == C_LEAF_V else q
                if theta:
                    vi = 0
            u[i] = q
            v[i] = vi
            val[i] = vl
            spk[i] = theta
            if vl != 0 or theta:
                pk = i + ptab[k, C_DP]
                if pk >> 6 == wi:
                    m |= _bit(pk)
                    poked |= _bit(pk)
                    seen |= _bit(pk)
                else:
                    pokem[pk >> 6] |= _bit(pk)
        while m != 0:
            i = wi * 64 + np.int64(trailing_zeros(m))
            m &= m - _ONE
            forgot = stale & _bit(i) != 0
            lv = LIVE_NO if forgot else live[i]
            q = 0
            if fed & _bit(i):  # the slot is read only where it was written: most visits skip a cold row
                q = _wrap(qrow[i], fx.Q_BITS)
                qrow[i] = 0
            if lv == LIVE_NO and q == 0 and not (poked & _bit(i)):
                val[i] = 0
                spk[i] = False
                act |= rest_act & _bit(i)
                continue
            k = kind[i]
            g = ptab[k, C_GENERAL]
            pk = -1  # the parent this update pokes
            f = 0
            if g >= C_LEAF_U:
                # a leaf (dendrite without children or noise, no AND join): most of a tree's updates, on
                # the compact config; the same arithmetic as _general with J = 0
                ui, vi, ri = (0, 0, 0) if forgot else (u[i], v[i], ref[i])
                if ui == 0 and vi == 0 and ri == 0 and q == 0 and ptab[k, C_BIAS] == 0:
                    val[i] = 0
                    spk[i] = False
                    if lv != LIVE_ALWAYS:
                        live[i] = LIVE_NO
                    else:
                        keep |= _bit(i)
                    continue
                ui = _wrap(_decay(ui, ptab[k, C_DU]) + q, fx.U_BITS)
                vi = min(max(_decay(vi, ptab[k, C_DV]) + ui + ptab[k, C_BIAS], ptab[k, C_VMIN]), ptab[k, C_VMAX])
                if ri > 0:
                    vi = 0
                theta = vi > ptab[k, C_VTH]
                if g == C_LEAF_PASS:
                    vl = vi if theta else 0
                else:
                    vl = vi if g == C_LEAF_V else ui
                    if theta:
                        vi = 0
                        ri = ptab[k, C_REF]
                ri = max(ri - 1, 0)
                val[i] = vl
                spk[i] = theta
                if vl != 0 or theta:
                    pk = i + ptab[k, C_DP]
            elif g == C_TREE:
                a = i + ptab[k, C_DA]
                b = i + ptab[k, C_DB]
                has_a = a != i
                has_b = b != i
                va = vb = 0
                sa = sb = False
                if has_a:  # read once (the parent is its children's only reader), then cleared for the next step
                    va, sa = val[a], spk[a]
                    val[a], spk[a] = 0, False
                if has_b:
                    vb, sb = val[b], spk[b]
                    val[b], spk[b] = 0, False
                nt = ptab[k, C_NT]
                r = 0
                if nt != 0:
                    r = _noise(_bits(seed, rng.STREAM_NOISE, gid[i], t, 8), ptab[k, C_NE], ptab[k, C_NO])
                u0, v0, r0 = (0, 0, 0) if forgot else (u[i], v[i], ref[i])
                ui, vi, ri, vl, sp, f = _general(
                    u0, v0, r0, q, ptab[k, C_JOIN], has_a, has_b, va, vb, sa, sb, r, nt, ptab[k, C_DU],
                    ptab[k, C_DV], ptab[k, C_BIAS], ptab[k, C_VTH], ptab[k, C_REF], ptab[k, C_VMIN], ptab[k, C_VMAX],
                    ptab[k, C_THR], ptab[k, C_STACK], ptab[k, C_ROOT],
                )  # fmt: skip
                val[i] = vl
                spk[i] = sp
                if (vl != 0 or sp) and ptab[k, C_DP] != 0:
                    pk = i + ptab[k, C_DP]
                if f < 0:
                    if lv != LIVE_ALWAYS:
                        live[i] = LIVE_NO
                    else:
                        keep |= _bit(i)
                    continue
            else:
                u0, v0, r0 = (0, 0, 0) if forgot else (u[i], v[i], ref[i])
                ui, vi, ri, f = _point(u0, v0, r0, q, ptab[k, C_DU], ptab[k, C_DV], ptab[k, C_BIAS],
                                       ptab[k, C_VTH], ptab[k, C_REF], ptab[k, C_VMIN], ptab[k, C_VMAX])  # fmt: skip
            u[i] = ui
            v[i] = vi
            ref[i] = ri
            if lv != LIVE_ALWAYS:
                lv = LIVE_YES if (ui != 0 or vi != 0 or ri != 0) else LIVE_NO
                live[i] = lv
            if pk >= 0:
                if pk >> 6 == wi:
                    m |= _bit(pk)
                    poked |= _bit(pk)
                    seen |= _bit(pk)
                else:
                    pokem[pk >> 6] |= _bit(pk)
            # a biased resting one stores what it updated even when that is 0 (its rest is not): it is not stale
            if lv != LIVE_NO or ((val[i] != 0 or spk[i]) and not lazy & _bit(i)) or rest_act & _bit(i):
                keep |= _bit(i)
            act |= _bit(i)
            if f == 1:
                spk_buf[lo + n_spk] = i
                fired_t[i] = t
                n_spk += 1
                cnt[cx_core[i], CNT_SPIKES] += 1
        act |= (pend | rest_act) & ~seen  # and the resting ones' updates, counted as the visits they replace
        k = wcore[wi]
        if k >= 0:  # the word lies in one core
            n_act = _popcount(act)
            cnt[k, CNT_ACTIVE] += n_act
            cnt[k, CNT_INACTIVE] -= n_act
        else:
            while act != 0:
                k = cx_core[wi * 64 + np.int64(trailing_zeros(act))]
                act &= act - _ONE
                cnt[k, CNT_ACTIVE] += 1
                cnt[k, CNT_INACTIVE] -= 1
        visit[wi] = keep & ~lazy
        pendm[wi] = keep & lazy
    return n_spk


@njit(cache=True)
def _part_call(t, seed, part, lo, hi, shared, cnt):
    """_part, not inlined: numba cannot inline into a prange body. step inlines it where one part runs
    alone (a call passing ~30 arrays would cost B3, ~2 us a step, a third of its speed)."""
    return _part(t, seed, part, lo, hi, shared, cnt)


@njit(cache=True, parallel=True)
def _parts(t, seed, part_lo, shared, part_cnt, part_n):
    """The parts of a step at once, one per thread (numba's pool)."""
    for j in prange(part_lo.shape[0] - 1):
        part_n[j] = _part_call(t, seed, np.int64(j), part_lo[j], part_lo[j + 1], shared, part_cnt[j])


# numba's thread pool is started here, at import, not by the first call of _parts. A process that loads
# _parts from the cache and compiles a new caller of it (step, run_block) caches that caller without the
# hook that starts the pool (numba issue #8578), so a later process that loads only the caller calls into
# a pool that was never started: a segfault. Running with --batching core and then the SLAM demo did
# exactly that (tests/test_kernel_cache.py).
get_num_threads()


@njit(cache=True)
def step(
    t, seed, axons, n_axons, loop_src, loop_n, starts, ax_start, part_ptr, s_post, s_wact, s_delay, kind, ptab, gid,
    live, core_ptr, u, v, ref, Q, val, spk, spk_buf, fired_t, cnt, cx_core, soma_src, out_ptr, out_slot,
    out_axon, slot_ptr, out_buf, route_cost, visit, qmask, pokem, lazym, pendm, wcore, ax_cnt, src_ax_ptr, src_cnt,
    part_lo, part_cnt, part_n, spk_order,
):  # fmt: skip
    """One step of a batch: deliver, update in index order (children before parents), route. Returns the
    number of somas fired (local indices in spk_buf). The fired somas with synapses in this batch are left
    in loop_src as sources (loop_n[0] of them) for the next step's delivery; their routes to other actors'
    cores are grouped per destination slot in out_buf.

    Event-driven: a compartment is updated only when it holds state (``live``, one byte each; noisy or
    biased ones may change every step: LIVE_ALWAYS), has input this step, was poked by a child, or must
    clear what it pushed last step. Bitmaps (64 compartments a word) say which: ``visit`` (kept from the
    last step), ``qmask`` (per delay slot, set on delivery) and ``pokem`` (set by children, whose parents
    always come later in index order). The scan walks their set bits in index order, so the
    compartments at rest cost nothing, not even a branch; each counts as an inactive update.

    A compartment that rests in one step (``lazym``, CoreBatch.rests_in_one_step) is not visited to return
    to rest: ``pendm`` marks those whose last update, in the last step, left state, and their return is only
    counted, as is every update at rest of a biased one. Their stored state is then stale (``lazym &
    ~pendm``): it is never an update's input, and probes read the rest; what they pushed is cleared by the
    parent once read (a child's only reader).

    The batch is cut into parts (``part_lo``: their first compartments, then n; CoreBatch.set_parts). One
    part runs inline; several run at once, one per thread, each counting into its own ``part_cnt`` table
    (added to ``cnt`` afterwards) and its spikes gathered in index order, so any cut gives the same step.
    A batch whose cores are interleaved for its parts (``spk_order``, CoreBatch.set_parts) puts its fired
    somas back in the order of its cores sorted: the same spikes, routes and records as one part.
    """
    _pre(axons, n_axons, loop_src, loop_n, starts, ax_start, s_post, cnt, core_ptr, ax_cnt, src_ax_ptr, src_cnt)
    shared = (starts, n_axons, loop_src, loop_n[0], part_ptr, s_post, s_wact, s_delay, kind, ptab, gid, live,
              core_ptr, u, v, ref, Q, val, spk, spk_buf, fired_t, cx_core, visit, qmask, pokem, lazym, pendm,
              wcore)  # fmt: skip
    if part_lo.shape[0] == 2:  # one part counts into the batch's table and leaves its spikes where they belong
        n_spk = _part(t, seed, 0, part_lo[0], part_lo[1], shared, cnt)
    else:
        _parts(t, seed, part_lo, shared, part_cnt, part_n)
        n_spk = _merge(part_lo, part_n, part_cnt, spk_buf, cnt)
    _post(n_spk, spk_buf, spk_order, cx_core, route_cost, cnt, soma_src, loop_src, loop_n, out_ptr, out_slot, out_axon,
          slot_ptr, out_buf)  # fmt: skip
    return n_spk


@njit(cache=True, inline="always")
def _pre(axons, n_axons, loop_src, loop_n, starts, ax_start, s_post, cnt, core_ptr, ax_cnt, src_ax_ptr, src_cnt):
    """What a step does before its parts: the first synapses of its input axons, and the counters of its
    cores that do not depend on the updates (every update inactive until counted active, the events)."""
    for i in range(n_axons):
        starts[i] = ax_start[axons[i]]
    if n_axons >= SORT_MIN:  # in arrival order each axon is a cache miss into the synapse arrays
        sort_keys(starts, n_axons, s_post.shape[0])
    for k in range(core_ptr.shape[0] - 1):
        cnt[k, CNT_INACTIVE] += core_ptr[k + 1] - core_ptr[k]
    count_events(axons, n_axons, loop_src, loop_n[0], ax_cnt, src_ax_ptr, src_cnt, cnt)


@njit(cache=True, inline="always")
def _merge(part_lo, part_n, part_cnt, spk_buf, cnt):
    """The parts' fired somas gathered in index order, as one part would have left them, and their counters
    (only the columns the parts count: learning may be counting into ``cnt`` meanwhile). Returns how many."""
    n_spk = 0
    for j in range(part_lo.shape[0] - 1):
        base = part_lo[j]
        for m in range(part_n[j]):
            spk_buf[n_spk] = spk_buf[base + m]
            n_spk += 1
        for k in range(cnt.shape[0]):
            for c in (CNT_SPIKES, CNT_ACTIVE, CNT_INACTIVE):
                cnt[k, c] += part_cnt[j, k, c]
                part_cnt[j, k, c] = 0
    return n_spk


@njit(cache=True, inline="always")
def _post(n_spk, spk_buf, spk_order, cx_core, route_cost, cnt, soma_src, loop_src, loop_n, out_ptr, out_slot,
          out_axon, slot_ptr, out_buf):  # fmt: skip
    """What a step does after its parts: its fired somas in the order of the cores sorted, what their
    messages cost, the sources they are next step, and their routes out."""
    if spk_order.shape[1] > 0 and n_spk > 1:  # interleaved cores: back in the order of the cores sorted
        key = spk_order[2]
        for j in range(n_spk):
            key[j] = spk_order[0, spk_buf[j]]
        key[:n_spk].sort()
        for j in range(n_spk):
            spk_buf[j] = spk_order[1, key[j]]
    for j in range(n_spk):  # what the fired somas' messages cost on the mesh (route_cost: per soma)
        i = spk_buf[j]
        k = cx_core[i]
        cnt[k, CNT_MSGS] += route_cost[i, 0]
        cnt[k, CNT_HOPS_EW] += route_cost[i, 1]
        cnt[k, CNT_HOPS_NS] += route_cost[i, 2]
    n_loop = 0
    for j in range(n_spk):
        c = soma_src[spk_buf[j]]
        if c >= 0:
            loop_src[n_loop] = c
            n_loop += 1
    loop_n[0] = n_loop
    route_events(spk_buf, n_spk, out_ptr, out_slot, out_axon, slot_ptr, out_buf)


@njit(cache=True)
def translate_axons(cores, lens, ax, base_lut, nax_lut, out):
    """Inbound packet entries (core ``cores[e]``, ``lens[e]`` axons of ``ax`` each) -> batch axon ids in
    ``out``. Returns -1, or 2 e for the first entry naming a core not in the batch, or 2 e + 1 for one
    holding an axon id outside its core's axons (``out`` is then unusable; nothing else was touched)."""
    j = 0
    for e in range(cores.shape[0]):
        c = cores[e]
        if c < 0 or c >= base_lut.shape[0] or base_lut[c] < 0:
            return 2 * e
        base = base_lut[c]
        n = nax_lut[c]
        for _ in range(lens[e]):
            a = np.int64(ax[j])
            if a < 0 or a >= n:
                return 2 * e + 1
            out[j] = base + a
            j += 1
    return -1


@njit(cache=True)
def route_events(spk_buf, n_spk, out_ptr, out_slot, out_axon, slot_ptr, out_buf):
    """Fan fired sources out along their routes to other actors' cores, grouped per destination slot in
    out_buf with CSR offsets in slot_ptr."""
    n_slots = slot_ptr.shape[0] - 1
    for k in range(n_slots + 1):
        slot_ptr[k] = 0
    if n_slots == 0:
        return
    for j in range(n_spk):
        i = spk_buf[j]
        for e in range(out_ptr[i], out_ptr[i + 1]):
            slot_ptr[out_slot[e] + 1] += 1
    for k in range(n_slots):
        slot_ptr[k + 1] += slot_ptr[k]
    fill = slot_ptr[:n_slots].copy()
    for j in range(n_spk):
        i = spk_buf[j]
        for e in range(out_ptr[i], out_ptr[i + 1]):
            sl = out_slot[e]
            out_buf[fill[sl]] = out_axon[e]
            fill[sl] += 1


# ---------------------------------------------------------------------------------------------- learning
# Trace kinds 0..4 = x1 x2 y1 y2 y3; spec arrays are indexed [spec, kind].


@njit(cache=True, inline="always")
def _decay_trace(x, f, stochastic, seed, kind, tgid, t):
    if x == 0:
        return 0
    r = _bits(seed, rng.STREAM_TRACE * 16 + kind, tgid, t, 16) if stochastic else 0
    return (x * f + r) >> 16


@njit(cache=True, inline="always")
def _impulse(x, imp, frac, stochastic, seed, kind, tgid, t):
    extra = 0
    if frac > 0 and stochastic:
        extra = 1 if _bits(seed, rng.STREAM_IMPULSE * 16 + kind, tgid, t, 7) < frac else 0
    return min(x + imp + extra, 127)


@njit(cache=True)
def learn_traces(
    t,
    seed,
    srcs,
    srcx_ptr,
    srcx,
    fired_t,
    xs,
    x0,
    tx,
    x_last,
    x_spec,
    x_gid,
    ys,
    y0,
    ty,
    y_spec,
    y_gid,
    y_root,
    decay,
    imp,
    frac,
    epoch,
    stoch,
    xhist,
    yhist,
    x_live,
    y_live,
):
    """Per-step trace bookkeeping: decay, pre impulses for the sources (``srcs``, batch source ids) delivered
    at t, post impulses for the somas that fired at t, and the within-epoch history the rules sample
    (decay, then impulse). ``x_live[spec]`` / ``y_live[spec]``: whether any of its pre / post traces takes
    impulses; those of a spec without stay 0 (as their history does) and are not touched."""
    for s in range(xs.shape[0]):
        sp = x_spec[s]
        if x_live[sp]:
            for k in range(2):
                xs[s, k] = _decay_trace(xs[s, k], decay[sp, k], stoch[sp], seed, k, x_gid[s], t)
    for s in range(ys.shape[0]):
        sp = y_spec[s]
        if y_live[sp]:
            for k in range(3):
                ys[s, k] = _decay_trace(ys[s, k], decay[sp, 2 + k], stoch[sp], seed, 2 + k, y_gid[s], t)
    for i in range(srcs.shape[0]):
        c = srcs[i]
        for e in range(srcx_ptr[c], srcx_ptr[c + 1]):
            s = srcx[e]
            if x_last[s] == t:  # a remote pre neuron's axons into several cores of a batch: one impulse a step
                continue
            x_last[s] = t
            sp = x_spec[s]
            if x_live[sp]:
                for k in range(2):
                    xs[s, k] = _impulse(xs[s, k], imp[sp, k], frac[sp, k], stoch[sp], seed, k, x_gid[s], t)
            x0[s] = 1
            tx[s] = (t - 1) % epoch[sp] + 1
    for s in range(ys.shape[0]):
        if fired_t[y_root[s]] == t:
            sp = y_spec[s]
            if y_live[sp]:
                for k in range(3):
                    ys[s, k] = _impulse(ys[s, k], imp[sp, 2 + k], frac[sp, 2 + k], stoch[sp], seed, 2 + k, y_gid[s],
                                        t)  # fmt: skip
            y0[s] = 1
            ty[s] = (t - 1) % epoch[sp] + 1
    for s in range(xs.shape[0]):
        if x_live[x_spec[s]]:
            k = (t - 1) % epoch[x_spec[s]]
            xhist[k, s, 0] = xs[s, 0]
            xhist[k, s, 1] = xs[s, 1]
    for s in range(ys.shape[0]):
        if y_live[y_spec[s]]:
            k = (t - 1) % epoch[y_spec[s]]
            for j in range(3):
                yhist[k, s, j] = ys[s, j]


@njit(cache=True, inline="always")
def _uk(ep, k):
    """u_k at epoch index ``ep`` (t // tEpoch >= 0): 1 every 2^k epochs. A mask, not a modulo: this runs for
    every row of every plastic synapse at every epoch, and a division there cost more than the rest."""
    return 1 if ep & ((1 << k) - 1) == 0 else 0


@njit(cache=True, inline="always")
def _accumulate(table, r0, r1, z, ep, t_epoch, xsl, ysl, x0, tx, y0, ty, xhist, yhist, w, d, tag):
    """Rows r0..r1 of ``table`` (one rule) for one synapse at epoch index ``ep``; mirrors
    model.learning_rule.accumulate."""
    acc = z << 7
    for r in range(r0, r1):
        dep = table[r, 0]
        if dep == 1:
            dv = x0[xsl]
            ti = tx[xsl]
        elif dep == 2:
            dv = y0[ysl]
            ti = ty[ysl]
        else:
            dv = _uk(ep, table[r, 1])
            ti = t_epoch
        if dv == 0:
            continue
        m = table[r, 2]
        wsum = 0
        for f in range(4):
            vc = table[r, 4 + 3 * f]
            if vc == 0:
                continue
            c = table[r, 5 + 3 * f]
            if vc == 11:  # a u_k factor: const holds k
                m *= _uk(ep, c)
                wsum += 1
                continue
            if vc <= 2:
                x = xhist[ti - 1, xsl, vc - 1]
                width = 7
            elif vc <= 5:
                x = yhist[ti - 1, ysl, vc - 3]
                width = 7
            elif vc == 6:
                x = w
                width = 9
            elif vc == 7:
                x = d
                width = 9
            elif vc == 8:
                x = tag
                width = 9
            elif vc == 9:
                x = x0[xsl]
                width = 1
            else:
                x = y0[ysl]
                width = 1
            x += c
            if table[r, 6 + 3 * f] != 0:
                m *= 1 if x > 0 else (-1 if x < 0 else 0)
                wsum += 1
            else:
                m *= min(max(x, -(1 << width)), (1 << width) - 1)
                wsum += width
        m >>= max(0, wsum + 4 - 15)
        m = _shift(m, table[r, 3] + 7)
        m = min(max(m, -(1 << 15)), (1 << 15) - 1)
        acc = min(max(acc + m, -(1 << 15)), (1 << 15) - 1)
    return acc


@njit(cache=True, inline="always")
def _requantize(acc, log2_step, lo, hi, stochastic, seed, stream, sgid, t):
    step = 1 << log2_step
    # an exact multiple of the step (no rule term applied, the usual case) rounds to itself whatever the
    # draw r < 2^(7 + log2_step): skip the hash
    exact = (acc & ((1 << (7 + log2_step)) - 1)) == 0
    r = _bits(seed, stream, sgid, t, 7 + log2_step) if stochastic and not exact else 0
    z = ((acc + r) >> (7 + log2_step)) * step
    return min(max(z, lo), hi)


@njit(cache=True, inline="always")
def _u_due(table, r0, r1, ep):
    """Some row r0..r1 of a spec's rules depends on a u_k that is 1 at this epoch (so it reaches every synapse).
    Without one, and without an x0 or y0 it depends on, a synapse's every target sum is its old value and the
    update can only requantize it (``_settled``)."""
    for r in range(r0, r1):
        if table[r, 0] != 1 and table[r, 0] != 2 and _uk(ep, table[r, 1]) != 0:
            return True
    return False


@njit(cache=True, inline="always")
def _settled(w, log2_step, lo, hi):
    """``_requantize`` leaves w as it is: a multiple of the step (so no draw either) within the bounds. A
    delay (step 1, 0..62) and a tag (step 1, -255..255) always are."""
    return (w & ((1 << log2_step) - 1)) == 0 and lo <= w <= hi


@njit(cache=True)
def learn_epoch(
    t,
    seed,
    due,
    ls_syn,
    ls_x,
    ls_y,
    ls_spec,
    ls_gid,
    s_w,
    s_wact,
    s_delay,
    s_tag,
    x0,
    tx,
    y0,
    ty,
    xhist,
    yhist,
    x_spec,
    y_spec,
    epoch,
    stoch,
    rule_ptr,
    rules,
    wq,
    cnt,
    n_plastic,
    on_x0,
    on_y0,
    by_u,
):
    """Apply the rules of every spec with ``due[spec]`` to its synapses, then reset the epoch's x0/y0.

    rule_ptr[spec, target] .. rule_ptr[spec, target + 1] slices ``rules`` (targets 0 = w, 1 = d, 2 = t);
    wq[spec] = (log2 precision, lo, hi, num_weight_bits, weight_exp, sign_mode) of its weights. All three
    targets read the values from before this epoch's update. Every synapse of a due spec counts as one
    update on its target's core (``n_plastic[spec, core]`` of them). A synapse that no rule term reaches
    this epoch keeps its values: none of its spec's terms depends on u_k due now (``by_u``, scratch), on
    an x0 it has (``on_x0[spec]``: some term does) or on a y0 it has. That is the common case when the
    epoch is one step.
    """
    for sp in range(due.shape[0]):
        if due[sp]:
            by_u[sp] = _u_due(rules, rule_ptr[sp, 0], rule_ptr[sp, 3], t // epoch[sp])
            for k in range(cnt.shape[0]):
                cnt[k, CNT_LEARN] += n_plastic[sp, k]
    for j in range(ls_syn.shape[0]):
        sp = ls_spec[j]
        if not due[sp]:
            continue
        s = ls_syn[j]
        xsl = ls_x[j]
        ysl = ls_y[j]
        w0 = np.int64(s_w[s])
        if not (by_u[sp] or (on_x0[sp] and x0[xsl] != 0) or (on_y0[sp] and y0[ysl] != 0)) and (
            rule_ptr[sp, 0] == rule_ptr[sp, 1] or _settled(w0, wq[sp, 0], wq[sp, 1], wq[sp, 2])
        ):
            continue
        te = epoch[sp]
        ep = t // te
        d0 = np.int64(s_delay[s])
        g0 = np.int64(s_tag[s]) if s_tag.shape[0] else np.int64(0)
        for tgt in range(3):
            a = rule_ptr[sp, tgt]
            b = rule_ptr[sp, tgt + 1]
            if a == b:
                continue
            z = w0 if tgt == 0 else (d0 if tgt == 1 else g0)
            acc = _accumulate(rules, a, b, z, ep, te, xsl, ysl, x0, tx, y0, ty, xhist, yhist, w0, d0, g0)
            stream = rng.STREAM_SYNAPSE * 16 + tgt
            if tgt == 0:
                nw = _requantize(acc, wq[sp, 0], wq[sp, 1], wq[sp, 2], stoch[sp], seed, stream, ls_gid[j], t)
                s_w[s] = nw
                s_wact[s] = _actual_weight(nw, wq[sp, 3], wq[sp, 4], wq[sp, 5])
            elif tgt == 1:
                s_delay[s] = _requantize(acc, 0, 0, 62, stoch[sp], seed, stream, ls_gid[j], t)
            else:
                s_tag[s] = _requantize(acc, 0, -255, 255, stoch[sp], seed, stream, ls_gid[j], t)
    for s in range(x0.shape[0]):
        if due[x_spec[s]]:
            x0[s] = 0
            tx[s] = 0
    for s in range(y0.shape[0]):
        if due[y_spec[s]]:
            y0[s] = 0
            ty[s] = 0


@njit(cache=True)
def learn(t, seed, srcs, LT, LE, epoch, due):
    """Step t's learning: traces (pre impulses for ``srcs``, the batch sources delivered at t; post for the
    somas fired at t), then the rules of every spec whose epoch ends at t (``due`` is scratch). ``LT`` /
    ``LE``: learn_traces' / learn_epoch's arguments after their leading (t, seed, srcs) / (t, seed, due)."""
    learn_traces(t, seed, srcs, *LT)
    any_due = False
    for k in range(epoch.shape[0]):
        due[k] = t % epoch[k] == 0
        any_due = any_due or due[k]
    if any_due:
        learn_epoch(t, seed, due, *LE)


@njit(cache=True)
def step_learn(t, seed, axons, n_axons, S, ax_src, ext, LT, LE, epoch, due):
    """``step`` and then ``learn``, for a batch with plastic synapses fed by packets (a mesh worker's): in
    one call, since each call from Python unpacks every array again. The pre traces see every source
    delivered at t: the sources of the input axons (``ax_src[axons]``), then the batch's own sources,
    copied into ``ext`` before ``step`` reuses their buffer. ``S`` is ``step``'s argument tuple after (t,
    seed, axons, n_axons). run_block keeps its own step-then-learn: calling this from it, even inlined,
    slowed B3 from ~500k to ~360k steps/s."""
    loop_src, loop_n = S[0], S[1]
    for j in range(n_axons):
        ext[j] = ax_src[axons[j]]
    m = n_axons + loop_n[0]
    ext[n_axons:m] = loop_src[: loop_n[0]]
    n_spk = step(t, seed, axons, n_axons, *S)
    learn(t, seed, ext[:m], LT, LE, epoch, due)
    return n_spk


@njit(cache=True, inline="always")
def _take_inputs(s, in_ptr, in_src, port_src, loop_src, loop_n, ext, learning):
    """Step s's input sources after the batch's own sources of the step before (in loop_src), and their
    copy in ``ext`` for the pre traces (step() reuses loop_src); returns how many there are."""
    m = loop_n[0]
    for k in range(in_ptr[s], in_ptr[s + 1]):
        c = port_src[in_src[k]]
        if c >= 0:
            loop_src[m] = c
            m += 1
    loop_n[0] = m
    if learning:
        for k in range(m):
            ext[k] = loop_src[k]
    return m


@njit(cache=True, inline="always")
def _emit(s, n_spk, spk_buf, spk_ptr, spk_out):
    base = spk_ptr[s]
    for j in range(n_spk):
        spk_out[base + j] = spk_buf[j]
    spk_ptr[s + 1] = base + n_spk


JOIN_TIMEOUT = 1 << 28  # cycles (~0.1 s) for the threads of run_block's region to arrive (sync.join)


@njit(cache=True)
def run_block(t0, n, seed, in_ptr, in_src, port_src, ext, S, learning, LT, LE, epoch, due, spk_ptr, spk_out, sync,
              threads):  # fmt: skip
    """Up to ``n`` steps from t0 in one call, for a batch whose only input is a source known in advance
    (``in_src[in_ptr[s]:in_ptr[s+1]]``: the source's local ids firing at step t0 + s; ``port_src``: their
    batch source ids, -1 for one without synapses here). ``S`` is ``step``'s argument tuple after (t, seed,
    axons, n_axons); ``LT``, ``LE``, ``epoch``, ``due`` those of ``learn``; ``ext`` holds two buffers of the
    sources delivered at a step (for the pre traces); ``sync`` is _run_parts' scratch, which runs only
    when numba has a thread for each part (``threads``: numba.get_num_threads()).

    The fired somas of step t0 + s are spk_out[spk_ptr[s]:spk_ptr[s+1]]. Stops early (returns the number of
    steps done) when spk_out could not hold one more step's worth, so the caller can drain and go on.
    Identical to calling ``step`` (and the learning kernels) once per step: it is that, without Python in
    between, and for a batch of several parts without leaving the parallel region (_run_parts).
    """
    loop_src, loop_n, spk_buf, part_lo = S[0], S[1], S[19], S[39]
    n_cx, n_ext = spk_buf.shape[0], loop_src.shape[0]
    spk_ptr[0] = 0
    if 2 < part_lo.shape[0] <= threads + 1 and n > 1 and n_cx <= spk_out.shape[0]:
        sync[:] = 0
        done = _run_parts(t0, n, seed, in_ptr, in_src, port_src, ext, S, learning, LT, LE, epoch, due, spk_ptr,
                          spk_out, sync)  # fmt: skip
        if done >= 0:
            return done
    for s in range(n):
        if spk_ptr[s] + n_cx > spk_out.shape[0]:
            return s
        t = t0 + s
        xt = ext[:n_ext]
        m = _take_inputs(s, in_ptr, in_src, port_src, loop_src, loop_n, xt, learning)
        n_spk = step(t, seed, ext[:0], 0, *S)
        _emit(s, n_spk, spk_buf, spk_ptr, spk_out)
        if learning:
            learn(t, seed, xt[:m], LT, LE, epoch, due)
    return n


_M_SLOT = 24  # sync slots of _run_parts: how many sources are delivered at steps of even and odd t (24, 25),
_GO, _DONE = 40, 48  # whether the threads step on, and the steps done


@njit(cache=True, parallel=True)
def _run_parts(t0, n, seed, in_ptr, in_src, port_src, ext, S, learning, LT, LE, epoch, due, spk_ptr, spk_out, sync):
    """run_block for a batch of several parts, in one parallel region for the whole block (_block_thread).
    Returns the steps done, or -1 before any when the threads could not all run at once (sync.join): the
    caller then steps on its own."""
    n_parts = S[39].shape[0] - 1
    for j in prange(n_parts):  # (j cast: numba types it both int64 and uint64, which compiled the callee twice)
        _block_thread(np.int64(j), t0, n, seed, in_ptr, in_src, port_src, ext, S, learning, LT, LE, epoch, due,
                      spk_ptr, spk_out, sync)  # fmt: skip
    return sync[_DONE] if sync[JOINED] > 0 else -1


@njit(cache=True, inline="always")
def _inputs_and_pre(s, t, in_ptr, in_src, port_src, ext, learning, sync, S):
    """_block_thread's thread 0 before the parts of step t (block step s): its inputs, copied into ext's
    buffer for the parity of t (their number in sync), and the counts that precede the parts."""
    loop_src, loop_n, starts, ax_start, s_post, cnt, core_ptr = S[0], S[1], S[2], S[3], S[5], S[21], S[12]
    n_ext = loop_src.shape[0]
    b = (t & 1) * n_ext
    sync[_M_SLOT + (t & 1)] = _take_inputs(s, in_ptr, in_src, port_src, loop_src, loop_n, ext[b : b + n_ext], learning)
    _pre(starts[:0], 0, loop_src, loop_n, starts, ax_start, s_post, cnt, core_ptr, S[36], S[37], S[38])


@njit(cache=True)
def _block_thread(j, t0, n, seed, in_ptr, in_src, port_src, ext, S, learning, LT, LE, epoch, due, spk_ptr, spk_out,
                  sync):  # fmt: skip
    """Thread j of _run_parts steps part j; between the parts of two steps thread 0 does what ``step`` does
    around them (gather, route, the next step's inputs and counts) while the last thread learns. Two
    barriers a step (sync.barrier) replace a region entered and left every step (~2.5 us, a tenth of
    SLAM's step on two threads). The learning of step t reads the sources of t from one of ext's two
    buffers while thread 0 fills the other for t + 1, and it counts only into CNT_LEARN, which nothing
    else there touches."""
    (loop_src, loop_n, starts, ax_start, part_ptr, s_post, s_wact, s_delay, kind, ptab, gid, live, core_ptr, u, v,
     ref, Q, val, spk, spk_buf, fired_t, cnt, cx_core, soma_src, out_ptr, out_slot, out_axon, slot_ptr, out_buf,
     route_cost, visit, qmask, pokem, lazym, pendm, wcore, ax_cnt, src_ax_ptr, src_cnt, part_lo, part_cnt, part_n,
     spk_order) = S  # fmt: skip
    n_parts = part_lo.shape[0] - 1
    n_cx, n_ext = spk_buf.shape[0], loop_src.shape[0]
    if not join(sync, n_parts, JOIN_TIMEOUT):
        return
    gen = 0
    no_axons = np.int64(0)  # (not a literal 0: _part_call then has step's argument types, compiled once)
    if j == 0:  # step t0's inputs and counts
        _inputs_and_pre(0, t0, in_ptr, in_src, port_src, ext, learning, sync, S)
    gen = barrier(sync, n_parts, gen)
    s = 0
    while True:
        t = t0 + s
        shared = (starts, no_axons, loop_src, loop_n[0], part_ptr, s_post, s_wact, s_delay, kind, ptab, gid, live,
                  core_ptr, u, v, ref, Q, val, spk, spk_buf, fired_t, cx_core, visit, qmask, pokem, lazym, pendm,
                  wcore)  # fmt: skip
        part_n[j] = _part_call(t, seed, j, part_lo[j], part_lo[j + 1], shared, part_cnt[j])
        gen = barrier(sync, n_parts, gen)
        if j == 0:
            n_spk = _merge(part_lo, part_n, part_cnt, spk_buf, cnt)
            _post(n_spk, spk_buf, spk_order, cx_core, route_cost, cnt, soma_src, loop_src, loop_n, out_ptr, out_slot,
                  out_axon, slot_ptr, out_buf)  # fmt: skip
            _emit(s, n_spk, spk_buf, spk_ptr, spk_out)
            go = s + 1 < n and spk_ptr[s + 1] + n_cx <= spk_out.shape[0]
            if go:
                _inputs_and_pre(s + 1, t + 1, in_ptr, in_src, port_src, ext, learning, sync, S)
            sync[_GO] = 1 if go else 0
            sync[_DONE] = s + 1
        if j == n_parts - 1 and learning:
            b = (t & 1) * n_ext
            learn(t, seed, ext[b : b + sync[_M_SLOT + (t & 1)]], LT, LE, epoch, due)
        gen = barrier(sync, n_parts, gen)
        if sync[_GO] == 0:
            return
        s += 1
