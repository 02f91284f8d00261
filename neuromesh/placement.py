"""Cores onto workers (OS processes): automatic, or from a placement file.

Automatic placement first cuts the core list, in mapping order, into ``n`` contiguous runs of about
equal load, where a core's load is its share of the network's compartments plus its share of its
synapses (a synapse is where a synaptic event is paid, so stored synapses stand in for event rates that
are not known before the run). Contiguous runs keep the mapper's locality: it fills cores group by
group, so neighbouring cores mostly talk to each other.

Then it puts fewer *pairs* of workers in contact. Two workers whose cores exchange spikes exchange an
envelope each way every step, empty or not (it is the barrier token), and on a small machine an envelope
costs more CPU than a SLAM-sized network's arithmetic for the step (docs/deploy.md). Every worker that
holds a core fed by input is in contact with the input source's worker anyway, so the cores that talk to
many others (SLAM's head-direction ring, map, likelihood dither and Bayesian cores) are best placed with
the source. A greedy search moves single cores, and swaps pairs of cores, between workers: first to
fewer pairs and fewer core-to-core links across workers, then to evener loads with no more pairs, never
above ``SLACK`` over the mean load. Its result is kept only if it has fewer pairs than the runs; where
every core talks to every other (B1) the runs stay. SLAM on 4 workers: 12 envelopes a step become 8 (7 once
the plan leaves out the tokens another path bounds, plan.bounded_tokens).
The search is deterministic, so the launcher and a reader of the resource report see the same placement.
It runs on networks of up to ``PAIR_SEARCH_MAX_CORES`` cores (a round of swaps weighs cores² changes, ~1 s
at 64); larger ones (B2: 2703 cores) keep the runs, or take a placement file.

Placement file (JSON): ``{"workers": [[cores of worker 0], [cores of worker 1], ...]}``; every chip
core exactly once, every worker at least one core. The input source runs on worker 0.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .mapping import Mapping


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
    # moves alone and moves with swaps end in different local minima (SLAM: 4 workers 4 and 5 pairs, 6
    # workers 11 and 8), so both run; the runs stay unless one has fewer pairs
    found = [_fewer_pairs(runs, graph, load, n_workers, source_worker, swaps) for swaps in (False, True)]

    def key(w: np.ndarray) -> tuple[int, float]:
        return worker_pairs(w, graph, source_worker), float(np.square(np.bincount(w, load)).sum())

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
    """(n_cores + 1)² matrix of 0/1: 1 where spikes flow between two cores, in either direction. The last
    node is the input source (all input ports: one actor)."""
    n = mapping.n_cores
    src = np.minimum(np.repeat(mapping.core_of, np.diff(mapping.out_ptr)), n)
    dst = np.minimum(mapping.out_core, n)
    g = np.zeros((n + 1, n + 1), np.int64)
    g[src, dst] = 1
    g = g | g.T
    np.fill_diagonal(g, 0)
    return g


def worker_pairs(worker_of_core: np.ndarray, graph: np.ndarray, source_worker: int = 0) -> int:
    """How many pairs of workers exchange envelopes: those holding two cores (or a core and the source)
    that spikes flow between."""
    w = np.append(np.asarray(worker_of_core), source_worker)
    a, b = np.nonzero(np.triu(graph, 1))
    return len({(x, y) if x < y else (y, x) for x, y in zip(w[a].tolist(), w[b].tolist(), strict=True) if x != y})


def _fewer_pairs(runs: np.ndarray, graph: np.ndarray, load: np.ndarray, n_workers: int, source_worker: int,
                 swaps: bool) -> np.ndarray:  # fmt: skip
    """Greedy descent from ``runs``: to fewer pairs and links, then to evener loads (module docstring)."""
    n, k = len(runs), max(n_workers, source_worker + 1)
    w = np.append(runs, source_worker)  # the source is a node that never moves
    load = np.append(load, 0.0)
    cap = (1 + SLACK) * load.sum() / n_workers
    links = np.zeros((n + 1, k), np.int64)  # links[c, x]: c's neighbours on worker x
    np.add.at(links.T, w, graph)
    between = np.zeros((k, k), np.int64)  # links between workers (each counted in both directions)
    np.add.at(between, w, links)
    worker_load = np.bincount(w, load, minlength=k)
    upper = np.triu_indices(k, 1)

    def pairs(e: np.ndarray) -> int:
        return int((e[upper] > 0).sum())

    def after(cores: tuple, to: tuple) -> tuple[np.ndarray, np.ndarray]:
        """``between`` and the loads once ``cores`` have moved to ``to``, one after the other."""
        e, wl = between.copy(), worker_load.copy()
        for i, (c, b) in enumerate(zip(cores, to, strict=True)):
            a, v = w[c], links[c].copy()
            for c2, b2 in zip(cores[:i], to[:i], strict=True):  # a swap's second core sees the first moved
                v[w[c2]] -= graph[c, c2]
                v[b2] += graph[c, c2]
            e[a] -= v
            e[:, a] -= v
            e[b] += v
            e[:, b] += v
            wl[a] -= load[c]
            wl[b] += load[c]
        return e, wl

    def changes():
        """Every allowed change: a core to another worker, or two cores of two workers swapped (only
        where each has links to the other's worker: otherwise a swap cannot help)."""
        sizes = np.bincount(w[:n], minlength=k)
        for c in range(n):
            for b in range(n_workers):
                if b != w[c] and sizes[w[c]] > 1 and worker_load[b] + load[c] <= cap:
                    yield (c,), (b,)
        for c in range(n if swaps else 0):
            for d in range(c + 1, n):
                a, b = w[c], w[d]
                if a != b and links[c, b] and links[d, a] and max(
                        worker_load[a] - load[c] + load[d], worker_load[b] - load[d] + load[c]) <= cap:  # fmt: skip
                    yield (c, d), (b, a)

    def descend(score) -> None:
        """Apply the best change while one lowers ``score(between, loads)``; the first found wins a tie."""
        nonlocal between, worker_load
        while True:
            best, choice = score(between, worker_load), None
            for change in changes():
                s = score(*after(*change))
                if s < best:
                    best, choice = s, change
            if choice is None:
                return
            between, worker_load = after(*choice)
            for c, b in zip(*choice, strict=True):
                links[:, w[c]] -= graph[:, c]
                links[:, b] += graph[:, c]
                w[c] = b

    descend(lambda e, wl: (pairs(e), int(e[upper].sum())))  # fewer pairs, then fewer links across
    descend(lambda e, wl: (pairs(e), round(float(np.square(wl[:n_workers]).sum()), 12)))  # then evener loads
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
