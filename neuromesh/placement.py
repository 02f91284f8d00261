"""Cores onto workers (OS processes): automatic, or from a placement file.

Automatic placement first cuts the core list, in mapping order, into ``n`` contiguous runs of about
equal load, where a core's load is its share of the network's compartments plus its share of its
synapses (a synapse is where a synaptic event is paid, so stored synapses stand in for event rates that
are not known before the run). Contiguous runs keep the mapper's locality: it fills cores group by
group, so neighbouring cores mostly talk to each other.

Then it cuts the envelopes a step between workers. All of a step's packets from one worker's actors to
another's travel in one envelope, empty or not (it carries the barrier), and on a small machine an
envelope costs more CPU than a SLAM-sized network's arithmetic for the step (docs/deploy.md). A worker
sends one to each worker that waits for it (plan.waits: those it sends spikes to, and those that send
it spikes unless another path bounds it). Every worker that holds a core fed by input is in contact with
the input source's worker anyway, so the cores that talk to many others (SLAM's head-direction ring,
map, likelihood dither and Bayesian cores) are best placed with the source. A greedy search moves single
cores, and swaps pairs of cores, between workers: first to fewer pairs of workers in contact and fewer
core-to-core links across workers, then to fewer envelopes and evener loads, never above ``SLACK`` over
the mean load. Its result is kept only if it needs fewer envelopes than the runs; where every core talks
to every other (B1) the runs stay. SLAM on 4 workers: the runs need 12 envelopes a step, the search's
placement 6 (with its inverse-likelihood cores lined up with the likelihood cores: Network.group's
``new_core``; 7 without).
The search is deterministic, so the launcher and a reader of the resource report see the same placement.
It runs on networks of up to ``PAIR_SEARCH_MAX_CORES`` cores (a round of swaps weighs cores² changes, ~2 s
at 64); larger ones (B2: 2703 cores) keep the runs, or take a placement file.

Placement file (JSON): ``{"workers": [[cores of worker 0], [cores of worker 1], ...]}``; every chip
core exactly once, every worker at least one core. The input source runs on worker 0.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import numpy as np

from .mapping import Mapping
from .runtime.plan import token_free


class PlacementError(ValueError):
    pass


def core_load(mapping: Mapping) -> np.ndarray:
    """Per chip core: share of compartments + share of synapses (sums to 2 over all cores)."""
    cx = np.array([len(mapping.cores_gids[c]) for c in range(mapping.n_cores)], float)
    syn = np.asarray(mapping.n_syn, float)
    return cx / max(cx.sum(), 1.0) + syn / max(syn.sum(), 1.0)


SLACK = 0.25  # a worker may carry up to this much more than the mean load after the pair search
PAIR_SEARCH_MAX_CORES = 64  # above this the search (swaps cost cores² evaluations a round) is not run


def auto_placement(mapping: Mapping, n_workers: int, source_worker: int = 0) -> np.ndarray:
    """Worker of each chip core: balanced contiguous runs, then fewer pairs of workers in contact (module
    docstring). ``source_worker``: where the input source runs (``n_workers`` for a process of its own)."""
    runs = _balanced_runs(mapping, n_workers)
    if mapping.n_cores > PAIR_SEARCH_MAX_CORES:
        return runs
    graph, load = core_graph(mapping), core_load(mapping)
    # moves alone and moves with swaps end in different local minima, so both run; the runs stay unless
    # one needs fewer envelopes
    found = [_fewer_envelopes(runs, graph, load, n_workers, source_worker, swaps) for swaps in (False, True)]

    def key(w: np.ndarray) -> tuple[int, float]:
        return envelopes(w, graph, n_workers, source_worker), float(np.square(np.bincount(w, load)).sum())

    best = min(found, key=key)
    return best if key(best)[0] < key(runs)[0] else runs


def _balanced_runs(mapping: Mapping, n_workers: int) -> np.ndarray:
    n = mapping.n_cores
    if not isinstance(n_workers, int) or n_workers < 1:
        raise PlacementError(f"workers must be a positive integer, got {n_workers!r}")
    if n_workers > n:
        raise PlacementError(
            f"cannot place {n_workers} workers on {n} cores (every worker needs a core): use fewer workers, or a "
            "smaller max_cx so the network spreads over more cores"
        )
    cum = np.concatenate([[0.0], np.cumsum(core_load(mapping))])
    total = cum[-1]
    cuts = [0]
    for k in range(1, n_workers):
        lo, hi = cuts[-1] + 1, n - (n_workers - k)  # leave a core for each remaining worker
        target = total * k / n_workers
        cuts.append(int(lo + np.argmin(np.abs(cum[lo : hi + 1] - target))))
    cuts.append(n)
    out = np.zeros(n, np.int64)
    for w in range(n_workers):
        out[cuts[w] : cuts[w + 1]] = w
    return out


def core_graph(mapping: Mapping) -> np.ndarray:
    """(n_cores + 1)² matrix of 0/1: 1 where spikes flow from one core (row) to another (column). The last
    node is the input source (all input ports: one actor)."""
    n = mapping.n_cores
    src = np.minimum(np.repeat(mapping.core_of, np.diff(mapping.out_ptr)), n)
    dst = np.minimum(mapping.out_core, n)
    g = np.zeros((n + 1, n + 1), np.int64)
    g[src, dst] = 1
    np.fill_diagonal(g, 0)
    return g


def envelopes(worker_of_core: np.ndarray, graph: np.ndarray, n_workers: int, source_worker: int = 0) -> int:
    """Envelopes a step between workers: one for each pair of workers (from, to) where an actor of ``to``
    waits for one of ``from`` (plan.waits: spikes, and the tokens back no other path bounds), but for the
    tokens to a source alone on its worker (``_envelopes``). One actor per worker, and the source an actor
    of its own on ``source_worker``, as ``make_plan(batching="worker")`` builds them."""
    return _envelopes(_actor_links(np.append(worker_of_core, n_workers), graph, n_workers), n_workers, source_worker)


def _actor_links(actor: np.ndarray, graph: np.ndarray, n_workers: int) -> np.ndarray:
    """(n_workers + 1)² core links from actor to actor; ``actor`` has one entry per core and the source."""
    onehot = np.zeros((len(actor), n_workers + 1))  # float: BLAS (the counts stay exact)
    onehot[np.arange(len(actor)), actor] = 1
    return (onehot.T @ graph @ onehot).astype(np.int64)


def _envelopes(links: np.ndarray, n_workers: int, source_worker: int) -> int:
    """Pairs of workers (from, to) with an envelope every step: each carries all of a step's packets
    between the two workers' actors. Tokens back to a source alone on its worker go only every few steps
    (transport.zenoh_transport.ACK_EVERY), so a pair that carries nothing else is not counted."""
    source = n_workers
    spikes = links > 0
    np.fill_diagonal(spikes, False)
    tokens = (spikes & ~token_free(spikes, source)).T
    if source_worker >= n_workers:  # a worker of its own: no cores
        tokens[:, source] = False
    return int(np.count_nonzero(_between_workers(spikes | tokens, n_workers, source_worker)))


def _between_workers(links: np.ndarray, n_workers: int, source_worker: int) -> np.ndarray:
    """Actor-to-actor counts summed to worker-to-worker, without the links within a worker."""
    on = np.zeros((n_workers + 1, max(n_workers, source_worker) + 1), np.int64)  # actor -> its worker
    on[np.arange(n_workers), np.arange(n_workers)] = 1
    on[n_workers, source_worker] = 1
    between = on.T @ links.astype(np.int64) @ on
    np.fill_diagonal(between, 0)
    return between


def _fewer_envelopes(runs: np.ndarray, graph: np.ndarray, load: np.ndarray, n_workers: int, source_worker: int,
                     swaps: bool) -> np.ndarray:  # fmt: skip
    """Greedy descent from ``runs``: to fewer pairs of workers in contact and core links across them,
    then to fewer envelopes and evener loads (module docstring)."""
    n = len(runs)
    w = np.append(runs, n_workers)  # the source: an actor of its own that never moves
    load = np.append(load, 0.0)
    cap = (1 + SLACK) * load.sum() / n_workers
    touch = graph | graph.T
    graph = graph.astype(np.float64)  # for _actor_links's products

    def cost(v: np.ndarray, parts: str) -> tuple:
        """Of the placement ``v``, in the order ``parts`` names them: e(nvelopes), p(airs of workers in
        contact), l(inks between cores across workers), s(um of the squared worker loads)."""
        links = _actor_links(v, graph, n_workers)
        between = cache(lambda: _between_workers(links, n_workers, source_worker))  # for p and l only
        part = {
            "e": lambda: _envelopes(links, n_workers, source_worker),
            "p": lambda: int(np.count_nonzero(np.triu(between() + between().T, 1))),
            "l": lambda: int(between().sum()),
            "s": lambda: round(float(np.square(np.bincount(v, load)).sum()), 12),
        }
        return tuple(part[k]() for k in parts)

    def changes():
        """Every allowed change: a core to another worker, or two cores of two workers swapped (only
        where each touches the other's worker: otherwise a swap cannot help)."""
        sizes, wl = np.bincount(w[:n], minlength=n_workers), np.bincount(w, load)
        near = touch @ (w[:, None] == np.arange(n_workers))  # near[c, x]: c's neighbours on worker x
        for c in range(n):
            for b in range(n_workers):
                if b != w[c] and sizes[w[c]] > 1 and wl[b] + load[c] <= cap:
                    yield [c], [b]
        for c in range(n if swaps else 0):
            for d in range(c + 1, n):
                a, b = w[c], w[d]
                if a != b and near[c, b] and near[d, a] and max(
                        wl[a] - load[c] + load[d], wl[b] - load[d] + load[c]) <= cap:  # fmt: skip
                    yield [c, d], [b, a]

    def descend(parts: str) -> None:
        """Apply the best change while one lowers ``cost(parts)``; the first found wins a tie."""
        while True:
            best, choice = cost(w, parts), None
            for cores, to in changes():
                v = w.copy()
                v[cores] = to
                s = cost(v, parts)
                if s < best:
                    best, choice = s, (cores, to)
            if choice is None:
                return
            w[choice[0]] = choice[1]

    # pairs lead: led by envelopes from the start, the descent ends in worse minima (SLAM on 4 workers 8
    # envelopes a step, against 6), since one core's move seldom changes them
    descend("pl")
    descend("es")
    return w[:n].copy()


def check_placement(worker_of_core, mapping: Mapping, n_workers: int, coreless: tuple[int, ...] = ()) -> np.ndarray:
    """Validate a placement; the ``coreless`` workers (a gateway of its own) may hold no core."""
    w = np.asarray(worker_of_core)
    if w.shape != (mapping.n_cores,) or w.dtype.kind not in "iu":
        raise PlacementError(f"placement must give an integer worker for each of the {mapping.n_cores} cores")
    if w.size and (w.min() < 0 or w.max() >= n_workers):
        raise PlacementError(f"placement names workers {int(w.min())}..{int(w.max())}, the run has 0..{n_workers - 1}")
    empty = sorted(set(range(n_workers)) - set(w.tolist()) - set(coreless))
    if empty:
        raise PlacementError(f"placement leaves workers {empty} without cores")
    return w.astype(np.int64)


def load_placement(path: str | Path, mapping: Mapping) -> np.ndarray:
    """Read a placement file; returns the worker of each chip core (the number of workers is its length)."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise PlacementError(f"{p}: cannot read placement ({e})") from None
    workers = doc.get("workers") if isinstance(doc, dict) else None
    if not isinstance(workers, list) or not all(isinstance(cs, list) for cs in workers):
        raise PlacementError(f'{p}: expected {{"workers": [[cores of worker 0], [cores of worker 1], ...]}}')
    out = np.full(mapping.n_cores, -1, np.int64)
    for w, cores in enumerate(workers):
        for c in cores:
            if isinstance(c, bool) or not isinstance(c, int) or not 0 <= c < mapping.n_cores:
                raise PlacementError(f"{p}: worker {w}: {c!r} is not a chip core (0..{mapping.n_cores - 1})")
            if out[c] >= 0:
                raise PlacementError(f"{p}: core {c} is placed on workers {out[c]} and {w}")
            out[c] = w
    missing = np.nonzero(out < 0)[0]
    if missing.size:
        raise PlacementError(f"{p}: cores {missing[:8].tolist()} are not placed on any worker")
    return check_placement(out, mapping, len(workers))


def save_placement(path: str | Path, worker_of_core: np.ndarray) -> None:
    w = np.asarray(worker_of_core)
    workers = [np.nonzero(w == k)[0].tolist() for k in range(int(w.max()) + 1 if w.size else 0)]
    Path(path).write_text(json.dumps({"workers": workers}))
