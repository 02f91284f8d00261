"""core/sync.py: the spinning barrier orders what threads write and read, and a region whose threads cannot
all run at once is left, not deadlocked (each such check runs in a process of its own with a timeout, so a
hang fails the test instead of the suite)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numba import get_num_threads, njit, prange

from neuromesh.core.sync import JOINED, SYNC_LEN, barrier, join

ROOT = Path(__file__).resolve().parents[1]


@njit
def _rounds(j, n_threads, sync, data, seen, n, timeout):
    if not join(sync, n_threads, timeout):
        return
    gen = barrier(sync, n_threads, 0)
    for s in range(n):
        seen[j, s] = data[0]  # every thread reads what thread 0 wrote before the last barrier
        gen = barrier(sync, n_threads, gen)
        if j == 0:
            data[0] = s + 1
        gen = barrier(sync, n_threads, gen)


@njit(parallel=True)
def _region(n_threads, sync, data, seen, n, timeout):
    for j in prange(n_threads):
        _rounds(j, n_threads, sync, data, seen, n, timeout)


def test_barrier_orders_a_write_before_the_reads_after_it():
    k = get_num_threads()
    if k < 2:
        pytest.skip("needs two numba threads")
    n = 20_000
    sync, data, seen = np.zeros(SYNC_LEN, np.int64), np.zeros(1, np.int64), np.full((k, n), -1)
    _region(k, sync, data, seen, n, 1 << 32)
    assert sync[JOINED] == k
    np.testing.assert_array_equal(seen, np.broadcast_to(np.arange(n), (k, n)))  # neither early nor late


def _run_script(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_join_closes_a_region_run_on_fewer_threads_than_it_needs():
    """One thread runs both iterations one after the other: the first waits out the timeout and closes the
    region, the second finds it closed; neither enters (a barrier there would wait forever)."""
    out = _run_script("""
        import numba, numpy as np
        numba.set_num_threads(1)
        from tests.test_sync import _region
        from neuromesh.core.sync import JOINED, SYNC_LEN
        sync, data, seen = np.zeros(SYNC_LEN, np.int64), np.zeros(1, np.int64), np.full((2, 5), -1)
        _region(2, sync, data, seen, 5, 1 << 22)
        print(int(sync[JOINED]), int((seen != -1).sum()))
    """)
    joined, entered = map(int, out.split())
    assert joined < 0 and entered == 0


def test_run_block_falls_back_when_its_parts_lack_threads():
    """kernel.run_block on a batch of two parts, told numba has two threads while it has one: the region
    closes (sync.join) before touching anything, the block is stepped part after part, and its spikes equal
    the reference simulator's and its counters the one-part run's."""
    out = _run_script("""
        import numba, numpy as np
        numba.set_num_threads(1)
        from neuromesh.core import batch as B
        from neuromesh.core.sync import JOINED
        from neuromesh.runtime.local import run_local
        from neuromesh.flat import flatten
        from neuromesh.refsim import simulate
        from tests.netgen import random_network
        B.get_num_threads = lambda: 2
        B.MIN_PART_CX = 16
        closed = []
        block = B.CoreBatch.run_block
        def run_block(b, t0, n, *a):
            k = block(b, t0, n, *a)
            if n > 1 and b.n_parts == 2:  # the blocks that would run in one parallel region
                closed.append(int(b._sync[JOINED]) < 0)
            return k
        B.CoreBatch.run_block = run_block
        for seed in (7, 8):  # each fuses a batch of ~300-800 compartments into its source, stepped in blocks
            net, sched, steps = random_network(seed, neurons=120)
            for g in net.groups:  # (probes of u and v would cut the blocks to single steps)
                net.probe(g, "spikes")
            ref = simulate(flatten(net), steps, sched.gids_by_step(net, steps))
            one = run_local(net, steps, schedule=sched, threads=1)
            two = run_local(net, steps, schedule=sched, threads=2)
            for g in (g for g in net.groups.values() if not g.is_input):
                got = two[g.name + ":spikes"]
                st, ids = np.nonzero(ref.spikes[:, g.gids()])  # (row s is step s + 1)
                np.testing.assert_array_equal(got.spike_steps, st + 1, err_msg=g.name)
                np.testing.assert_array_equal(got.spike_ids, ids, err_msg=g.name)
            np.testing.assert_array_equal(one.counters, two.counters)
        print(sum(closed), len(closed))
    """)
    fell_back, blocks = map(int, out.split())
    assert blocks > 0 and fell_back == blocks
